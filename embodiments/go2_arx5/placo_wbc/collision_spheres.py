"""A broad phase for the IK's self-collision constraint: bounding spheres of the geometry pairs.

placo's self-collision constraint asks the robot for the exact distance of every enabled
geometry pair (66 here: the gripper's and ``link6``'s 6 primitives against the trunk's and
front legs' 11) and adds a QP row for each pair nearer than its trigger distance. When no pair
is that near it adds nothing, yet the distance queries took half the QP step's time.

:class:`CollisionSpheres` bounds each primitive by the sphere round its local axis-aligned box
(hpp-fcl's ``aabb_center`` and ``aabb_radius``), fixed to the joint that carries it. Two
primitives are at least as far apart as their spheres' centres less both radii, so when that
lower bound clears the trigger for every pair, the constraint would add no row, and the IK
leaves it out of that step's QP: the same QP, solved without the queries
(:meth:`~.ik.WholeBodyIK.solve`).

Placing the spheres costs a frame lookup per joint; the bound is therefore carried over from
the configuration where it was last computed (:meth:`CollisionSpheres.clear_of`). No
pair's distance depends on the floating base (both sides ride on it), and moving joint ``j`` by
``dq_j`` moves a point at most ``|dq_j|`` times its distance from the joint, which is at most
the joint's *lever* (:attr:`CollisionSpheres.levers`: the joint offsets down to the farthest
sphere plus its radius). So from one configuration to another no pair comes nearer by more than
``sum_j |dq_j| lever_j``, and the spheres are placed again only when that allowance has used
up the margin.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import placo

#: added to the trigger before a pair counts as clear [m]: covers the exact distance's own
#: tolerance (hpp-fcl's GJK stops within about 1e-6 m) with room to spare
CLEARANCE_SLACK_M = 1.0e-4


class CollisionSpheres:
    """Bounding spheres of the geometries in ``robot``'s enabled collision pairs, each kept in
    one frame of the joint that carries it (one frame pose per joint, looked up per check)."""

    def __init__(self, robot: placo.RobotWrapper) -> None:
        model, geometries = robot.model, robot.collision_model
        pairs = [(p.first, p.second) for p in geometries.collisionPairs]
        spheres = {g: _bounding_sphere(geometries.geometryObjects[g]) for g in sorted({g for pair in pairs for g in pair})}
        by_joint: dict[int, list[int]] = {}
        for g in spheres:
            by_joint.setdefault(geometries.geometryObjects[g].parentJoint, []).append(g)
        width = max(len(gs) for gs in by_joint.values())
        frames, slot = [], {}
        centres = np.zeros((len(by_joint), 3, width))  # per joint's frame, padded with zeros
        radii = np.zeros(len(by_joint) * width)
        for j, gs in enumerate(by_joint.values()):
            frame = model.frames[geometries.geometryObjects[gs[0]].parentFrame]  # a frame on joint j
            frames.append(frame.name)
            for k, g in enumerate(gs):
                centre_joint, radius = spheres[g]
                centres[j, :, k] = frame.placement.actInv(centre_joint)
                radii[j * width + k] = radius
                slot[g] = j * width + k
        self.frame_names = tuple(frames)  #: one frame per joint carrying geometry
        self._centres = centres
        self._a = np.array([slot[a] for a, _ in pairs])
        self._b = np.array([slot[b] for _, b in pairs])
        self.radii = radii[self._a], radii[self._b]  #: ``((pairs,), (pairs,))`` [m]: each pair's two radii
        self._radius_sums = self.radii[0] + self.radii[1]
        #: ``(nq,)`` [m] per configuration entry (module docstring), or None when a joint between
        #: the base and a sphere is not a single revolute or prismatic one (then no bound is
        #: carried over: the spheres are placed at every check)
        self.levers = _levers(model, spheres, geometries)
        self._last: tuple[np.ndarray, float] | None = None  # (q (nq,), clearance [m]) of the last placement

    def pair_clearances(self, robot: placo.RobotWrapper) -> np.ndarray:
        """``(pairs,)`` [m]: for each collision pair, in the collision model's order, a lower
        bound on its geometries' distance at the robot's current kinematics (negative when the
        spheres overlap)."""
        T = np.array([robot.get_T_world_frame(f) for f in self.frame_names])  # (joints, 4, 4)
        centres = (T[:, :3, :3] @ self._centres + T[:, :3, 3:]).transpose(0, 2, 1).reshape(-1, 3)
        d = centres[self._a] - centres[self._b]
        return np.sqrt((d * d).sum(axis=1)) - self._radius_sums

    def clearance(self, robot: placo.RobotWrapper) -> float:
        """A lower bound [m] on the smallest distance of any pair (:meth:`pair_clearances`)."""
        return float(self.pair_clearances(robot).min())

    def clear_of(self, robot: placo.RobotWrapper, distance_m: float) -> bool:
        """Whether every pair is provably farther apart than ``distance_m`` [m] (with
        :data:`CLEARANCE_SLACK_M` to spare) at the robot's configuration: by the bound carried
        over from the last :meth:`clearance` (module docstring) while that suffices, else by a
        fresh one, which is then carried on."""
        q = np.array(robot.state.q, dtype=np.float64)  # a copy: placo's state.q is a view of its memory
        needed = distance_m + CLEARANCE_SLACK_M
        if self._last is not None and self.levers is not None:
            q_last, clearance = self._last
            if clearance - float(np.abs(q - q_last) @ self.levers) >= needed:
                return True
        clearance = self.clearance(robot)
        self._last = (q, clearance)
        return clearance >= needed


def _bounding_sphere(obj: pin.GeometryObject) -> tuple[np.ndarray, float]:
    """``(centre (3,) [m] in the parent joint's frame, radius [m])`` of the sphere round the
    geometry's local axis-aligned box."""
    obj.geometry.computeLocalAABB()
    centre = obj.placement.act(np.asarray(obj.geometry.aabb_center, dtype=np.float64))
    return centre, float(obj.geometry.aabb_radius)


def _levers(model: pin.Model, spheres: dict[int, tuple[np.ndarray, float]], geometries: pin.GeometryModel) -> np.ndarray | None:
    """``(nq,)`` [m]: for each single-dof joint's configuration entry, how far a point it
    carries moves per unit of that entry: for a revolute joint the farthest any sphere it
    carries can be from it (the offsets of the joints between, plus the sphere's centre offset
    and radius, whatever their angles), for a prismatic one 1; 0 for joints carrying no sphere
    and for a free-flyer at the root that carries them all (it moves both sides of every pair
    alike). None when another kind of joint lies between the world and a sphere."""
    chains = {g: _chain(model, geometries.geometryObjects[g].parentJoint) for g in spheres}
    roots = {chain[-1] for chain in chains.values()}
    shared_free_flyer = len(roots) == 1 and model.joints[next(iter(roots))].shortname() == "JointModelFreeFlyer"
    levers = np.zeros(model.nq)
    for g, (centre, radius) in spheres.items():
        reach = float(np.linalg.norm(centre)) + radius  # from the sphere's own joint
        for k in chains[g]:
            if shared_free_flyer and k in roots:
                break
            kind = model.joints[k].shortname()
            if model.nqs[k] != 1 or not kind.startswith(("JointModelR", "JointModelP")):
                return None
            lever = 1.0 if kind.startswith("JointModelP") else reach
            levers[model.idx_qs[k]] = max(levers[model.idx_qs[k]], lever)
            reach += float(np.linalg.norm(model.jointPlacements[k].translation))  # to the joint's parent
    return levers


def _chain(model: pin.Model, joint: int) -> list[int]:
    """The joints from ``joint`` up to the world's child, in that order (``(joint, ..., root)``)."""
    chain = []
    while joint > 0:
        chain.append(joint)
        joint = model.parents[joint]
    return chain
