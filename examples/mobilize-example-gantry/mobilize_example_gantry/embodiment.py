"""``toy_gantry``: three prismatic axes (x, y, z) carrying a UMI gripper that points down.

Base frame: the gantry's origin on the floor, z up. Joints ``gantry_x``, ``gantry_y``,
``gantry_z`` [m] move the TCP from its home ``(0, 0, height - 0.3)`` m. The gripper geometry
(and so the camera-to-TCP transform) is mobilize's shared UMI gripper.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.capabilities import Capability
from core.interfaces.embodiment import Embodiment
from core.sim.actuator import JointActuator
from core.umi import R_TCP_DOWN, T_CAMERA_TCP
from embodiments.umi_gripper.geometry import add_umi_gripper
from mobilize_example_gantry.config import GantryOptions

HOME_DROP_M = 0.3  # TCP below the gantry frame at q = 0


class ToyGantry(Embodiment):
    name = "toy_gantry"
    capabilities = frozenset({Capability.FIXED_BASE, Capability.GRIPPER, Capability.WRIST_CAMERA})
    joint_names = ("gantry_x", "gantry_y", "gantry_z")
    base_body = "gantry_base"
    default_controller = "gantry_servo"
    T_camera_tcp = T_CAMERA_TCP

    def __init__(self, options: GantryOptions | None = None, context: object = None) -> None:
        self.options = options or GantryOptions()

    def home_tcp(self) -> np.ndarray:
        """``T_base_tcp`` at q = 0."""
        return geo.make_transform(R_TCP_DOWN, np.array([0.0, 0.0, self.options.height_m - HOME_DROP_M]))

    def build_spec(self) -> mujoco.MjSpec:
        o = self.options
        spec = mujoco.MjSpec()
        base = spec.worldbody.add_body(name="gantry_base")
        base.add_geom(name="gantry_post", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03, 0.03, o.height_m / 2],
                      pos=[-o.travel_m - 0.1, 0, o.height_m / 2], rgba=[0.5, 0.5, 0.5, 1])
        parent = base
        for axis, name in zip(np.eye(3), self.joint_names):
            parent = parent.add_body(name=f"{name}_carriage", pos=[0, 0, 0] if name != "gantry_x" else [0, 0, o.height_m])
            parent.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, range=[-o.travel_m, o.travel_m],
                             damping=50.0, armature=0.1)
            parent.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.02, 0.02], mass=1.0, contype=0, conaffinity=0)
            spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[o.kp] + [0] * 9,
                              biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0, -o.kp, -150.0] + [0] * 7)
        add_umi_gripper(spec, parent, geo.make_transform(R_TCP_DOWN, np.array([0.0, 0.0, -HOME_DROP_M])))
        return spec

    def default_joint_positions(self) -> np.ndarray:
        return np.zeros(3)

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        t = self.options.travel_m
        return np.full(3, -t), np.full(3, t)

    def joint_velocity_limits(self) -> np.ndarray:
        return np.full(3, 1.0)  # m/s

    def make_actuator(self, model: mujoco.MjModel, data: mujoco.MjData) -> JointActuator:
        return GantryActuator(self, model, data)


class GantryActuator(JointActuator):
    """Position targets straight to the three axis actuators (and the gripper)."""

    def __init__(self, embodiment: ToyGantry, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().__init__(embodiment, model, data)
        self.ctrl = np.array([model.actuator(n).id for n in embodiment.joint_names])

    def apply(self) -> None:
        self.data.ctrl[self.ctrl] = self.command.position
        self.apply_gripper()
