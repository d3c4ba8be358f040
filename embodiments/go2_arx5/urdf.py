"""A URDF of the Go2 + ARX5 (kinematics and inertia only, no meshes), from :mod:`.description`.

placo loads robots from URDF; this text is generated, never stored, so it cannot drift from
the MuJoCo and pinocchio models. Links and joints carry the description's names; fixed links
hang on joints named ``<link>_fixed``. Joint ``limit`` uses the datasheet effort and the URDF
velocity. No visual or collision elements (collisions are MuJoCo's business).
"""

from __future__ import annotations

import numpy as np

from embodiments.go2_arx5 import description as desc
from embodiments.go2_arx5.inertia import Inertial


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


def urdf_string() -> str:
    """The robot as URDF text, root link ``base`` (the floating base is added by the loader)."""
    out = ['<?xml version="1.0"?>\n<robot name="go2_arx5">\n']
    for link in desc.robot_links():
        out.append(f'  <link name="{link.name}">\n{_inertial(link.inertial)}  </link>\n')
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
