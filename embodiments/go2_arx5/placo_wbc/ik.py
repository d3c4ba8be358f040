"""The whole-body inverse kinematics of the Go2 + ARX5, one placo QP per control step.

The IK lives in its own world frame ``W`` (gravity-aligned, floor at ``z = 0``, fixed at
:meth:`PlacoWbc.reset`) and keeps its own configuration ``q`` ``(25,)`` (pinocchio layout:
base position, base quaternion **xyzw**, 18 joints in the controller order); each
:meth:`WholeBodyIK.solve` integrates one step of it. Tasks and constraints:

* the four feet: **hard** position tasks at their anchors (or on their swing trajectory);
* the TCP (frame ``tcp``): soft frame task, weights ``tcp_position_weight`` (per m) and
  ``tcp_orientation_weight`` (per rad);
* the base (frame ``base``): soft tasks towards its stance over the feet (horizontal position,
  height, and level, feet-aligned orientation, weighted apart), so the body leans only when the
  TCP needs it; the IK's calf range stops at ``ik_calf_min_rad`` (no crouching on the belly);
* posture tasks towards the default pose (legs and arm weighted apart) and a regularisation
  of the step;
* the CoM inside the support polygon (the stance feet) with a margin: a **hard** constraint,
  by default on the divergent component of motion ``c + dc / omega`` (``omega = sqrt(g / h)``,
  ``h`` the nominal base height), which slows the CoM as it nears an edge; a soft task pulls
  the CoM to where the default pose has it over the feet (over the three remaining feet
  before and during a swing), so an extended arm is counterbalanced by the body;
* joint position limits and joint velocity limits over the step ``dt`` (arm:
  ``velocity_limit_scale`` of the ARX5 hardware limits; legs: ``leg_velocity_limit_rad_s``);
* with ``self_collision``, a **hard** constraint keeping the gripper and ``link6`` at least
  ``self_collision_margin_m`` from the trunk and the front legs (:data:`SELF_COLLISION_PAIRS`,
  the description's primitives; rows enter the QP below ``self_collision_trigger_m``). While
  bounding spheres prove every pair beyond that distance (:mod:`.collision_spheres`), the
  constraint stays out of the QP, which is then the same QP without its distance queries.

An infeasible QP is solved again with the CoM and self-collision constraints soft (a
configuration pushed outside them moves back instead of freezing); if that fails too it raises
:class:`core.errors.SafetyError`, and the controller turns it into a hold.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import placo

from core.errors import SafetyError
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.placo_wbc.collision_spheres import CollisionSpheres
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions

GRAVITY = 9.81  # m/s^2
#: task weight of the CoM and self-collision constraints in a relaxed re-solve (see :meth:`WholeBodyIK.solve`)
RELAXED_WEIGHT = 1.0e3
#: links the hand may not touch: (moving, obstacles) link names of the description
SELF_COLLISION_PAIRS = (
    ("tcp", "link6"),
    ("base", "FL_hip", "FR_hip", "FL_thigh", "FR_thigh", "FL_calf", "FR_calf"),
)


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence C++ writes to stderr (placo lists the overlaps of adjacent links, such as a thigh
    and its calf at the knee, in the neutral pose when it loads collision geometry; those pairs
    are never checked). Python exceptions still propagate."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _robot(embodiment: Go2Arx5, self_collision: bool) -> placo.RobotWrapper:
    """placo's robot from the embodiment's URDF; with ``self_collision``, collision geometry on
    the links of :data:`SELF_COLLISION_PAIRS` and those pairs (only) enabled."""
    if not self_collision:
        return placo.RobotWrapper("", placo.Flags.ignore_collisions, embodiment.urdf_string())
    moving, obstacles = SELF_COLLISION_PAIRS
    with _quiet_stderr():
        robot = placo.RobotWrapper("", 0, embodiment.urdf_string((*moving, *obstacles)))
    with tempfile.TemporaryDirectory() as tmp:  # placo reads the pairs from a JSON file
        path = Path(tmp) / "collision_pairs.json"
        path.write_text(json.dumps([[a, b] for a in moving for b in obstacles]))
        robot.load_collision_pairs(str(path))
    return robot


def clockwise(points: np.ndarray) -> list[np.ndarray]:
    """Support polygon vertices ``(k, 2)`` sorted clockwise around their centroid (placo's
    ``in_polygon_xy`` needs clockwise vertices; counter-clockwise ones make it infeasible)."""
    c = points.mean(axis=0)
    order = np.argsort(-np.arctan2(points[:, 1] - c[1], points[:, 0] - c[0]))
    return [np.ascontiguousarray(points[i], dtype=np.float64) for i in order]


class WholeBodyIK:
    """placo robot + kinematics solver with the tasks of the module docstring."""

    def __init__(self, embodiment: Go2Arx5, options: PlacoWbcOptions) -> None:
        self.embodiment = embodiment
        self.options = options
        self.robot = _robot(embodiment, options.self_collision)
        n_legs = 12
        limits = embodiment.velocity_limits * options.velocity_limit_scale
        limits[:n_legs] = np.minimum(embodiment.velocity_limits[:n_legs], options.leg_velocity_limit_rad_s)
        for name, limit in zip(embodiment.joint_names, limits):
            self.robot.set_velocity_limit(name, float(limit))
        solver = placo.KinematicsSolver(self.robot)
        solver.mask_fbase(False)
        solver.enable_joint_limits(True)
        solver.enable_velocity_limits(True)
        solver.dt = 1.0 / options.rate_hz
        self.solver = solver
        self.foot_frames = embodiment.foot_frames
        self.feet = {}
        for f in self.foot_frames:
            task = solver.add_position_task(f, np.zeros(3))
            task.configure(f, "hard", 1.0)
            self.feet[f] = task
        self.tcp = solver.add_frame_task("tcp", np.eye(4))
        self.tcp.configure("tcp", "soft", 1.0)
        self.tcp.position().configure("tcp_position", "soft", options.tcp_position_weight)
        self.tcp.orientation().configure("tcp_orientation", "soft", max(options.tcp_orientation_weight, 1e-9))
        self._tcp_weight_scale = 1.0  # the scale the TCP weights are configured with
        self.base_xy = solver.add_position_task("base", np.zeros(3))
        self.base_xy.mask.set_axises("xy")
        self.base_xy.configure("base_xy", "soft", max(options.base_position_weight, 1e-12))
        self.base_height = solver.add_position_task("base", np.zeros(3))
        self.base_height.mask.set_axises("z")
        self.base_height.configure("base_height", "soft", max(options.base_height_weight, 1e-12))
        self.base_orientation = solver.add_orientation_task("base", np.eye(3))
        self.base_orientation.configure("base_orientation", "soft", max(options.base_orientation_weight, 1e-12))
        for name in embodiment.joint_names[:n_legs]:  # IK-only knee fold limit: no crouching on the belly
            if name.endswith("_calf_joint"):
                lo, hi = self.robot.get_joint_limits(name)
                self.robot.set_joint_limits(name, max(lo, options.ik_calf_min_rad), hi)
        default = dict(zip(embodiment.joint_names, embodiment.default_joint_positions()))
        self.leg_posture = solver.add_joints_task()
        self.leg_posture.set_joints({n: float(default[n]) for n in embodiment.joint_names[:n_legs]})
        self.leg_posture.configure("leg_posture", "soft", max(options.leg_posture_weight, 1e-12))
        self.arm_posture = solver.add_joints_task()
        self.arm_posture.set_joints({n: float(default[n]) for n in embodiment.joint_names[n_legs:]})
        self.arm_posture.configure("arm_posture", "soft", max(options.arm_posture_weight, 1e-12))
        self.com = solver.add_com_polygon_constraint(
            clockwise(np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]])), options.com_margin_m
        )
        self.com.configure("com_polygon", "hard", 1.0)  # placo's default priority is soft
        self._polygon_xy: np.ndarray | None = None
        if options.com_dcm:  # future DCM = c + J dq (1 + 1 / (dt omega)) stays inside
            self.com.dcm = True
            self.com.omega = float(np.sqrt(GRAVITY / embodiment.nominal_base_height()))
        if options.self_collision:  # owned here, not by the solver: it leaves and re-enters the QP
            self.self_collision = placo.AvoidSelfCollisionsKinematicsConstraint()
            self.self_collision.self_collisions_margin = options.self_collision_margin_m
            self.self_collision.self_collisions_trigger = options.self_collision_trigger_m
            self.self_collision.configure("self_collisions", "hard", 1.0)
            solver.add_constraint(self.self_collision)
            self.collision_spheres = CollisionSpheres(self.robot)
            self.self_collision_in_qp = True  #: whether the last solve's QP held the constraint
        self.relaxed_solves = 0  #: infeasible steps solved with the CoM / self-collision constraints soft
        self.com_centre = solver.add_com_task(np.zeros(3))
        self.com_centre.mask.set_axises("xy")
        self.com_centre.configure("com_centre", "soft", max(options.com_centering_weight, 1e-12))
        self.regularization = solver.add_regularization_task(options.regularization)
        for name in embodiment.joint_names[:n_legs]:
            self.regularization.set_joint_weight(name, options.leg_regularization)  # absolute weight

    # --- configuration ------------------------------------------------------------------

    @property
    def q(self) -> np.ndarray:
        """Current IK configuration ``(25,)`` (a copy)."""
        return np.array(self.robot.state.q, dtype=np.float64)

    def set_configuration(self, q: np.ndarray) -> None:
        self.robot.state.q = np.asarray(q, dtype=np.float64).copy()
        self.robot.update_kinematics()

    def frame(self, name: str) -> np.ndarray:
        """``T_W_frame`` ``(4, 4)`` at the current IK configuration."""
        return np.array(self.robot.get_T_world_frame(name))

    def com_world(self) -> np.ndarray:
        return np.array(self.robot.com_world())

    # --- task targets -------------------------------------------------------------------

    def set_feet(self, positions: np.ndarray) -> None:
        """Foot sphere-centre targets ``(4, 3)`` [m] in ``W``, legs FL, FR, RL, RR."""
        for f, p in zip(self.foot_frames, positions):
            self.feet[f].target_world = np.asarray(p, dtype=np.float64)

    def set_support(self, feet_xy: np.ndarray, com_xy: np.ndarray) -> None:
        """Support polygon from the stance feet ``(k, 2)`` (k >= 3) in ``W``, which holds the
        CoM, and the CoM target ``com_xy`` ``(2,)`` it is pulled towards."""
        feet_xy = np.asarray(feet_xy, dtype=np.float64)
        # placo keeps every polygon it is given: set it only when the stance changes (within
        # ``np.allclose(feet_xy, last, atol=1e-9)``'s tolerance, written out: it costs a tenth)
        last = self._polygon_xy
        if last is None or feet_xy.shape != last.shape or not (np.abs(feet_xy - last) <= 1e-9 + 1e-5 * np.abs(last)).all():
            self._polygon_xy = feet_xy.copy()
            self.com.polygon = clockwise(feet_xy)
        self.com_centre.target_world = np.array([com_xy[0], com_xy[1], 0.0])

    def set_tcp_weight_scale(self, scale: float) -> None:
        """Scale the TCP task weights (the gait lowers them while a foot is moved)."""
        if scale == self._tcp_weight_scale:
            return
        self._tcp_weight_scale = scale
        o = self.options
        self.tcp.position().configure("tcp_position", "soft", o.tcp_position_weight * scale)
        self.tcp.orientation().configure("tcp_orientation", "soft", max(o.tcp_orientation_weight * scale, 1e-9))

    def set_tcp_target(self, T_W_tcp: np.ndarray) -> None:
        self.tcp.T_world_frame = np.asarray(T_W_tcp, dtype=np.float64)

    def set_base_reference(self, T_W_base: np.ndarray) -> None:
        T = np.asarray(T_W_base, dtype=np.float64)
        self.base_xy.target_world = T[:3, 3].copy()
        self.base_height.target_world = T[:3, 3].copy()
        self.base_orientation.R_world_frame = T[:3, :3].copy()

    def _relax(self, soft: bool) -> None:
        """The CoM polygon and self-collision constraints as soft tasks (weight
        :data:`RELAXED_WEIGHT`) or, with ``soft`` False, hard again."""
        priority, weight = ("soft", RELAXED_WEIGHT) if soft else ("hard", 1.0)
        self.com.configure("com_polygon", priority, weight)
        if self.options.self_collision:
            self.self_collision.configure("self_collisions", priority, weight)

    def _gate_self_collision(self) -> None:
        """The self-collision constraint in this step's QP only when some pair may be nearer
        than its trigger (:mod:`.collision_spheres`); otherwise it would add no row anyway."""
        needed = not self.collision_spheres.clear_of(self.robot, self.options.self_collision_trigger_m)
        if needed != self.self_collision_in_qp:
            if needed:
                self.solver.add_constraint(self.self_collision)
            else:
                self.solver.remove_constraint(self.self_collision)  # not solver-owned: not deleted
            self.self_collision_in_qp = needed

    # --- solve --------------------------------------------------------------------------

    def solve(self) -> np.ndarray:
        """One QP step from the current configuration; returns the new ``q`` ``(25,)``.

        When the QP is infeasible (the configuration already violates the CoM or self-collision
        constraint, as after a shove), it is solved once more with those two as heavily weighted
        soft tasks (:attr:`relaxed_solves` counts these), so the step moves back inside them
        instead of freezing the robot where it is; only if that fails too is it an error."""
        q0 = self.q
        if self.options.self_collision:
            self._gate_self_collision()
        try:
            self.solver.solve(True)
        except RuntimeError:  # placo raises QPError (a RuntimeError) when infeasible
            self.set_configuration(q0)
            self._relax(True)
            try:
                self.solver.solve(True)
            except RuntimeError as exc:
                self.set_configuration(q0)
                raise SafetyError(f"whole-body IK infeasible: {exc}") from exc
            finally:
                self._relax(False)
            self.relaxed_solves += 1
        self.robot.update_kinematics()
        q = self.q
        if not np.isfinite(q).all():
            raise SafetyError("whole-body IK produced a non-finite configuration")
        return q
