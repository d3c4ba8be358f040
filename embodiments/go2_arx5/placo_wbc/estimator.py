"""The robot's own base estimate (leg odometry) and the task frame in the IK world.

Leg odometry: the stance feet stay where the IK anchored them in the world ``W``. The measured
joint angles give the feet in the base frame, so the base pose in ``W`` is the rigid fit
(Kabsch, :func:`placo.optimal_transformation`) of those points onto the anchors (three or
four stance feet determine it fully; on two, as in a trot, the tilt is the IMU's and the
feet fix the yaw and position). With the IMU's gravity direction the fit's tilt is
corrected towards the IMU's on time scales shorter than ``imu_time_constant_s``: the tilt
difference between the two passes through a first-order high-pass filter. A foot that slips or
lifts in a fast motion tilts the feet fit at once, and the IMU sets that right; a lasting
difference (feet sinking unevenly into the floor) is left to the feet fit, which is what the
IK's kinematics assume. Tracking the recorded toss swings, the robot tipped over after 5 of 50
throws with the feet fit alone and after 1 with the correction (time constants 0.15, 0.3 and
1 s alike); with the IMU's tilt taken as it is (time constant 0) also after 1, but standing
still the TCP was 0.27 cm further off. The scripted cup on the Go2 + ARX5 succeeded 46, 44 and
45 times in 50 without the correction and with 1 s and 0.15 s; the toss 26, 31 and 27 times.

Task frame: odometry reports ``T_task_base`` measured at ``stamp``; with the base pose in ``W``
at that same time (from a short history of the estimate), ``T_W_task = T_W_base(stamp) @
inv(T_task_base)``. Targets in the task frame then map into the IK world as
``T_W_target = T_W_task @ T_task_target``.
"""

from __future__ import annotations

import math
from collections import deque

import mujoco
import numpy as np
import pinocchio as pin
import placo

from core import geometry as geo
from embodiments.go2_arx5 import pinocchio_model as pm
from embodiments.go2_arx5.stance import rotation_to_vertical, tilt_to_vertical

HISTORY_S = 1.0  # s of base estimates kept for latency lookups


class LegOdometry:
    """Base pose in ``W`` from measured joints and the stance-foot anchors."""

    def __init__(self, model: pin.Model, foot_frames: tuple[str, ...], imu_time_constant_s: float = 0.15) -> None:
        if imu_time_constant_s < 0.0:
            raise ValueError(f"imu_time_constant_s must be >= 0, got {imu_time_constant_s}")
        self.imu_time_constant_s = imu_time_constant_s
        self.model = model
        self.data = model.createData()
        self.frame_ids = [model.getFrameId(f) for f in foot_frames]
        self._q = np.zeros(model.nq)
        self._q[6] = 1.0  # identity base (xyzw)
        self.history: deque[tuple[float, np.ndarray]] = deque()
        self._tilt_bias = np.zeros(3)  # low-passed tilt difference IMU - feet fit, rotation vector in W
        self._last_t: float | None = None
        self.feet_base = np.zeros((len(foot_frames), 3))  #: the feet in the base frame at the last update [m]

    def reset(self) -> None:
        self.history.clear()
        self._tilt_bias = np.zeros(3)
        self._last_t = None

    def feet_in_base(self, q_joints: np.ndarray) -> np.ndarray:
        """Foot centres ``(4, 3)`` [m] in the base frame for joint angles ``(18,)``."""
        self._q[pm.NQ_BASE :] = q_joints
        pin.forwardKinematics(self.model, self.data, self._q)  # then only the four feet's frames
        return np.array([pin.updateFramePlacement(self.model, self.data, f).translation for f in self.frame_ids])

    def update(self, t: float, q_joints: np.ndarray, anchors: np.ndarray, stance: np.ndarray,
               gravity_base: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """``T_W_base`` ``(4, 4)`` at time ``t`` [s] from joints ``(18,)``, anchors ``(4, 3)`` in
        ``W`` and the stance mask ``(4,)``, its tilt corrected by ``gravity_base`` ``(3,)`` (the
        IMU's gravity direction in the base frame) when given; also recorded for :meth:`at`."""
        feet_b = self.feet_base = self.feet_in_base(q_joints)
        on, feet = (anchors, feet_b) if stance.all() else (anchors[stance], feet_b[stance])
        if len(on) < 3:  # two feet (a trot) leave the roll about their line open
            if gravity_base is None:
                raise ValueError("leg odometry on fewer than three stance feet needs the IMU's gravity")
            T = _two_feet_fit(on, feet, np.asarray(gravity_base, dtype=np.float64))
        else:
            T = np.array(placo.optimal_transformation(on, feet))
            if gravity_base is not None:
                T = _centred(self._imu_corrected(t, T[:3, :3], np.asarray(gravity_base, dtype=np.float64)), on, feet)
        self.history.append((t, T))
        while self.history and self.history[0][0] < t - HISTORY_S:
            self.history.popleft()
        return T

    def _imu_corrected(self, t: float, R_feet: np.ndarray, gravity_base: np.ndarray) -> np.ndarray:
        """``R_W_base`` of the feet fit with the high-passed tilt difference to the IMU applied
        (scalar arithmetic: this runs in every 50 Hz control step)."""
        # the rotation turning the fit's tilt into the IMU's: the IMU's up, in W as the fit has the
        # base, turned to vertical
        difference = tilt_to_vertical(-(R_feet @ gravity_base))
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        tau = self.imu_time_constant_s
        if tau > 0.0:
            self._tilt_bias += min(1.0, dt / tau) * (difference - self._tilt_bias)
            difference = difference - self._tilt_bias
        theta = math.sqrt(difference @ difference)
        if theta < 1e-12:
            return R_feet
        quat = np.empty(4)
        mujoco.mju_axisAngle2Quat(quat, difference / theta, theta)
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, quat)
        return R.reshape(3, 3) @ R_feet

    def at(self, t: float) -> np.ndarray:
        """The recorded estimate nearest in time to ``t`` (the oldest one if ``t`` is older; of
        two equally near, the older). The history is in time order, and the odometry's stamp is
        mostly the newest: the search walks back from the end while the estimates get nearer."""
        history = self.history
        i = len(history) - 1
        while i > 0 and abs(history[i - 1][0] - t) <= abs(history[i][0] - t):
            i -= 1
        return history[i][1]


def _two_feet_fit(anchors: np.ndarray, feet_b: np.ndarray, gravity_base: np.ndarray) -> np.ndarray:
    """``T_W_base`` from two stance feet: the IMU's tilt as it is, the yaw that turns the feet's
    line ``feet_b`` ``(2, 3)`` (base frame) onto the anchors' ``(2, 3)`` (in ``W``), and the
    translation that puts the feet's midpoint on the anchors' midpoint."""
    R_level = level_rotation(gravity_base)
    a = anchors[1, :2] - anchors[0, :2]
    b = (R_level @ (feet_b[1] - feet_b[0]))[:2]
    return _centred(geo.yaw_rotation(math.atan2(a[1], a[0]) - math.atan2(b[1], b[0])) @ R_level, anchors, feet_b)


def _centred(R_W_base: np.ndarray, anchors: np.ndarray, feet_b: np.ndarray) -> np.ndarray:
    """``T_W_base`` with rotation ``R_W_base`` that puts the feet's centroid (base frame,
    ``(k, 3)``) on the anchors' centroid (``W``, ``(k, 3)``)."""
    k = len(anchors)  # centroids as sum / k: the same numbers as ``mean``, without its overhead
    return geo.make_transform(R_W_base, anchors.sum(axis=0) / k - R_W_base @ (feet_b.sum(axis=0) / k))


def task_in_world(T_W_base_at_stamp: np.ndarray, T_task_base: np.ndarray) -> np.ndarray:
    """``T_W_task`` from the base pose in ``W`` and in the task frame at the same instant."""
    return T_W_base_at_stamp @ geo.invert_transform(T_task_base)


def level_rotation(gravity_base: np.ndarray) -> np.ndarray:
    """``R_W_base`` with zero yaw whose ``R^T (0, 0, -1)`` is the measured ``gravity_base``."""
    return rotation_to_vertical(-np.asarray(gravity_base, float))
