"""A static crawl: one foot at a time, the CoM kept over the other three.

The gait works in the IK world ``W`` on the foot *anchors* ``(4, 3)`` (sphere centres, legs FL,
FR, RL, RR). Its *feet frame* is the centroid of the anchors with the yaw of the rear-to-front
direction; the base reference (height, level, yaw) is the default standing pose placed in
that frame, so as the feet move the body follows.

When the base should be somewhere else (``goal``: x, y [m], yaw [rad] of the feet frame) by
more than ``step_trigger_m`` / ``step_trigger_yaw_rad``, a cycle starts: the new feet frame is
the current one moved towards the goal by at most ``max_step_m`` / ``max_step_yaw_rad``;
footholds are the standing-pose feet in it. Legs go RL, FL, RR, FR. Each leg first shifts:
the support polygon is still all four feet and the CoM target becomes the centroid of the
other three; after at least ``shift_s`` and once the IK's CoM is inside that triangle by the
margin, the swing starts: the polygon is the triangle and the foot follows a
``step_height_m`` arc for ``swing_s`` (``sin^2`` height profile, smoothstep along the ground:
zero velocity at lift-off and touchdown) onto its foothold, where it becomes the new anchor.

Status: experimental (``stepping`` is off by default). On the MuJoCo floor scene with the soft
leg PD (kp 40) one cycle with the default timings completes (about 7 cm of base travel per
cycle of about 3 s, tilt under 10 deg); faster settings (longer steps, faster CoM shifts) tip
the robot over. A learned or dynamic (MPC) gait is what pushing over 80-120 cm really needs.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions

SWING_ORDER = (2, 0, 3, 1)  # RL, FL, RR, FR


def feet_frame(anchors: np.ndarray) -> tuple[np.ndarray, float]:
    """Centroid ``(2,)`` [m] and yaw [rad] of four foot positions ``(4, 3)`` (FL, FR, RL, RR)."""
    front = 0.5 * (anchors[0, :2] + anchors[1, :2])
    rear = 0.5 * (anchors[2, :2] + anchors[3, :2])
    d = front - rear
    return anchors[:, :2].sum(axis=0) / 4, float(np.arctan2(d[1], d[0]))  # sum / 4: ``mean``'s numbers


def frame_height(anchors: np.ndarray, feet_in_frame_height: float) -> float:
    """z [m] in ``W`` of a gait's frame: the anchors' ``(4, 3)`` mean height less the default
    feet's mean height in that frame (a gait keeps the latter, a constant)."""
    return anchors[:, 2].sum() / 4 - feet_in_frame_height


def planar_frame(centre: np.ndarray, yaw: float, z: float = 0.0) -> np.ndarray:
    """``(4, 4)`` frame at ``(centre[0], centre[1], z)`` [m] turned by ``yaw`` [rad] about z."""
    return geo.make_transform(geo.yaw_rotation(yaw), np.array([centre[0], centre[1], z]))


def stance_in_feet_frame(
    T_floor_base: np.ndarray, feet_floor: np.ndarray, com_floor: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A standing pose (base ``(4, 4)``, feet ``(4, 3)``, CoM ``(3,)``, on a floor at ``z = 0``)
    in its own feet frame (:func:`feet_frame`, on the floor): ``(T_feet_base, feet, com)``."""
    T_floor_feet = planar_frame(*feet_frame(feet_floor))
    T_feet_floor = geo.invert_transform(T_floor_feet)
    return (
        geo.relative_transform(T_floor_feet, T_floor_base),
        geo.transform_points(T_feet_floor, feet_floor),
        geo.transform_points(T_feet_floor, com_floor),
    )


def inside(point: np.ndarray, polygon: np.ndarray, margin: float) -> bool:
    """Whether ``point`` ``(2,)`` lies inside the convex ``polygon`` ``(k, 2)`` by ``margin`` [m]."""
    c = polygon.mean(axis=0)
    order = np.argsort(np.arctan2(polygon[:, 1] - c[1], polygon[:, 0] - c[0]))  # counter-clockwise
    ring = polygon[order]
    for a, b in zip(ring, np.roll(ring, -1, axis=0)):
        edge = b - a
        normal = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)  # outward for CCW order
        if (point - a) @ normal > -margin:
            return False
    return True


class CrawlGait:
    """The crawl of the module docstring. ``T_floor_base`` and ``feet_floor`` ``(4, 3)`` describe
    the default standing pose (base and foot centres on a floor at ``z = 0``)."""

    def __init__(self, options: PlacoWbcOptions, T_floor_base: np.ndarray, feet_floor: np.ndarray, com_floor: np.ndarray) -> None:
        self.options = options
        #: the default pose in its feet frame: base (4, 4), feet (4, 3), CoM (3,)
        self.T_feet_base, self.feet_in_frame, self.com_in_frame = stance_in_feet_frame(T_floor_base, feet_floor, com_floor)
        self._feet_in_frame_height = self.feet_in_frame[:, 2].mean()
        self.anchors = np.zeros((4, 3))
        # anchors' bytes, then T_W_feet, T_W_base and the default pose's CoM (x, y) over them
        self._frames: tuple[bytes, np.ndarray, np.ndarray, np.ndarray] = (b"", np.eye(4), np.eye(4), np.zeros(2))
        self.stance = np.ones(4, dtype=bool)  #: feet on the ground (for the base estimate)
        self.phase = "idle"  #: "idle", "shift" or "swing"
        self.leg = -1  #: leg being moved (index in FL, FR, RL, RR) or -1
        self._order: list[int] = []
        self._footholds = np.zeros((4, 3))
        self._t_phase = 0.0
        self.steps_taken = 0

    def reset(self, anchors: np.ndarray) -> None:
        self.anchors = np.array(anchors, dtype=np.float64)
        self.stance[:] = True
        self.phase, self.leg, self._order = "idle", -1, []
        self.steps_taken = 0

    @property
    def walking(self) -> bool:
        return self.phase != "idle"

    #: the crawl moves the body only with the feet: the CoM target never runs away
    speed = 0.0
    #: :meth:`update` plans on its anchors alone (no measured feet needed)
    uses_measured_feet = False

    @property
    def tcp_weight_scale(self) -> float:
        """Scale of the IK's TCP weights: lowered while a foot is moved (``walking_tcp_weight_scale``)."""
        return self.options.walking_tcp_weight_scale if self.walking else 1.0

    def frame(self) -> tuple[np.ndarray, float]:
        """Centre ``(2,)`` [m] and yaw [rad] of the feet frame in ``W``."""
        return feet_frame(self.anchors)

    def T_W_feet(self) -> np.ndarray:
        """The feet frame ``(4, 4)`` in ``W``, at :func:`frame_height` (read-only)."""
        return self._frames_now()[0]

    def base_reference(self) -> np.ndarray:
        """``T_W_base`` ``(4, 4)`` of the default stance over the current anchors (the base
        task's target; read-only)."""
        return self._frames_now()[1]

    def _frames_now(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(T_W_feet, T_W_base, com_xy)`` (read-only), computed again only when the anchors
        have changed (the base and CoM references ask for them every control step; they change
        with a foothold)."""
        key = self.anchors.tobytes()
        if key != self._frames[0]:
            T_W_feet = planar_frame(*feet_frame(self.anchors), frame_height(self.anchors, self._feet_in_frame_height))
            T_W_base = T_W_feet @ self.T_feet_base
            com_xy = geo.transform_points(T_W_feet, self.com_in_frame)[:2]
            for a in (T_W_feet, T_W_base, com_xy):
                a.flags.writeable = False
            self._frames = (key, T_W_feet, T_W_base, com_xy)
        return self._frames[1:]

    def com_reference(self) -> np.ndarray:
        """CoM target ``(2,)`` in ``W``: where the default pose puts it over the four anchors, or
        the centroid of the three stance feet while a leg is being moved."""
        if self.phase != "idle":
            return np.delete(self.anchors[:, :2], self.leg, axis=0).mean(axis=0)
        return self._frames_now()[2].copy()

    def update(
        self, dt: float, goal: tuple[float, float, float] | None, com_xy: np.ndarray, feet_measured: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance by ``dt`` [s] towards ``goal`` (feet-frame x, y, yaw in ``W``, or None to stay);
        ``com_xy`` ``(2,)`` is the IK's CoM (a swing starts only once it is over the other feet);
        ``feet_measured`` is unused (the trot's signature).

        Returns the foot targets ``(4, 3)``, the support polygon feet ``(k, 2)`` (all four until
        the foot lifts) and the CoM target ``(2,)`` for the IK.
        """
        o = self.options
        if self.phase == "idle" and goal is not None and o.stepping:
            c, yaw = feet_frame(self.anchors)
            d = np.asarray(goal[:2]) - c
            dyaw = geo.wrap_angle(goal[2] - yaw)
            if np.linalg.norm(d) > o.step_trigger_m or abs(dyaw) > o.step_trigger_yaw_rad:
                self._start_cycle(c, yaw, d, dyaw)
        targets = self.anchors.copy()
        if self.phase == "shift":
            self._t_phase += dt
            triangle = np.delete(self.anchors[:, :2], self.leg, axis=0)
            if self._t_phase >= o.shift_s and inside(com_xy, triangle, o.com_margin_m):
                self.phase, self._t_phase = "swing", 0.0
                self.stance[self.leg] = False
        elif self.phase == "swing":
            self._t_phase += dt
            s = min(self._t_phase / o.swing_s, 1.0)
            p0, p1 = self.anchors[self.leg], self._footholds[self.leg]
            foot = p0 + (p1 - p0) * (3.0 * s * s - 2.0 * s**3)
            foot[2] += o.step_height_m * np.sin(np.pi * s) ** 2
            targets[self.leg] = foot
            if s >= 1.0:
                self._touch_down()
                targets = self.anchors.copy()
        polygon = self.anchors[self.stance, :2]
        return targets, polygon, self.com_reference()

    def _start_cycle(self, c: np.ndarray, yaw: float, d: np.ndarray, dyaw: float) -> None:
        o = self.options
        n = np.linalg.norm(d)
        step = d * min(1.0, o.max_step_m / n) if n > 1e-9 else np.zeros(2)
        turn = float(np.clip(dyaw, -o.max_step_yaw_rad, o.max_step_yaw_rad))
        T_new = planar_frame(c + step, yaw + turn)
        footholds = geo.transform_points(T_new, self.feet_in_frame)
        footholds[:, 2] = self.anchors[:, 2]  # flat ground: keep each foot's height
        self._footholds = footholds
        self._order = list(SWING_ORDER)
        self._next_leg()

    def _next_leg(self) -> None:
        if not self._order:
            self.phase, self.leg = "idle", -1
            return
        self.leg = self._order.pop(0)
        self.phase, self._t_phase = "shift", 0.0

    def _touch_down(self) -> None:
        self.anchors[self.leg] = self._footholds[self.leg]
        self.stance[self.leg] = True
        self.steps_taken += 1
        self._next_leg()
