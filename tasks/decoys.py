"""Decoys: drawn-only boxes put at random where a robot's own body or mount would stand.

A policy trained on hand-held demonstrations has only ever seen the task's table and objects.
On a robot, its wrist camera also sees what the hand-held gripper never had near it: a fixed
arm's pedestal past the table's near edge, a quadruped's body and thighs. Decoys are
demonstration-time domain randomisation for that: ``count`` boxes that are only drawn (no
collisions, no mass), redrawn at every reset inside a region of the task frame, with random
sizes, yaw and colours (half grey, half any colour).

* :func:`add_decoys` puts the boxes in a scene, each on a body of its own welded to the world
  (a body's pose is recomputed from the model at every forward pass; a world-body geom's is
  not), hidden until the first draw.
* :func:`draw_decoys` places them; all randomness comes from the ``rng`` it is given.

Units: metres; regions are axis-aligned boxes in the task frame, ``(lo, hi)`` each ``(3,)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from core import geometry as geo


@dataclass(frozen=True)
class DecoyRegion:
    """Where decoys go [m, task frame]: centres in ``centre_lo..centre_hi``, half extents in
    ``half_size_lo..half_size_hi``; every box ends below ``x_max`` (clear of the objects)."""

    centre_lo: tuple[float, float, float]
    centre_hi: tuple[float, float, float]
    half_size_lo: tuple[float, float, float]
    half_size_hi: tuple[float, float, float]
    x_max: float


def decoy_names(prefix: str, count: int) -> list[str]:
    """Body and geom names of ``count`` decoys: ``{prefix}_decoy{i}``."""
    return [f"{prefix}_decoy{i}" for i in range(count)]


def add_decoys(spec: mujoco.MjSpec, prefix: str, count: int) -> None:
    """``count`` drawn-only boxes, body and geom both named ``{prefix}_decoy{i}``, transparent
    until :func:`draw_decoys`."""
    for name in decoy_names(prefix, count):
        spec.worldbody.add_body(name=name).add_geom(
            name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.01, 0.01, 0.01], rgba=[0.5, 0.5, 0.5, 0.0],
            contype=0, conaffinity=0, mass=0.0,
        )


def draw_decoys(
    model: mujoco.MjModel, prefix: str, count: int, region: DecoyRegion, T_world_task: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """Place the ``count`` decoys of ``prefix`` at random in ``region``; edits ``model`` (pose,
    size, colour of those bodies and geoms only; the poses take effect at the next forward
    pass). Returns their ``(count, 2, 3)`` boxes ``(lo, hi)`` in the task frame (axis-aligned
    bounds of the yawed boxes), for tests and diagnostics."""
    lo, hi = np.asarray(region.centre_lo, float), np.asarray(region.centre_hi, float)
    size_lo, size_hi = np.asarray(region.half_size_lo, float), np.asarray(region.half_size_hi, float)
    bounds = np.zeros((count, 2, 3))
    for i, name in enumerate(decoy_names(prefix, count)):
        gid, bid = model.geom(name).id, model.body(name).id
        half = rng.uniform(size_lo, size_hi)
        yaw = rng.uniform(-np.pi, np.pi)
        centre = rng.uniform(lo, hi)
        # the yawed box's footprint half extents; pull it back so it ends before x_max
        c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
        reach = np.array([c * half[0] + s * half[1], s * half[0] + c * half[1], half[2]])
        centre[0] = min(centre[0], region.x_max - reach[0])
        if rng.uniform() < 0.5:
            rgb = np.full(3, rng.uniform(0.1, 0.9))
        else:
            rgb = rng.uniform(0.0, 1.0, 3)
        T_world_box = T_world_task @ geo.make_transform(geo.yaw_rotation(yaw), centre)
        model.body_pos[bid], model.body_quat[bid] = geo.transform_to_pose(T_world_box)
        model.geom_size[gid] = half
        model.geom_rbound[gid] = float(np.linalg.norm(half))
        model.geom_rgba[gid] = [*rgb, 1.0]
        bounds[i] = centre - reach, centre + reach
    return bounds
