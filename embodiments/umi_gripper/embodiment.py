"""The hand-held UMI gripper as a free-floating body in MuJoCo.

Frames: the **base** is a fixed frame at the gripper's start pose (the placement the task
chooses); the "joints" are the TCP pose in that base frame, ``q = (x, y, z, qw, qx, qy, qz)``
[m, unit wxyz quaternion]. The TCP, fingers and wrist camera come from
:mod:`embodiments.umi_gripper.geometry`, so the camera-to-TCP transform is exactly the data
collector's. A person's hand is modelled by :class:`~embodiments.umi_gripper.actuator.HandActuator`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.capabilities import Capability
from core.interfaces.embodiment import Embodiment
from core.tcp_response import TcpResponse
from embodiments.umi_gripper.config import UmiGripperOptions
from embodiments.umi_gripper.geometry import GRIPPER_MAX_WIDTH, T_CAMERA_TCP, add_umi_gripper

POSE_COORDINATES = ("x", "y", "z", "qw", "qx", "qy", "qz")
WORKSPACE_HALF_EXTENT_M = 5.0  # the hand stays within +-5 m of its start
HAND_MASS_KG = 0.5
HAND_INERTIA_KG_M2 = 0.01


class UmiGripper(Embodiment):
    name = "umi_gripper"
    capabilities = frozenset(
        {Capability.FLOATING, Capability.MOBILE_BASE, Capability.GRIPPER, Capability.WRIST_CAMERA}
    )
    joint_names = POSE_COORDINATES
    base_body = "umi_hand"
    default_controller = "pose_servo"
    gripper_range = (0.0, GRIPPER_MAX_WIDTH)
    T_camera_tcp = T_CAMERA_TCP

    def __init__(self, options: UmiGripperOptions | None = None, context: object = None) -> None:
        self.options = options or UmiGripperOptions()
        self._response: TcpResponse | None = None

    def build_spec(self) -> mujoco.MjSpec:
        spec = mujoco.MjSpec()
        # the holder's hand: its mass and inertia make the impedance well damped at 200 Hz
        hand = spec.worldbody.add_body(
            name="umi_hand", mass=HAND_MASS_KG, inertia=[HAND_INERTIA_KG_M2] * 3, explicitinertial=True
        )
        hand.add_freejoint(name="umi_hand_free")
        add_umi_gripper(spec, hand, np.eye(4))
        return spec

    def default_joint_positions(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        e = WORKSPACE_HALF_EXTENT_M
        return np.array([-e, -e, -e, -1, -1, -1, -1.0]), np.array([e, e, e, 1, 1, 1, 1.0])

    def tcp_response(self) -> TcpResponse:
        """The hand's impedance on the gripper's mass and its inertia about the TCP (the free
        body's origin; the mean of the three axes), from the compiled model (once per instance)."""
        if self._response is None:
            self._response = self._impedance_response()
        return self._response

    def _impedance_response(self) -> TcpResponse:
        model = self.build_spec().compile()
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        dof = int(model.joint("umi_hand_free").dofadr[0])
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, M)
        o = self.options
        return TcpResponse.of_impedance(
            mass_kg=float(model.body_subtreemass[model.body(self.base_body).id]),
            stiffness_n_m=o.position_stiffness, damping_n_s_m=o.position_damping,
            inertia_kg_m2=float(np.mean(np.diag(M[dof + 3 : dof + 6, dof + 3 : dof + 6]))),
            rotation_stiffness_nm_rad=o.rotation_stiffness, rotation_damping_nm_s_rad=o.rotation_damping,
        )

    def make_actuator(self, model: mujoco.MjModel, data: mujoco.MjData):
        from embodiments.umi_gripper.actuator import HandActuator

        return HandActuator(self, model, data)


def pose_to_q(T_base_tcp: np.ndarray) -> np.ndarray:
    """Joint vector ``(7,)`` of a TCP pose in the base frame."""
    p, q = geo.transform_to_pose(T_base_tcp)
    return np.concatenate([p, q])


def q_to_pose(q: np.ndarray) -> np.ndarray:
    """TCP pose ``(4, 4)`` in the base frame of a joint vector ``(7,)``."""
    return geo.pose_to_transform(q[:3], q[3:7])
