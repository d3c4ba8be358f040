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
        used = sorted({g for pair in pairs for g in pair})
        by_joint: dict[int, list[int]] = {}
        for g in used:
            by_joint.setdefault(geometries.geometryObjects[g].parentJoint, []).append(g)
        width = max(len(gs) for gs in by_joint.values())
        frames, slot = [], {}
        centres = np.zeros((len(by_joint), 3, width))  # per joint's frame, padded with zeros
        radii = np.zeros(len(by_joint) * width)
        for j, gs in enumerate(by_joint.values()):
            frame = model.frames[geometries.geometryObjects[gs[0]].parentFrame]
            frames.append(frame.name)
            for k, g in enumerate(gs):
                obj = geometries.geometryObjects[g]
                obj.geometry.computeLocalAABB()
                # the geometry sits in its parent joint's frame, and so does the chosen frame
                centre_joint = obj.placement.act(np.asarray(obj.geometry.aabb_center, dtype=np.float64))
                centres[j, :, k] = frame.placement.actInv(centre_joint)
                radii[j * width + k] = float(obj.geometry.aabb_radius)
                slot[g] = j * width + k
        self.frame_names = tuple(frames)  #: one frame per joint carrying geometry
        self._centres = centres
        self._a = np.array([slot[a] for a, _ in pairs])
        self._b = np.array([slot[b] for _, b in pairs])
        self.radii = radii[self._a], radii[self._b]  #: ``((pairs,), (pairs,))`` [m]: each pair's two radii
        self._radius_sums = self.radii[0] + self.radii[1]
        self.levers = _levers(model, geometries, used)  #: ``(nq,)`` [m] per configuration entry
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
        if self._last is not None:
            q_last, clearance = self._last
            if clearance - float(np.abs(q - q_last) @ self.levers) >= needed:
                return True
        clearance = self.clearance(robot)
        self._last = (q, clearance)
        return clearance >= needed


def _levers(model: object, geometries: object, used: list[int]) -> np.ndarray:
    """``(nq,)`` [m]: for each single-dof joint's configuration entry, the farthest any sphere
    it carries can be from it (offsets of the joints between plus the sphere's centre offset and
    radius, whatever their angles); 0 for the free-flyer's entries and joints carrying none."""
    levers = np.zeros(model.nq)
    for g in used:
        obj = geometries.geometryObjects[g]
        obj.geometry.computeLocalAABB()
        centre = obj.placement.act(np.asarray(obj.geometry.aabb_center, dtype=np.float64))
        reach = float(np.linalg.norm(centre)) + float(obj.geometry.aabb_radius)  # from its own joint
        k = obj.parentJoint
        while k > 0:
            if model.nqs[k] == 1:
                levers[model.idx_qs[k]] = max(levers[model.idx_qs[k]], reach)
            reach += float(np.linalg.norm(model.jointPlacements[k].translation))  # to the joint's parent
            k = model.parents[k]
    return levers
