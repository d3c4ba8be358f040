"""Geometry of the ``ball_toss`` scene: a low stand with a tennis ball, and an open bin.

World frame = task frame: on the floor below the ball's nominal position, z up, x towards
the bin. Ball (``ball_toss_ball``, free joint): a sphere of :data:`BALL_RADIUS`, 58 g. Stand:
a small table of ``stand_height`` centred on the origin. Bin: an open box (inner half size
:data:`BIN_HALF_SIZE`, walls :data:`BIN_HEIGHT` high) on the floor at ``(bin_distance, 0)``.

Ball contact (priority 2, so it wins over the finger pads' 1): friction 1.0 with torsional
and rolling friction (condim 6) so it neither spins nor rolls in the grasp and comes to rest
on the stand and in the bin, a stiff critically damped contact (solref 0.01 s, ratio 1: a
dead ball, no bounce out of the bin) and a hard impedance (solimp 0.95-0.99 over 1 mm).
"""

from __future__ import annotations

import mujoco

from tasks.objects import add_pedestal, add_table
from tasks.scene_kit import base_scene

NAME = "ball_toss"
BALL_BODY = f"{NAME}_ball"
BALL_JOINT = f"{NAME}_ball_free"
BALL_RADIUS = 0.0335  # m (6.7 cm tennis ball)
BALL_MASS = 0.058  # kg
STAND_HALF_SIZE = (0.15, 0.15)  # m
BIN_HALF_SIZE = 0.15  # m, inner half width
BIN_HEIGHT = 0.15  # m
BIN_WALL = 0.01  # m
PEDESTAL_HALF_WIDTH = 0.09  # m
BALL_CONTACT = dict(
    friction=[1.0, 0.005, 0.0005], condim=6, solref=[0.01, 1.0], solimp=[0.95, 0.99, 0.001, 0.5, 2.0], priority=2
)


def build_scene(stand_height: float, bin_x: float, fixed_mount_xy: tuple[float, float] | None) -> mujoco.MjSpec:
    spec = base_scene(NAME, camera_pos=(0.45, -1.9, 1.3), camera_target=(0.45, 0.0, 0.3))
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC  # isotropic friction
    add_table(spec, f"{NAME}_stand", (0.0, 0.0), STAND_HALF_SIZE, stand_height, rgba=(0.5, 0.5, 0.55, 1.0))
    if fixed_mount_xy is not None:
        add_pedestal(spec, f"{NAME}_pedestal", fixed_mount_xy, stand_height, PEDESTAL_HALF_WIDTH)
    _add_bin(spec, bin_x)
    ball = spec.worldbody.add_body(name=BALL_BODY, pos=[0.0, 0.0, stand_height + BALL_RADIUS])
    ball.add_freejoint(name=BALL_JOINT)
    ball.add_geom(
        name=f"{BALL_BODY}_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[BALL_RADIUS, 0.0, 0.0], mass=BALL_MASS,
        rgba=[0.8, 0.95, 0.2, 1.0], **BALL_CONTACT,
    )
    return spec


def _add_bin(spec: mujoco.MjSpec, bin_x: float) -> None:
    h, w, t = BIN_HALF_SIZE, BIN_HEIGHT, BIN_WALL
    rgba = [0.25, 0.35, 0.7, 1.0]
    spec.worldbody.add_geom(
        name=f"{NAME}_bin_floor", type=mujoco.mjtGeom.mjGEOM_BOX, size=[h + t, h + t, t / 2],
        pos=[bin_x, 0.0, t / 2], rgba=rgba,
    )
    for i, (dx, dy, sx, sy) in enumerate(((h + t / 2, 0, t / 2, h + t), (-h - t / 2, 0, t / 2, h + t),
                                          (0, h + t / 2, h + t, t / 2), (0, -h - t / 2, h + t, t / 2))):
        spec.worldbody.add_geom(
            name=f"{NAME}_bin_wall{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx, sy, w / 2],
            pos=[bin_x + dx, dy, w / 2], rgba=rgba,
        )
