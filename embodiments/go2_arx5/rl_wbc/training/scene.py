"""The training world (a large flat floor and the Go2 + ARX5) and its index tables.

Composed with :func:`core.sim.scene.compile_scene` (200 Hz, implicit-fast integration), the
robot standing at the origin in its default pose, yaw 0: the world frame is the task frame.
The scene adds one accelerometer on the ``FL_foot`` site. Its reading is not used: it makes
MuJoCo run ``mj_rnePostConstraint`` every step, which fills ``cfrc_ext`` (per-body contact
wrenches), the only contact output that ``mujoco.batch`` can bind per simulation. Contact
forces on bodies (termination, collisions, foot loading) are the norms of its force part.

Friction cones are elliptic: with MuJoCo's default pyramidal cones the standing robot sinks
into the floor once the friction coefficient reaches about 2 (at 8, the top of the
randomisation range, it lies on the floor); elliptic cones hold it at every coefficient and
cost no measurable speed here.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from core import geometry as geo
from core.interfaces.embodiment import Embodiment
from core.interfaces.task import Task
from core.sim.scene import compile_scene
from embodiments.go2_arx5.embodiment import Go2Arx5

FLOOR_HALF_SIZE_M = 50.0  # room for the pushing recipe (up to 15 m along x)
LEGS = ("FL", "FR", "RL", "RR")


class TrainingFloor(Task):
    """A floor plane; the robot stands at the origin (see the module docstring)."""

    name = "wbc_floor"
    episode_length_s = 7.0

    def build_scene(self) -> mujoco.MjSpec:
        spec = mujoco.MjSpec()
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[FLOOR_HALF_SIZE_M, FLOOR_HALF_SIZE_M, 0.1])
        spec.add_sensor(
            name="wbc_floor_force_probe", type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
            objtype=mujoco.mjtObj.mjOBJ_SITE, objname="FL_foot",
        )  # fmt: skip
        return spec

    def robot_placement(self, embodiment: Embodiment) -> np.ndarray:
        assert isinstance(embodiment, Go2Arx5)
        return embodiment.standing_base_transform()

    def reset(self, model, data, rng) -> None:
        pass

    def success(self, model, data) -> bool:
        return False


@dataclass(frozen=True)
class SceneIndex:
    """Addresses into the compiled model, resolved once (controller joint order throughout)."""

    qpos_adr: np.ndarray  #: (18,) joint qpos addresses
    dof_adr: np.ndarray  #: (18,) joint dof addresses
    ctrl_adr: np.ndarray  #: (18,) torque motor indices
    gripper_ctrl: int
    finger_qpos: np.ndarray
    base_body: int
    base_qpos: int  #: free joint qpos address (position 3, quaternion wxyz 4)
    base_dof: int  #: free joint dof address (linear world 3, angular body 3)
    tcp_site: int
    foot_bodies: np.ndarray  #: (4,) FL, FR, RL, RR
    hip_bodies: np.ndarray  #: (4,) thigh link origins: the hip pitch axis above each foot
    robot_geoms: np.ndarray  #: every geom but the floor
    floor_geom: int

    def bodies(self, model: mujoco.MjModel, names: tuple[str, ...]) -> np.ndarray:
        """Body ids of ``names``; an unknown name raises with the valid ones."""
        ids = []
        for n in names:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)
            if i < 0:
                valid = ", ".join(model.body(b).name for b in range(1, model.nbody))
                raise ValueError(f"unknown body {n!r}; bodies of the training model: {valid}")
            ids.append(i)
        return np.array(ids, dtype=np.int64)


def build_training_model(embodiment: Go2Arx5) -> tuple[mujoco.MjModel, SceneIndex]:
    """Compile the training world and resolve its :class:`SceneIndex`."""
    model, _ = compile_scene(TrainingFloor(), embodiment)
    model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC  # pyramidal cones let the robot sink at friction >= 2
    joints = [model.joint(n) for n in embodiment.joint_names]
    base = model.body(embodiment.base_body)
    base_jnt = int(model.body_jntadr[base.id])
    floor = model.geom("floor").id
    index = SceneIndex(
        qpos_adr=np.array([j.qposadr[0] for j in joints], dtype=np.int64),
        dof_adr=np.array([j.dofadr[0] for j in joints], dtype=np.int64),
        ctrl_adr=np.array([model.actuator(n).id for n in embodiment.joint_names], dtype=np.int64),
        gripper_ctrl=model.actuator("gripper").id,
        finger_qpos=np.array([model.joint(n).qposadr[0] for n in ("finger_left", "finger_right")], dtype=np.int64),
        base_body=base.id,
        base_qpos=int(model.jnt_qposadr[base_jnt]),
        base_dof=int(model.jnt_dofadr[base_jnt]),
        tcp_site=model.site(embodiment.tcp_site).id,
        foot_bodies=np.array([model.body(f"{leg}_foot").id for leg in LEGS], dtype=np.int64),
        hip_bodies=np.array([model.body(f"{leg}_thigh").id for leg in LEGS], dtype=np.int64),
        robot_geoms=np.array([g for g in range(model.ngeom) if g != floor], dtype=np.int64),
        floor_geom=floor,
    )
    return model, index


def nominal_tcp_pose(model: mujoco.MjModel, index: SceneIndex, q_default: np.ndarray) -> np.ndarray:
    """``T_world_tcp`` ``(4, 4)`` of the robot standing at its placement in the default pose."""
    data = mujoco.MjData(model)
    data.qpos[index.qpos_adr] = q_default
    mujoco.mj_kinematics(model, data)
    s = index.tcp_site
    return geo.make_transform(data.site_xmat[s].reshape(3, 3), data.site_xpos[s])
