"""A trot: the diagonal leg pairs (FL + RR, FR + RL) swing in turn while the body moves on.

Like the crawl (:mod:`.gait`), the trot works in the IK world ``W`` on the foot *anchors*
``(4, 3)`` (sphere centres, legs FL, FR, RL, RR). Unlike the crawl, the body does not follow
the feet: a **body frame** ``P = (x, y, yaw)`` moves continuously in ``W`` with a commanded
velocity, and the feet follow it.

* **Velocity**: towards the ``goal`` (x, y, yaw of the feet frame in ``W``), proportional with
  ``trot_gain_1_s``, capped at ``trot_max_speed_m_s`` / ``trot_max_yaw_rate_rad_s`` and changed
  by at most ``trot_max_acceleration_m_s2`` (and the same in rad) per second. The controller
  sets the goal's yaw facing the target while walking (``walking_yaw_deadband_rad``).
* **Timing**: walking starts with ``trot_start_s`` on all four feet while the CoM moves over
  the diagonals' crossing (below). Then a pair swings for ``trot_swing_s``, both pairs stand
  for ``trot_double_support_s``, and the other pair swings. A swing foot follows a
  ``trot_step_height_m`` arc (``sin^2`` height, smoothstep along the ground) from where it left
  the ground to its **foothold**, recomputed every step (Raibert's rule): its place in the
  default stance under the body frame at touchdown, plus half the distance the body travels
  while that foot stands (``v (swing + 2 double support) / 2``).
* **Start and stop**: walking starts when the goal is more than ``trot_trigger_m`` /
  ``step_trigger_yaw_rad`` away. It stops at the end of a double support once the goal is
  within ``trot_stop_m`` (and ``trot_stop_yaw_rad``), the body frame at rest and every foot
  within ``trot_settle_m`` of its default place under it; until then the pairs keep swinging
  (at zero velocity they step in place onto the default footholds).
* **Anchors**: a landed foot is first anchored on its foothold; at the end of the double
  support it is re-anchored where the base estimate measures it (the real foot lands a
  centimetre or two off, and a two-foot base estimate on planned anchors turns that into
  degrees of yaw: the hand, half a metre ahead, swung 3 cm sideways).
* **For the IK**: the base reference is the default stance in the body frame (so the body is
  carried along at the commanded velocity). The CoM target is the body frame's origin, where
  the default feet's diagonals cross; standing, the default pose has its CoM 4 cm ahead of
  that (the arm's mass), and each diagonal pair would tip the body its own way. The support
  polygon is the four anchors (the swing feet's at lift-off): two stance feet are a line,
  which no CoM margin fits, so the trot relies on its short swings instead of static balance.
* **Measured** (floor scene, the kettlebell push's hand pose, pointing down with the finger tips
  2.5 cm above the floor, carried 0.8 m forward, ``benchmarks/walk_tracking.py``): mean TCP error 1.00 / 1.91 / 5.39 cm at
  0.05 / 0.1 / 0.2 m/s, no fall; the crawl on the same targets 14.4 / 17.2 / 18.3 cm.

``stepping`` switches stepping on; ``gait = "trot"`` picks this gait.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions
from embodiments.go2_arx5.placo_wbc.gait import feet_frame, frame_height, planar_frame, stance_in_feet_frame

PAIRS = ((0, 3), (1, 2))  # (FL, RR), (FR, RL)


class TrotGait:
    """The trot of the module docstring. ``T_floor_base`` and ``feet_floor`` ``(4, 3)`` describe
    the default standing pose (base and foot centres on a floor at ``z = 0``), ``com_floor``
    ``(3,)`` its CoM."""

    def __init__(self, options: PlacoWbcOptions, T_floor_base: np.ndarray, feet_floor: np.ndarray, com_floor: np.ndarray) -> None:
        self.options = options
        #: the default pose in its feet frame: base (4, 4), feet (4, 3), CoM (3,)
        self.T_feet_base, self.feet_in_frame, self.com_in_frame = stance_in_feet_frame(T_floor_base, feet_floor, com_floor)
        self._feet_in_frame_height = self.feet_in_frame[:, 2].mean()
        self.anchors = np.zeros((4, 3))
        self.stance = np.ones(4, dtype=bool)  #: feet on the ground (for the base estimate)
        self.phase = "idle"  #: "idle", "start", "swing" or "double_support"
        self.pair = 0  #: index into PAIRS of the pair swinging (or swinging next)
        self.body = np.zeros(3)  #: body frame (x, y [m], yaw [rad]) in W
        self.velocity = np.zeros(3)  #: its velocity (vx, vy [m/s] in W, yaw rate [rad/s])
        self._lift_off = np.zeros((4, 3))
        self._t_phase = 0.0
        self.steps_taken = 0  #: foot touchdowns since reset

    def reset(self, anchors: np.ndarray) -> None:
        self.anchors = np.array(anchors, dtype=np.float64)
        self.stance[:] = True
        self.phase, self.pair, self._t_phase = "idle", 0, 0.0
        c, yaw = feet_frame(self.anchors)
        self.body = np.array([c[0], c[1], yaw])
        self.velocity = np.zeros(3)
        self.steps_taken = 0

    @property
    def walking(self) -> bool:
        return self.phase != "idle"

    @property
    def speed(self) -> float:
        """Horizontal speed of the body frame [m/s]."""
        return float(np.hypot(self.velocity[0], self.velocity[1]))

    #: the hand keeps its full weight while trotting
    tcp_weight_scale = 1.0
    #: :meth:`update` re-anchors landed feet where the base estimate measures them
    uses_measured_feet = True

    def frame(self) -> tuple[np.ndarray, float]:
        """Centre ``(2,)`` [m] and yaw [rad] of the body frame in ``W``."""
        return self.body[:2].copy(), float(self.body[2])

    def _T_W_body(self, body: np.ndarray) -> np.ndarray:
        return planar_frame(body[:2], float(body[2]), frame_height(self.anchors, self._feet_in_frame_height))

    def base_reference(self) -> np.ndarray:
        """``T_W_base`` of the default stance in the body frame (the base task's target)."""
        return self._T_W_body(self.body) @ self.T_feet_base

    def com_reference(self) -> np.ndarray:
        """CoM target ``(2,)`` in ``W``: standing, the default pose's CoM in the body frame;
        walking, the body frame's origin (module docstring)."""
        if self.phase == "idle":
            return geo.transform_points(self._T_W_body(self.body), self.com_in_frame)[:2]
        return self.body[:2].copy()

    def default_feet(self, body: np.ndarray | None = None) -> np.ndarray:
        """The trot's footholds at rest ``(4, 3)`` under ``body`` (default: the body frame now),
        at the anchors' heights (flat ground)."""
        feet = geo.transform_points(self._T_W_body(self.body if body is None else body), self.feet_in_frame)
        feet[:, 2] = self.anchors[:, 2]
        return feet

    def update(
        self, dt: float, goal: tuple[float, float, float] | None, com_xy: np.ndarray, feet_measured: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance by ``dt`` [s] towards ``goal`` (body-frame x, y, yaw in ``W``, or None to stay).
        ``com_xy`` is unused (the crawl's signature); ``feet_measured`` ``(4, 3)`` are the feet
        in ``W`` by the base estimate: at the end of a double support the pair that just landed
        is anchored where it measures, not where it was planned to land. Returns the foot
        targets ``(4, 3)``, the support polygon ``(4, 2)`` and the CoM target ``(2,)``."""
        del com_xy
        o = self.options
        error = np.zeros(3) if goal is None else self._error(goal)
        if self.phase == "idle" and goal is not None and o.stepping and (
            np.hypot(error[0], error[1]) > o.trot_trigger_m or abs(error[2]) > o.step_trigger_yaw_rad
        ):
            self.phase, self.pair, self._t_phase = "start", 0, 0.0
        if self.phase == "start":  # all feet down while the CoM moves over the diagonals' crossing
            self._t_phase += dt
            if self._t_phase >= o.trot_start_s:
                self._start_swing(0)
        if self.phase not in ("idle", "start"):
            self._steer(dt, error)
            self.body = self.body + self.velocity * dt
        targets = self.anchors.copy()
        if self.phase == "swing":
            self._t_phase += dt
            s = min(self._t_phase / o.trot_swing_s, 1.0)
            footholds = self._footholds(o.trot_swing_s - self._t_phase)
            for leg in PAIRS[self.pair]:
                p0, p1 = self._lift_off[leg], footholds[leg]
                foot = p0 + (p1 - p0) * (3.0 * s * s - 2.0 * s**3)
                foot[2] += o.trot_step_height_m * np.sin(np.pi * s) ** 2
                targets[leg] = foot
            if s >= 1.0:
                for leg in PAIRS[self.pair]:
                    self.anchors[leg] = footholds[leg]
                    self.stance[leg] = True
                    self.steps_taken += 1
                targets = self.anchors.copy()
                self.phase, self._t_phase = "double_support", 0.0
                self.pair = 1 - self.pair
        elif self.phase == "double_support":
            self._t_phase += dt
            if self._t_phase >= o.trot_double_support_s:
                if feet_measured is not None:
                    for leg in PAIRS[1 - self.pair]:  # the pair that just landed
                        self.anchors[leg, :2] = feet_measured[leg, :2]
                if self._settled(error):
                    self.phase, self.velocity = "idle", np.zeros(3)
                else:
                    self._start_swing(self.pair)
        return targets, self.anchors[:, :2].copy(), self.com_reference()

    def _error(self, goal: tuple[float, float, float]) -> np.ndarray:
        return np.array([goal[0] - self.body[0], goal[1] - self.body[1], geo.wrap_angle(goal[2] - self.body[2])])

    def _steer(self, dt: float, error: np.ndarray) -> None:
        o = self.options
        wanted = o.trot_gain_1_s * error
        n = float(np.hypot(wanted[0], wanted[1]))
        if n > o.trot_max_speed_m_s:
            wanted[:2] *= o.trot_max_speed_m_s / n
        wanted[2] = min(max(float(wanted[2]), -o.trot_max_yaw_rate_rad_s), o.trot_max_yaw_rate_rad_s)
        self.velocity = self.velocity + np.clip(
            wanted - self.velocity, -o.trot_max_acceleration_m_s2 * dt, o.trot_max_acceleration_m_s2 * dt
        )

    def _footholds(self, time_to_touchdown: float) -> np.ndarray:
        """Footholds ``(4, 3)`` of Raibert's rule (module docstring) for a touchdown in
        ``time_to_touchdown`` [s]."""
        o = self.options
        at_touchdown = self.body + self.velocity * max(time_to_touchdown, 0.0)
        stance_s = o.trot_swing_s + 2.0 * o.trot_double_support_s
        feet = self.default_feet(at_touchdown)
        feet[:, :2] += 0.5 * stance_s * self.velocity[:2]
        return feet

    def _settled(self, error: np.ndarray) -> bool:
        o = self.options
        at_rest = float(np.hypot(error[0], error[1])) < o.trot_stop_m and abs(error[2]) < o.trot_stop_yaw_rad
        slow = self.speed < 0.02 and abs(self.velocity[2]) < 0.05
        placed = float(np.max(np.linalg.norm(self.anchors[:, :2] - self.default_feet()[:, :2], axis=1))) < o.trot_settle_m
        return at_rest and slow and placed

    def _start_swing(self, pair: int) -> None:
        self.pair = pair
        self.phase, self._t_phase = "swing", 0.0
        self._lift_off = self.anchors.copy()
        for leg in PAIRS[pair]:
            self.stance[leg] = False
