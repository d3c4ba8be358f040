"""Scripted expert for ``ball_toss``: grasp the ball, wind up, throw it into the bin.

Reads ``ball_position``, ``ball_radius``, ``bin_position`` (task frame, see
:mod:`tasks.ball_toss.task`).

Phases:

* ``pick``: top-down over the ball, down until the finger tips are :data:`GRASP_BELOW_M`
  below its centre, close, hold; the width must match the ball's diameter, else ``pick``
  again. Re-planned while the fingers are open if the ball rolled away (> 1 cm).
* ``lift``: up :data:`LIFT_M`, hold; the ball's position in the TCP frame is measured. A ball
  that stayed behind sends it back to ``pick``.
* ``windup``: turn the TCP towards the bin, pitched down by :data:`THROW_START_PITCH_RAD`, and
  go to the start of the throw; a ball that moved in the hand by more than :data:`SLIP_M`
  sends it back to ``pick``. The windup's plan already holds the throw, so the release time
  does not depend on when the policy is called.
* ``throw`` (committed): along a straight line at
  :data:`THROW_ELEVATION_RAD` above the horizontal, accelerate at :data:`THROW_ACCEL_M_S2`
  to the release speed, coast :data:`COAST_S`, open the gripper at the release point, coast,
  decelerate. The release speed is the ballistic one that carries the ball's centre from the
  release point :data:`RELEASE_OFFSET` to :data:`AIM_HEIGHT_M` above the bin's centre; the
  coasting lets the lagging hand reach the planned speed before the release. While it speeds
  up the hand turns level (a wrist flick), so at the release it points at the bin and the
  ball leaves between the open finger tips, nothing above or below it.
* ``done``: hold.

Speeds of ordinary moves stay under the configured limits; only the throw is fast (about
1.9 m/s at the release).
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.errors import ConfigError
from core.umi import R_TCP_FORWARD
from core.values import Observation
from policies.scripted.behaviour import Behaviour
from policies.scripted.plan import Plan
from policies.scripted.poses import tcp_down

OPEN_M = 0.085
CLOSED_M = 0.0
GRAVITY_M_S2 = 9.81
GRASP_BELOW_M = 0.015  # finger tips below the ball's centre
APPROACH_CLEARANCE_M = 0.1  # finger tips above the ball's top before descending
LIFT_M = 0.1
CLOSE_S, GRIP_HOLD_S = 0.4, 0.3
GRASP_WIDTH_TOLERANCE_M = 0.012
REPLAN_MOVE_M = 0.01
SLIP_M = 0.015
#: where the ball's centre is released, relative to its start on the stand [m]: forward of the
#: stand and well above it. An arm on a body behind the stand throws from there with its arm
#: reaching out, not folded: 5 cm forward, the Go2 + ARX5's wrist came to lie over its own
#: shoulder, where its joints can hardly move the hand towards the bin at all, and the ball
#: left at 0.15 m/s forward and 1.3 m/s up (drops that rolled near the bin: 56 % of 50)
RELEASE_OFFSET = np.array([0.25, 0.0, 0.35])
AIM_HEIGHT_M = 0.05  # the ball's centre passes this high above the bin's floor centre
THROW_ELEVATION_RAD = np.radians(45.0)
#: the hand starts the throw pitched down this much and turns level by the release [rad]: the
#: wrist's turn adds to the hand's speed what the arm's joint speed limits leave out (Go2 +
#: ARX5: 1.68 m/s at the release instead of 1.03 m/s with a level hand all the way)
THROW_START_PITCH_RAD = np.radians(30.0)
#: a short, hard throw: at 25 m/s^2 and 0.06 s of coasting the whole swing (speed-up, coast,
#: release, coast, stop) to 2.2 m/s was 0.49 m long (0.36 m to 1.85 m/s) instead of 1.0 m at
#: 12 m/s^2 and 0.12 s. The longer one started 27 cm behind and 35 cm below the release (for the
#: Go2 + ARX5, inside its trunk) and stopped 0.96 m above the floor, out of its reach; tracking
#: the recorded swing it fell in 10 of 10 episodes, the short one in 1 of 5
#: (``mobilize eval-controller``).
THROW_ACCEL_M_S2 = 25.0
COAST_S = 0.06  # constant speed before the release (and after it)
OPEN_RAMP_S = 0.03


def release_speed(release: np.ndarray, target: np.ndarray, elevation: float) -> float:
    """Speed [m/s] that carries a ball from ``release`` to ``target`` (task frame, z up)
    when thrown at ``elevation`` [rad] above the horizontal, towards the target."""
    dx = float(np.linalg.norm(target[:2] - release[:2]))
    dz = float(target[2] - release[2])
    denominator = 2.0 * np.cos(elevation) ** 2 * (dx * np.tan(elevation) - dz)
    if denominator <= 0.0:
        raise ConfigError(
            f"toss target {target} m is out of reach at {np.degrees(elevation):.0f} deg elevation from {release} m; "
            "move the bin closer or lower"
        )
    return float(np.sqrt(GRAVITY_M_S2 * dx**2 / denominator))


class TossBehaviour(Behaviour):
    task = "ball_toss"
    rate_hz = 12.0
    horizon_steps = 64
    step_dt_s = 0.02
    required_keys = ("ball_position", "ball_radius", "bin_position")

    def reset(self) -> None:
        super().reset()
        self.ball_ref: np.ndarray | None = None
        self.ball_start: np.ndarray | None = None
        self.p_tcp_ball: np.ndarray | None = None  # ball centre in the TCP frame while held
        self.release_speed = float("nan")

    def update(self, obs: Observation) -> Plan:
        s = self.state(obs)
        ball = s["ball_position"]
        t = obs.t
        if self.phase == "start":
            self.ball_start = ball.copy()
            return self._pick(obs, s)
        assert self.plan is not None
        if self.phase == "pick":
            if t < self.plan.marks["close"] and np.linalg.norm(ball - self.ball_ref) > REPLAN_MOVE_M:
                return self._pick(obs, s)
            if t >= self.plan.end:
                width_ok = abs(obs.gripper_width - 2 * float(s["ball_radius"])) < GRASP_WIDTH_TOLERANCE_M
                return self._lift(obs) if width_ok else self._pick(obs, s)
        elif self.phase == "lift":
            if t >= self.plan.end:
                self.p_tcp_ball = geo.transform_points(geo.invert_transform(obs.T_task_tcp), ball)
                if np.linalg.norm(self.p_tcp_ball) > 0.08:  # the ball stayed behind
                    return self._pick(obs, s)
                return self._windup(obs, s)
        elif self.phase == "windup":
            if t < self.plan.marks["throw"] and self._slipped(obs, ball):
                return self._pick(obs, s)
            if t >= self.plan.marks["throw"]:
                self.set_phase(t, "throw")
        elif self.phase == "throw":
            if t >= self.plan.end:
                self.set_phase(t, "done")
        if self.phase == "done":
            self.plan = self.new_plan(obs).hold(1.0)
        return self.plan

    def _slipped(self, obs: Observation, ball: np.ndarray) -> bool:
        held = geo.transform_points(geo.invert_transform(obs.T_task_tcp), ball)
        return bool(np.linalg.norm(held - self.p_tcp_ball) > SLIP_M)

    def _pick(self, obs: Observation, s: dict) -> Plan:
        self.set_phase(obs.t, "pick")
        ball, r = s["ball_position"], float(s["ball_radius"])
        self.ball_ref = ball.copy()
        plan = self.new_plan(obs)
        if plan.last.width < OPEN_M - 0.005:
            plan.move_in(plan.last.T[:3, 3] + [0.0, 0.0, 0.03], 0.4, width=OPEN_M)
        z_approach = ball[2] + r + APPROACH_CLEARANCE_M
        if plan.last.T[2, 3] < z_approach - 0.005:
            self.move(plan, geo.make_transform(plan.last.T[:3, :3], [*plan.last.T[:2, 3], z_approach]), OPEN_M)
        self.move(plan, tcp_down(0.0, [ball[0], ball[1], z_approach]), OPEN_M)
        self.move(plan, tcp_down(0.0, [ball[0], ball[1], ball[2] - GRASP_BELOW_M]), OPEN_M, slow=1.6)
        plan.mark("close")
        plan.hold(CLOSE_S, CLOSED_M).hold(GRIP_HOLD_S)
        self.plan = plan
        return plan

    def _lift(self, obs: Observation) -> Plan:
        self.set_phase(obs.t, "lift")
        plan = self.new_plan(obs)
        T = plan.last.T.copy()
        T[2, 3] += LIFT_M
        self.move(plan, T, slow=1.6).hold(0.2)
        self.plan = plan
        return plan

    def _windup(self, obs: Observation, s: dict) -> Plan:
        """One plan: to the start of the throw, hold, then the throw itself (see the module docstring)."""
        self.set_phase(obs.t, "windup")
        release = self.ball_start + RELEASE_OFFSET
        target = s["bin_position"] + np.array([0.0, 0.0, AIM_HEIGHT_M])
        to_target = target[:2] - release[:2]
        yaw = float(np.arctan2(to_target[1], to_target[0]))
        h = to_target / np.linalg.norm(to_target)
        e = THROW_ELEVATION_RAD
        d = np.array([h[0] * np.cos(e), h[1] * np.cos(e), np.sin(e)])
        v = release_speed(release, target, e)
        R_release = geo.yaw_rotation(yaw) @ R_TCP_FORWARD
        flick = THROW_START_PITCH_RAD * np.array([h[1], -h[0], 0.0])  # about the right: tips the finger tips up
        R_start = geo.rotvec_to_matrix(-flick) @ R_release
        accel_s = v / THROW_ACCEL_M_S2
        accel_m = 0.5 * v * accel_s
        ball_start = release - d * (accel_m + v * COAST_S)
        turned_in_accel = accel_m / (accel_m + v * COAST_S)  # share of the turn done while speeding up
        offset = R_release @ self.p_tcp_ball  # TCP -> ball centre at the release, task frame

        plan = self.new_plan(obs)
        self.move(plan, geo.make_transform(R_start, ball_start - R_start @ self.p_tcp_ball)).hold(0.3).mark("throw")
        plan.move_in(release - offset - d * v * COAST_S, accel_s, v=v * d, turn=flick * turned_in_accel)
        plan.move_in(release - offset, COAST_S, v=v * d, turn=flick * (1.0 - turned_in_accel)).mark("release")
        plan.move_in(release - offset + d * v * OPEN_RAMP_S, OPEN_RAMP_S, width=OPEN_M, v=v * d)
        plan.move_in(release - offset + d * v * COAST_S, COAST_S - OPEN_RAMP_S, v=v * d)
        plan.move_in(release - offset + d * (v * COAST_S + accel_m), accel_s).hold(1.0)
        self.plan = plan
        self.release_speed = v
        return plan
