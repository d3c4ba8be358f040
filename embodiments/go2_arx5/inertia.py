"""Rigid-body inertia of primitive shapes and their composition.

An :class:`Inertial` is a mass [kg], a centre of mass ``com`` ``(3,)`` [m] in the link frame
and the rotational inertia ``inertia`` ``(3, 3)`` [kg m^2] about the centre of mass, with axes
parallel to the link frame. The Go2 + ARX5 description (:mod:`.description`) uses these
primitives where the published numbers give only a mass: every link is a solid box, cylinder,
capsule or sphere of the published mass, placed where the physical part sits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.errors import GeometryError


@dataclass(frozen=True)
class Inertial:
    """Mass properties of one link, expressed in the link frame (see the module docstring)."""

    mass: float
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    def __post_init__(self) -> None:
        com = np.asarray(self.com, dtype=np.float64).reshape(3)
        inertia = np.asarray(self.inertia, dtype=np.float64).reshape(3, 3)
        if self.mass <= 0.0:
            raise GeometryError(f"a link mass must be positive, got {self.mass} kg")
        if not np.allclose(inertia, inertia.T, atol=1e-12):
            raise GeometryError("inertia tensor must be symmetric")
        if np.linalg.eigvalsh(inertia).min() < -1e-12:
            raise GeometryError("inertia tensor must be positive semi-definite")
        object.__setattr__(self, "com", com)
        object.__setattr__(self, "inertia", inertia)

    def transformed(self, T_parent_link: np.ndarray) -> Inertial:
        """The same body expressed in a parent frame, given the link pose ``T_parent_link``."""
        R = T_parent_link[:3, :3]
        return Inertial(self.mass, R @ self.com + T_parent_link[:3, 3], R @ self.inertia @ R.T)

    def principal(self) -> tuple[np.ndarray, np.ndarray]:
        """Principal moments ``(3,)`` [kg m^2] and axes ``R`` ``(3, 3)`` (columns, det +1)."""
        moments, axes = np.linalg.eigh(self.inertia)
        if np.linalg.det(axes) < 0.0:
            axes[:, 0] = -axes[:, 0]
        return moments, axes


def combine(parts: list[Inertial]) -> Inertial:
    """One inertial equivalent to several rigid parts expressed in the same frame."""
    mass = sum(p.mass for p in parts)
    com = sum(p.mass * p.com for p in parts) / mass
    inertia = np.zeros((3, 3))
    for p in parts:
        d = p.com - com
        inertia += p.inertia + p.mass * (d @ d * np.eye(3) - np.outer(d, d))  # parallel axis
    return Inertial(mass, com, inertia)


def box(mass: float, size: tuple[float, float, float], com: tuple[float, float, float] = (0, 0, 0)) -> Inertial:
    """Solid box with full edge lengths ``size`` [m] along the link axes."""
    x, y, z = size
    return Inertial(mass, np.asarray(com, float), mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y]))


def cylinder(mass: float, radius: float, length: float, axis: int, com: tuple[float, float, float] = (0, 0, 0)) -> Inertial:
    """Solid cylinder of ``radius`` and ``length`` [m] along link axis ``axis`` (0, 1, 2)."""
    moments = np.full(3, mass * (3.0 * radius**2 + length**2) / 12.0)
    moments[axis] = 0.5 * mass * radius**2
    return Inertial(mass, np.asarray(com, float), np.diag(moments))


def rod(mass: float, start: np.ndarray, end: np.ndarray, radius: float) -> Inertial:
    """Solid cylinder of ``radius`` [m] between two points of the link frame (a link's shaft)."""
    start = np.asarray(start, float)
    end = np.asarray(end, float)
    axis = end - start
    length = float(np.linalg.norm(axis))
    if length < 1e-9:
        raise GeometryError("a rod needs two distinct end points")
    u = axis / length
    i_axial = 0.5 * mass * radius**2
    i_radial = mass * (3.0 * radius**2 + length**2) / 12.0
    inertia = i_radial * np.eye(3) + (i_axial - i_radial) * np.outer(u, u)
    return Inertial(mass, 0.5 * (start + end), inertia)


def sphere(mass: float, radius: float, com: tuple[float, float, float] = (0, 0, 0)) -> Inertial:
    """Solid sphere of ``radius`` [m]."""
    return Inertial(mass, np.asarray(com, float), np.eye(3) * 0.4 * mass * radius**2)
