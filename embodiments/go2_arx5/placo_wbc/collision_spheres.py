"""A broad phase for the IK's self-collision constraint: bounding spheres of the geometry pairs.

placo's self-collision constraint asks the robot for the exact distance of every enabled
geometry pair (66 here: the gripper's and ``link6``'s 6 primitives against the trunk's and
front legs' 11) and adds a QP row for each pair nearer than its trigger distance. When no pair
is that near it adds nothing, yet the distance queries took half the QP step's time.

:class:`CollisionSpheres` bounds each primitive by the sphere round its local axis-aligned box
(hpp-fcl's ``aabb_center`` and ``aabb_radius``), fixed in the primitive's parent frame. Two
primitives are at least as far apart as their spheres' centres less both radii, so when that
lower bound clears the trigger for every pair, the constraint would add no row, and the IK
leaves it out of that step's QP: the same QP, solved without the queries
(:meth:`~.ik.WholeBodyIK.solve`).
"""

from __future__ import annotations

import numpy as np
import placo

#: added to the trigger before a pair counts as clear [m]: covers the exact distance's own
#: tolerance (hpp-fcl's GJK stops within about 1e-6 m) with room to spare
CLEARANCE_SLACK_M = 1.0e-4


class CollisionSpheres:
    """Bounding spheres of the geometries in ``robot``'s enabled collision pairs."""

    def __init__(self, robot: placo.RobotWrapper) -> None:
        model, geometries = robot.model, robot.collision_model
        pairs = [(p.first, p.second) for p in geometries.collisionPairs]
        used = sorted({g for pair in pairs for g in pair})
        slot = {g: i for i, g in enumerate(used)}
        frames: list[str] = []
        frame_index, centres, radii = [], [], []
        for g in used:
            obj = geometries.geometryObjects[g]
            obj.geometry.computeLocalAABB()
            frame = model.frames[obj.parentFrame]
            if frame.name not in frames:
                frames.append(frame.name)
            frame_index.append(frames.index(frame.name))
            # the geometry sits in its parent joint's frame; the frame too, at frame.placement
            centre_joint = obj.placement.act(np.asarray(obj.geometry.aabb_center, dtype=np.float64))
            centres.append(frame.placement.actInv(centre_joint))
            radii.append(float(obj.geometry.aabb_radius))
        self.frame_names = tuple(frames)  #: the parent frames whose poses place the spheres
        self._frame_index = np.array(frame_index)
        self.centres = np.array(centres)  #: ``(n, 3)`` [m], each in its parent frame
        self.radii = np.array(radii)  #: ``(n,)`` [m]
        self._a = np.array([slot[a] for a, _ in pairs])
        self._b = np.array([slot[b] for _, b in pairs])
        self._radius_sums = self.radii[self._a] + self.radii[self._b]

    def pair_clearances(self, robot: placo.RobotWrapper) -> np.ndarray:
        """``(pairs,)`` [m]: for each collision pair, in the collision model's order, a lower
        bound on its geometries' distance at the robot's current kinematics (negative when the
        spheres overlap)."""
        T = np.array([robot.get_T_world_frame(f) for f in self.frame_names])[self._frame_index]  # (n, 4, 4)
        centres = np.einsum("nij,nj->ni", T[:, :3, :3], self.centres) + T[:, :3, 3]
        d = centres[self._a] - centres[self._b]
        return np.sqrt(np.einsum("ni,ni->n", d, d)) - self._radius_sums

    def clearance(self, robot: placo.RobotWrapper) -> float:
        """A lower bound [m] on the smallest distance of any pair (:meth:`pair_clearances`)."""
        return float(self.pair_clearances(robot).min())

    def clear_of(self, robot: placo.RobotWrapper, distance_m: float) -> bool:
        """Whether every pair is provably farther apart than ``distance_m`` [m]
        (with :data:`CLEARANCE_SLACK_M` to spare)."""
        return self.clearance(robot) >= distance_m + CLEARANCE_SLACK_M
