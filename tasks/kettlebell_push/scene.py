"""Geometry of the ``kettlebell_push`` scene: a kettlebell on the floor and a goal marker.

World frame = task frame: on the floor at the kettlebell's nominal start, z up, x towards the
goal side. The kettlebell (``kettlebell_push_kettlebell``, free joint) has its origin at the
centre of its bottom face, z along its axis: a sphere (the bell, ``radius``) just above a flat
star-shaped base plate it stands on, and a box handle on top. The sphere makes every push act
along the line through its centre, as on a real bell. The goal is the
site ``kettlebell_push_goal`` (a flat disc on the floor, moved at reset), so the success
predicate reads it from the model.

Contact: the base plate has priority 1 (over the floor's 0), so its ``floor_friction`` is the
floor contact's friction; pushing at 5-10 cm height stays below the tipping limit
``friction * push height < base radius``. The bell is slippery for the fingers (see
:data:`BELL_CONTACT`). Friction cones are elliptic: MuJoCo's default pyramidal cone is
anisotropic, and a kettlebell pushed hard at 20-40 deg to the world axes slides off at 45 deg.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from tasks.objects import add_star_plate
from tasks.scene_kit import base_scene

NAME = "kettlebell_push"
BODY = f"{NAME}_kettlebell"
JOINT = f"{NAME}_kettlebell_free"
GOAL_SITE = f"{NAME}_goal"
LB_TO_KG = 0.45359237
RGBA = (0.12, 0.12, 0.13, 1.0)
BASE_PLATE_M = 0.008  # m, thickness of the flat base
#: stiff, critically damped floor contact: the heavy bell does not sink in and rock when pushed
BASE_CONTACT = dict(solref=[0.01, 1.0], solimp=[0.95, 0.99, 0.001, 0.5, 2.0])
BELL_CLEARANCE_M = 0.004  # m, the bell sphere's lowest point above the bottom face
#: painted cast iron against the finger pads: slippery (priority 2 wins over the pads' 1), so a
#: push acts along the contact normal, through the bell's centre, and does not spin it
BELL_CONTACT = dict(friction=[0.2, 0.005, 0.0001], condim=3, priority=2)


@dataclass(frozen=True)
class KettlebellSize:
    """Dimensions [m] and mass [kg] of one kettlebell (a 10 lb bell is about 13 cm across)."""

    mass: float
    radius: float  # the bell: a sphere of this radius
    handle_height: float  # top of the handle above the bell's top
    base_radius: float  # corner radius of the flat base plate

    @property
    def bell_centre_z(self) -> float:
        """Height of the bell's centre above the bottom face [m]: the sphere clears the floor by 4 mm."""
        return self.radius + BELL_CLEARANCE_M

    @property
    def height(self) -> float:
        """Overall height [m]."""
        return self.bell_centre_z + self.radius + self.handle_height

    @classmethod
    def for_weight(cls, weight_lb: int) -> KettlebellSize:
        scale = (weight_lb / 10.0) ** (1.0 / 3.0)  # same density, scaled linearly
        return cls(weight_lb * LB_TO_KG, 0.065 * scale, 0.06 * scale, 0.062 * scale)


def build_scene(size: KettlebellSize, floor_friction: float, goal_radius: float) -> mujoco.MjSpec:
    spec = base_scene(NAME, camera_pos=(0.5, -2.0, 1.4), camera_target=(0.5, 0.0, 0.1))
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC  # isotropic floor friction (see the module docstring)
    spec.worldbody.add_site(
        name=GOAL_SITE, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[goal_radius, 0.001, 0.0],
        pos=[1.0, 0.0, 0.001], rgba=[0.2, 0.8, 0.3, 0.5],
    )
    r, zc = size.radius, size.bell_centre_z
    kb = spec.worldbody.add_body(
        name=BODY, mass=size.mass, ipos=[0.0, 0.0, zc], explicitinertial=True,
        inertia=[0.4 * size.mass * r**2] * 3,
    )
    kb.add_freejoint(name=JOINT)
    add_star_plate(kb, f"{BODY}_base", size.base_radius, (0.0, BASE_PLATE_M), rgba=RGBA,
                   friction=[floor_friction, 0.005, 0.0001], condim=3, priority=1, **BASE_CONTACT)
    kb.add_geom(
        name=f"{BODY}_bell", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0.0, 0.0], pos=[0.0, 0.0, zc],
        rgba=list(RGBA), mass=0.0, **BELL_CONTACT,
    )
    # handle: two posts and a bar across the kettlebell's x axis
    post = 0.01
    span = 0.55 * r
    top = zc + r + size.handle_height
    post_bottom = zc + 0.6 * r
    for side, sx in (("left", -1.0), ("right", 1.0)):
        kb.add_geom(
            name=f"{BODY}_handle_{side}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[post, post, (top - post_bottom) / 2],
            pos=[sx * span, 0.0, (top + post_bottom) / 2], rgba=list(RGBA), mass=0.0,
        )
    kb.add_geom(
        name=f"{BODY}_handle_bar", type=mujoco.mjtGeom.mjGEOM_BOX, size=[span + post, post, post],
        pos=[0.0, 0.0, top - post], rgba=list(RGBA), mass=0.0,
    )
    return spec
