"""The ``go2_arx5`` embodiment: a Unitree Go2 quadruped carrying an ARX5 arm with a UMI gripper.

Joint order (facts): FL, FR, RL, RR legs (``*_hip_joint``, ``*_thigh_joint``,
``*_calf_joint``), then ``joint1`` .. ``joint6``. The TCP (site ``tcp``) is the ARX5
end_effector frame, 0.22 m beyond ``link6``, with the shared UMI gripper and wrist camera; at
the default pose it sits at about (0.390, 0.001, 0.439) m in the base frame. The models
(MuJoCo, pinocchio, URDF) all come from :mod:`.description`.
"""

from __future__ import annotations

import functools
from collections.abc import Collection

import mujoco
import numpy as np
import pinocchio as pin

from core import geometry as geo
from core.capabilities import Capability
from core.interfaces.embodiment import Embodiment
from embodiments.go2_arx5 import description as desc
from embodiments.go2_arx5 import mjcf, stance, urdf
from embodiments.go2_arx5 import pinocchio_model as pm
from embodiments.go2_arx5.actuator import Go2Arx5Actuator
from embodiments.go2_arx5.config import Go2Arx5Options
from embodiments.umi_gripper.geometry import T_CAMERA_TCP

FALL_HEIGHT_M = 0.15  #: base origin below this height: fallen [m]
FALL_TILT_RAD = 1.0  #: base z axis tilted beyond this from vertical: fallen [rad]


class Go2Arx5(Embodiment):
    """Go2 + ARX5 + UMI gripper. ``factory(options, context)`` signature; both may be omitted."""

    name = "go2_arx5"
    capabilities = frozenset({Capability.MOBILE_BASE, Capability.LEGGED, Capability.GRIPPER, Capability.WRIST_CAMERA})
    joint_names = desc.joint_names()
    arm_joints = slice(3 * len(desc.LEGS), None)  #: the arm's joints in the controller order (after the legs)
    foot_frames = desc.foot_frames()  #: pinocchio frames / MuJoCo sites of the foot centres
    foot_radius = desc.FOOT_RADIUS  #: m
    base_body = "base"
    tcp_site = "tcp"
    wrist_camera = "wrist_camera"
    default_controller = "placo_wbc"
    T_camera_tcp = T_CAMERA_TCP

    def __init__(self, options: Go2Arx5Options | None = None, context: object | None = None) -> None:
        self.options = options if options is not None else Go2Arx5Options()
        o = self.options
        n_leg = 12
        kp = desc.joint_array("kp")
        kd = desc.joint_array("kd")
        if o.leg_kp is not None:
            kp[:n_leg] = o.leg_kp
        if o.leg_kd is not None:
            kd[:n_leg] = o.leg_kd
        if o.arm_kp is not None:
            kp[n_leg:] = o.arm_kp
        if o.arm_kd is not None:
            kd[n_leg:] = o.arm_kd
        self.kp, self.kd = kp, kd  #: (18,) PD gains in force [N m/rad], [N m s/rad]
        self.torque_clip = desc.joint_array("torque_clip")  #: (18,) [N m]
        self.velocity_limits = desc.joint_array("hardware_velocity")  #: (18,) [rad/s], safety layer

    # --- Embodiment ---------------------------------------------------------------------

    def build_spec(self) -> mujoco.MjSpec:
        return mjcf.build_spec(damping=self.options.joint_damping, armature=self.options.joint_armature)

    def default_joint_positions(self) -> np.ndarray:
        return desc.joint_array("default")

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return desc.joint_array("lower"), desc.joint_array("upper")

    def make_actuator(self, model: mujoco.MjModel, data: mujoco.MjData) -> Go2Arx5Actuator:
        return Go2Arx5Actuator(
            self, model, data, kp=self.kp, kd=self.kd, torque_clip=self.torque_clip,
            motor_delay_s=self.options.motor_delay_s,
        )  # fmt: skip

    def fall_reason(self, T_world_base: np.ndarray) -> str:
        height = float(T_world_base[2, 3])
        tilt = geo.tilt_angle(T_world_base[:3, :3])
        if height < FALL_HEIGHT_M:
            return f"fell: base {height:.2f} m above the floor (below {FALL_HEIGHT_M} m)"
        if tilt > FALL_TILT_RAD:
            return f"fell: base tilted {np.degrees(tilt):.0f} deg (beyond {np.degrees(FALL_TILT_RAD):.0f} deg)"
        return ""

    def nominal_base_height(self) -> float:
        """Base origin height [m] standing on a flat floor in the default pose (about 0.32 m)."""
        return float(self.standing_base_transform()[2, 3])

    # --- models for controllers -----------------------------------------------------------

    def standing_base_transform(self, q: np.ndarray | None = None) -> np.ndarray:
        """``T_floor_base`` ``(4, 4)`` with all feet on the floor at joint angles ``q`` (default pose)."""
        q = self.default_joint_positions() if q is None else np.asarray(q, float)
        return stance.standing_base_transform(_pinocchio_model(), q)

    def pinocchio_model(self) -> pin.Model:
        """A copy of the pinocchio model (free-flyer root, controller joint order)."""
        return pin.Model(_pinocchio_model())

    def urdf_string(self, collision_links: Collection[str] = ()) -> str:
        """URDF text of the robot (no meshes), for placo, with the collision primitives of
        ``collision_links`` (:mod:`.urdf`)."""
        return urdf.urdf_string(collision_links)


@functools.cache
def _pinocchio_model() -> pin.Model:
    return pm.build_model()
