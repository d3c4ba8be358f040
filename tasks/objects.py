"""Primitive-geometry building blocks shared by the manipulation tasks, and free-body pose I/O.

Collision geometry is boxes only (cylinders are drawn, never collided): MuJoCo's box-box and
box-plane collisions give several contact points per pair, so objects rest without rocking or
creeping, which a cylinder collider (one general-convex contact point per pair) does not.

A round object (cup, kettlebell) is a **wall** of planks on a 16-gon (:func:`add_round_wall`,
what fingers touch) standing a little above a **plate** (:func:`add_star_plate`, what it rests
on), so it rests on four-point box contacts and the planks never touch the table.
* :func:`add_table`: a table top with four legs; :func:`add_pedestal`: a column a fixed-base arm
  stands on.
* :func:`set_free_pose` / :func:`free_pose`: the pose of a body on a free joint.

Units: metres, kilograms; poses ``(4, 4)``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo

#: number of planks in a round wall (a 16-gon)
ROUND_WALL_SIDES = 16


def add_round_wall(
    body: mujoco.MjsBody,
    name: str,
    apothem: float,
    thickness: float,
    z_range: tuple[float, float],
    rgba=(0.9, 0.9, 0.9, 1.0),
    sides: int = ROUND_WALL_SIDES,
    **contact,
) -> list[mujoco.MjsGeom]:
    """A vertical ``sides``-gon wall of planks whose outer faces lie ``apothem`` from the body z axis.

    Plank ``k`` faces direction ``2 pi k / sides``; ``z_range`` = (bottom, top) in the body
    frame. ``contact`` goes to every plank (``friction``, ``condim``, ``solref``, ``solimp``,
    ``priority``). Planks are massless (the owner sets its inertia explicitly) and hidden
    (group 3); draw the object with a visual geom.
    """
    half_side = apothem * np.tan(np.pi / sides) + 1e-4  # neighbours meet at the vertices
    z0, z1 = z_range
    geoms = []
    for k in range(sides):
        a = 2.0 * np.pi * k / sides
        r = apothem - thickness / 2.0
        geoms.append(
            body.add_geom(
                name=f"{name}_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[thickness / 2.0, half_side, (z1 - z0) / 2.0],
                pos=[r * np.cos(a), r * np.sin(a), (z0 + z1) / 2.0], quat=geo.matrix_to_quat(geo.yaw_rotation(a)),
                rgba=list(rgba), mass=0.0, group=3, **contact,
            )
        )
    return geoms


def add_star_plate(
    body: mujoco.MjsBody, name: str, corner_radius: float, z_range: tuple[float, float], rgba=(0.9, 0.9, 0.9, 1.0),
    **contact,
) -> list[mujoco.MjsGeom]:
    """A flat plate: two squares rotated by 45 deg (an 8-pointed star) whose corners reach ``corner_radius``.

    Flat-bottomed objects rest on it: box-box and box-plane contacts give four points per
    square, so the object stands still. Massless and hidden, like :func:`add_round_wall`.
    """
    half = corner_radius / np.sqrt(2.0)
    z0, z1 = z_range
    return [
        body.add_geom(
            name=f"{name}_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, (z1 - z0) / 2.0],
            pos=[0.0, 0.0, (z0 + z1) / 2.0], quat=geo.matrix_to_quat(geo.yaw_rotation(k * np.pi / 4.0)),
            rgba=list(rgba), mass=0.0, group=3, **contact,
        )
        for k in range(2)
    ]


def add_visual_cylinder(body: mujoco.MjsBody, name: str, radius: float, z_range: tuple[float, float], rgba) -> None:
    """A cylinder that is only drawn (no collisions, no mass)."""
    z0, z1 = z_range
    body.add_geom(
        name=name, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[radius, (z1 - z0) / 2.0, 0.0],
        pos=[0.0, 0.0, (z0 + z1) / 2.0], rgba=list(rgba), contype=0, conaffinity=0, mass=0.0,
    )


def add_table(
    spec: mujoco.MjSpec, name: str, centre_xy, half_size_xy, height: float, top_thickness: float = 0.03,
    rgba=(0.55, 0.4, 0.25, 1.0),
) -> None:
    """A static table whose top surface is ``height`` above the floor (world frame, z up)."""
    cx, cy = centre_xy
    hx, hy = half_size_xy
    t = top_thickness / 2.0
    spec.worldbody.add_geom(
        name=f"{name}_top", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, t], pos=[cx, cy, height - t],
        rgba=list(rgba), friction=[1.0, 0.005, 0.0001],
    )
    leg_half = (height - top_thickness) / 2.0
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        spec.worldbody.add_geom(
            name=f"{name}_leg{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.02, leg_half],
            pos=[cx + sx * (hx - 0.03), cy + sy * (hy - 0.03), leg_half], rgba=list(rgba),
        )


def add_pedestal(spec: mujoco.MjSpec, name: str, xy, height: float, half_width: float = 0.1) -> None:
    """A static square column from the floor to ``height``; a fixed-base arm is mounted on top."""
    spec.worldbody.add_geom(
        name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[half_width, half_width, height / 2.0],
        pos=[xy[0], xy[1], height / 2.0], rgba=[0.3, 0.3, 0.32, 1.0],
    )


def free_joint_address(model: mujoco.MjModel, joint: str) -> tuple[int, int]:
    """``(qpos address, dof address)`` of free joint ``joint``."""
    j = model.joint(joint)
    return int(j.qposadr[0]), int(j.dofadr[0])


def set_free_pose(model: mujoco.MjModel, data: mujoco.MjData, joint: str, T_world_body: np.ndarray) -> None:
    """Teleport the body on free joint ``joint`` to ``T_world_body`` at rest (no forward call)."""
    qadr, dadr = free_joint_address(model, joint)
    p, q = geo.transform_to_pose(T_world_body)
    data.qpos[qadr : qadr + 3] = p
    data.qpos[qadr + 3 : qadr + 7] = q
    data.qvel[dadr : dadr + 6] = 0.0


def free_pose(model: mujoco.MjModel, data: mujoco.MjData, joint: str) -> np.ndarray:
    """``T_world_body`` of the body on free joint ``joint``, from ``qpos``."""
    qadr, _ = free_joint_address(model, joint)
    return geo.pose_to_transform(data.qpos[qadr : qadr + 3], data.qpos[qadr + 3 : qadr + 7])


def free_velocity(model: mujoco.MjModel, data: mujoco.MjData, joint: str) -> np.ndarray:
    """``(6,)`` velocity of a free body: linear (world frame) [m/s], angular (body frame) [rad/s]."""
    _, dadr = free_joint_address(model, joint)
    return data.qvel[dadr : dadr + 6].copy()


def geoms_in_contact(model: mujoco.MjModel, data: mujoco.MjData, a: set[int], b: set[int] | None = None) -> bool:
    """Whether any active contact joins a geom of ``a`` with one of ``b`` (``None``: any geom not in ``a``)."""
    for i in range(data.ncon):
        c = data.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        for x, y in ((g1, g2), (g2, g1)):
            if x in a and (y not in a if b is None else y in b):
                return True
    return False


def body_geoms(model: mujoco.MjModel, body: str) -> set[int]:
    """Ids of the geoms of ``body``."""
    bid = model.body(body).id
    return {i for i in range(model.ngeom) if model.geom_bodyid[i] == bid}


def geoms_with_prefix(model: mujoco.MjModel, prefix: str) -> set[int]:
    """Ids of the geoms whose name starts with ``prefix`` (a task's own geometry)."""
    return {i for i in range(model.ngeom) if (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or "").startswith(prefix)}
