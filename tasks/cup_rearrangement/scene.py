"""Geometry of the ``cup_rearrangement`` scene: a low table, an espresso cup, a saucer.

World frame: floor at z = 0. Task frame: on the table top at its centre, z up, x away from
the robot, so +y is the robot's left. Object frames (both bodies on free joints):

* cup (``cup_rearrangement_cup``): origin at the centre of its bottom face, z along its axis,
  +y towards the handle. Walls: a 16-gon of planks, apothem :data:`CUP_RADIUS`, height
  :data:`CUP_HEIGHT`, on a star-shaped foot; handle: a box loop on +y.
* saucer (``cup_rearrangement_saucer``): origin at the centre of its bottom face; a star plate
  reaching :data:`SAUCER_RADIUS`, thickness :data:`SAUCER_THICKNESS`.

Contact parameters live on the object geoms and take precedence over the finger pads'
(``priority`` 2 > the pads' 1), so the grasp behaves as specified here: friction 1.2 with
torsional friction (condim 4) so the cup neither slips down nor swings about the grasp axis,
a stiff critically damped contact (solref 0.01 s, ratio 1) and a hard impedance (solimp
0.95-0.99 over 1 mm) so it sits still between the pads and on the table.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from tasks.decoys import DecoyRegion, add_decoys
from tasks.objects import add_pedestal, add_round_wall, add_star_plate, add_table, add_visual_cylinder
from tasks.scene_kit import base_scene

NAME = "cup_rearrangement"
CUP_BODY = f"{NAME}_cup"
CUP_JOINT = f"{NAME}_cup_free"
SAUCER_BODY = f"{NAME}_saucer"
SAUCER_JOINT = f"{NAME}_saucer_free"

CUP_RADIUS = 0.03  # m, apothem of the wall prism (6 cm espresso cup)
CUP_HEIGHT = 0.06  # m
CUP_MASS = 0.09  # kg
CUP_WALL_THICKNESS = 0.004  # m
PLATE_THICKNESS = 0.004  # m, the cup's foot; the wall planks start halfway up it
HANDLE_REACH = 0.022  # m, how far the handle sticks out beyond the wall
HANDLE_BOTTOM, HANDLE_TOP = 0.015, 0.048  # m above the cup's bottom
SAUCER_RADIUS = 0.06  # m
SAUCER_THICKNESS = 0.01  # m
SAUCER_MASS = 0.15  # kg
TABLE_HALF_SIZE = (0.3, 0.35)  # m, half extents of the table top (x, y)
PEDESTAL_HALF_WIDTH = 0.09  # m

CUP_CONTACT = dict(
    friction=[1.2, 0.01, 0.0002], condim=4, solref=[0.01, 1.0], solimp=[0.95, 0.99, 0.001, 0.5, 2.0], priority=2
)
SAUCER_CONTACT = dict(
    friction=[1.0, 0.005, 0.0001], condim=3, solref=[0.01, 1.0], solimp=[0.95, 0.99, 0.001, 0.5, 2.0], priority=2
)
CUP_RGBA = (0.95, 0.95, 0.92, 1.0)
SAUCER_RGBA = (0.8, 0.85, 0.95, 1.0)


def decoy_region(table_height: float) -> DecoyRegion:
    """Past the table's near edge (task x < -0.25 m), from the floor to 0.12 m above the top:
    where the UR5e's pedestal and the Go2's body and thighs stand."""
    return DecoyRegion(
        centre_lo=(-0.7, -0.35, -table_height), centre_hi=(-0.25, 0.35, 0.12),
        half_size_lo=(0.03, 0.03, 0.03), half_size_hi=(0.15, 0.15, 0.15), x_max=-0.25,
    )


def build_scene(table_height: float, fixed_mount_xy: tuple[float, float] | None, decoys: int = 0) -> mujoco.MjSpec:
    """The world without the robot; a pedestal up to the table height at ``fixed_mount_xy`` (world);
    ``decoys`` hidden drawn-only boxes (:mod:`tasks.decoys`, placed at reset)."""
    spec = base_scene(NAME, camera_pos=(0.9, -0.9, table_height + 0.8), camera_target=(0.0, 0.0, table_height))
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC  # isotropic friction
    add_table(spec, f"{NAME}_table", (0.0, 0.0), TABLE_HALF_SIZE, table_height)
    if fixed_mount_xy is not None:
        add_pedestal(spec, f"{NAME}_pedestal", fixed_mount_xy, table_height, PEDESTAL_HALF_WIDTH)
    _add_cup(spec)
    _add_saucer(spec)
    add_decoys(spec, NAME, decoys)
    return spec


def _add_cup(spec: mujoco.MjSpec) -> None:
    cup = spec.worldbody.add_body(
        name=CUP_BODY, mass=CUP_MASS, ipos=[0.0, 0.003, CUP_HEIGHT * 0.45],
        inertia=_cylinder_inertia(CUP_MASS, CUP_RADIUS, CUP_HEIGHT), explicitinertial=True,
    )
    cup.add_freejoint(name=CUP_JOINT)
    add_round_wall(cup, f"{CUP_BODY}_wall", CUP_RADIUS, CUP_WALL_THICKNESS, (PLATE_THICKNESS / 2, CUP_HEIGHT), **CUP_CONTACT)
    add_star_plate(cup, f"{CUP_BODY}_base", CUP_RADIUS * 0.9, (0.0, PLATE_THICKNESS), **CUP_CONTACT)
    add_visual_cylinder(cup, f"{CUP_BODY}_visual", CUP_RADIUS, (0.0, CUP_HEIGHT), CUP_RGBA)
    # handle: an outer bar and two arms joining it to the wall (on the cup's +y)
    r0 = CUP_RADIUS * 0.98
    bar_y = r0 + HANDLE_REACH - 0.003
    zc, hz = (HANDLE_BOTTOM + HANDLE_TOP) / 2, (HANDLE_TOP - HANDLE_BOTTOM) / 2
    cup.add_geom(
        name=f"{CUP_BODY}_handle_bar", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.004, 0.003, hz],
        pos=[0.0, bar_y, zc], rgba=list(CUP_RGBA), mass=0.0, **CUP_CONTACT,
    )
    for part, z in (("upper", HANDLE_TOP - 0.003), ("lower", HANDLE_BOTTOM + 0.003)):
        cup.add_geom(
            name=f"{CUP_BODY}_handle_{part}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.004, (bar_y - r0) / 2, 0.003],
            pos=[0.0, (bar_y + r0) / 2, z], rgba=list(CUP_RGBA), mass=0.0, **CUP_CONTACT,
        )
    cup.add_geom(  # a dark disc on top, so the cup reads as a cup in the camera
        name=f"{CUP_BODY}_coffee", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[CUP_RADIUS * 0.9, 0.001, 0.0],
        pos=[0.0, 0.0, CUP_HEIGHT + 0.0005], rgba=[0.25, 0.15, 0.08, 1.0], contype=0, conaffinity=0, mass=0.0,
    )


def _add_saucer(spec: mujoco.MjSpec) -> None:
    saucer = spec.worldbody.add_body(
        name=SAUCER_BODY, mass=SAUCER_MASS, ipos=[0.0, 0.0, SAUCER_THICKNESS / 2],
        inertia=_cylinder_inertia(SAUCER_MASS, SAUCER_RADIUS, SAUCER_THICKNESS), explicitinertial=True,
    )
    saucer.add_freejoint(name=SAUCER_JOINT)
    add_star_plate(saucer, f"{SAUCER_BODY}_disc", SAUCER_RADIUS, (0.0, SAUCER_THICKNESS), **SAUCER_CONTACT)
    add_visual_cylinder(saucer, f"{SAUCER_BODY}_visual", SAUCER_RADIUS, (0.0, SAUCER_THICKNESS), SAUCER_RGBA)


def _cylinder_inertia(mass: float, radius: float, height: float) -> list[float]:
    """Principal inertia [kg m^2] of a solid cylinder about its centre of mass."""
    ixx = mass * (3 * radius**2 + height**2) / 12.0
    return [ixx, ixx, mass * radius**2 / 2.0]


def handle_yaw(R_task_cup: np.ndarray) -> float:
    """Direction [rad] of the handle (the cup's +y) projected on the task's xy plane."""
    y = R_task_cup[:, 1]
    return float(np.arctan2(y[1], y[0]))


#: the handle's target direction in the task frame [rad] (+y, the robot's left)
HANDLE_TARGET_YAW = np.pi / 2


def handle_error(R_task_cup: np.ndarray) -> float:
    """Signed angle [rad] from the handle's target direction (task +y) to the handle's, in [-pi, pi)."""
    return float(geo.wrap_angle(handle_yaw(R_task_cup) - HANDLE_TARGET_YAW))


def cup_transform(x: float, y: float, handle_yaw_rad: float, z: float = 0.0) -> np.ndarray:
    """``T_task_cup`` of an upright cup whose handle points along ``handle_yaw_rad``."""
    return geo.make_transform(geo.yaw_rotation(handle_yaw_rad - np.pi / 2), np.array([x, y, z]))
