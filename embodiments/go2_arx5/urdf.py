"""A URDF of the Go2 + ARX5 (kinematics and inertia only, no meshes), from :mod:`.description`.

placo loads robots from URDF; this text is generated, never stored, so it cannot drift from
the MuJoCo and pinocchio models. Links and joints carry the description's names; fixed links
hang on joints named ``<link>_fixed``. Joint ``limit`` uses the datasheet effort and the URDF
velocity. No visual elements. The links named in ``collision_links`` carry their description
primitives as ``collision`` elements (the ``tcp`` link: the UMI gripper's boxes, fingers open),
for a kinematic self-collision check; URDF has no capsule, so a capsule becomes a cylinder
between its end points and a sphere at each end (the same solid). Collision elements are named
after the MuJoCo geoms, with ``_end0`` / ``_end1`` for a capsule's spheres.
"""

from __future__ import annotations

from collections.abc import Collection

import numpy as np

from embodiments.go2_arx5 import description as desc
from embodiments.go2_arx5.inertia import Inertial
from embodiments.go2_arx5.stance import rotation_to_vertical


def _f(values) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.atleast_1d(values))


def _inertial(inertial: Inertial) -> str:
    I = inertial.inertia
    return (
        f'    <inertial>\n      <origin xyz="{_f(inertial.com)}" rpy="0 0 0"/>\n'
        f'      <mass value="{_f(inertial.mass)}"/>\n'
        f'      <inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" ixz="{_f(I[0, 2])}" '
        f'iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>\n    </inertial>\n'
    )


#: rotation taking a URDF cylinder's z axis onto the description's cylinder axis (x, y, z)
_CYLINDER_RPY = {0: (0.0, np.pi / 2, 0.0), 1: (np.pi / 2, 0.0, 0.0), 2: (0.0, 0.0, 0.0)}


def _collision(name: str, xyz, rpy, geometry: str) -> str:
    return (
        f'    <collision name="{name}">\n      <origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>\n'
        f"      <geometry>{geometry}</geometry>\n    </collision>\n"
    )


def _collisions(g: desc.Geom) -> str:
    if g.kind == "box":
        return _collision(g.name, g.pos, (0, 0, 0), f'<box size="{_f(2 * np.asarray(g.size))}"/>')
    if g.kind == "sphere":
        return _collision(g.name, g.pos, (0, 0, 0), f'<sphere radius="{_f(g.size[0])}"/>')
    if g.kind == "cylinder":
        shape = f'<cylinder radius="{_f(g.size[0])}" length="{_f(2 * g.size[1])}"/>'
        return _collision(g.name, g.pos, _CYLINDER_RPY[g.axis], shape)
    a, b = np.asarray(g.fromto[:3], float), np.asarray(g.fromto[3:], float)
    R = rotation_to_vertical(b - a).T  # takes the cylinder's z onto the segment
    radius = g.size[0]
    shape = f'<cylinder radius="{_f(radius)}" length="{_f(np.linalg.norm(b - a))}"/>'
    ends = "".join(_collision(f"{g.name}_end{i}", p, (0, 0, 0), f'<sphere radius="{_f(radius)}"/>') for i, p in enumerate((a, b)))
    return _collision(g.name, 0.5 * (a + b), desc.matrix_to_rpy(R), shape) + ends


def urdf_string(collision_links: Collection[str] = ()) -> str:
    """The robot as URDF text, root link ``base`` (the floating base is added by the loader),
    with collision primitives on ``collision_links`` (module docstring)."""
    names = {link.name for link in desc.robot_links()}
    unknown = sorted(set(collision_links) - names)
    if unknown:
        raise ValueError(f"no links {unknown} in the go2_arx5 description; links: {sorted(names)}")
    out = ['<?xml version="1.0"?>\n<robot name="go2_arx5">\n']
    for link in desc.robot_links():
        geoms = (desc.gripper_geoms() if link.gripper else link.geoms) if link.name in collision_links else ()
        body = "".join(_collisions(g) for g in geoms)
        out.append(f'  <link name="{link.name}">\n{_inertial(link.inertial)}{body}  </link>\n')
        if link.parent is None:
            continue
        j = link.joint
        name = j.name if j is not None else f"{link.name}_fixed"
        kind = "revolute" if j is not None else "fixed"
        out.append(
            f'  <joint name="{name}" type="{kind}">\n    <parent link="{link.parent}"/>\n'
            f'    <child link="{link.name}"/>\n    <origin xyz="{_f(link.xyz)}" rpy="{_f(link.rpy)}"/>\n'
        )
        if j is not None:
            out.append(
                f'    <axis xyz="{_f(j.axis)}"/>\n'
                f'    <limit lower="{_f(j.lower)}" upper="{_f(j.upper)}" effort="{_f(j.effort)}" '
                f'velocity="{_f(j.velocity)}"/>\n'
            )
        out.append("  </joint>\n")
    out.append("</robot>\n")
    return "".join(out)
