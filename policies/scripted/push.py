"""Scripted expert for ``kettlebell_push``: push the kettlebell to the goal, cradled between the fingers.

Reads ``kettlebell_pose``, ``goal_position``, ``kettlebell_radius``, ``kettlebell_height``,
``goal_radius`` (task frame, see :mod:`tasks.kettlebell_push.task`). The gripper points
straight down (:data:`PUSH_PITCH_RAD`; 6 deg less with the handle along the push, see
:func:`push_pitch`), finger tips at :data:`PUSH_HEIGHT_M`, open to
:data:`CRADLE_WIDTH_M` across the push direction ``u`` (from the kettlebell to the goal): the
vertical fingers touch the round bell at its equator, so the push is horizontal wherever the
hand is in height, and the bell sits between the two fingers, which keeps it from sliding off
sideways. (A closed hand pointing forward and down touches the bell below its middle: pushed
back, a soft arm then slides under it.)

Phases:

* ``approach``: open the fingers to the cradle, go up over the kettlebell's height, to above
  the point :data:`STANDOFF_M` behind it on the goal line, down to push height.
* ``push``: re-planned every call, a straight constant-speed line from the *commanded*
  pusher position (so the command leads the lagging TCP and keeps pushing: on a compliant arm
  the lead is what presses the hand against the bell, up to :data:`MAX_LEAD_M`). The bell is round
  and slippery, so it moves along the contact normal, from the finger tip through its centre.
  With ``beta`` the tip's angle around the bell from the point straight behind it (on the
  goal line), the tip moves towards the centre at ``PUSH_SPEED (1 - |beta| / LOST_RAD)`` and
  round the bell at ``-AROUND_GAIN beta r`` (tangentially): it slides back behind the centre
  while the goal line is re-aimed each call. The gripper turns from the line through the
  centre back towards the goal line by ``beta``, at most :data:`CRADLE_STEER_RAD`: the bell,
  held between the fingers, goes where the cradle faces (facing along the line through the
  centre, the hand carried the bell sideways instead of getting round it, and the push ran
  10 deg off the goal line for seconds). The gripper turns at most :data:`MAX_TURN_RATE_RAD_S`
  from the commanded heading (turned at once, it chased every wobble of the hand round the bell;
  on the Go2, 14 of 300 pushes fell, 9 now). The line stops where the kettlebell would reach
  the goal. A command more than :data:`MAX_LEAD_M` ahead of the observed tip is pulled back
  (no wind-up when blocked). If ``|beta| > LOST_RAD`` or the tip is far from the bell (the
  hand slid off it): let go of the hand at once and ``approach`` again, unless the bell is
  already inside the goal (:data:`LOST_INSIDE_GOAL_SHARE` of its radius). Within
  :data:`FINISH_M` of the goal, a bell whose push line passes the goal's centre within
  :data:`FINISH_MISS_M` is pushed straight on, no longer steered (:func:`finishing_line`).
* ``retreat``: the kettlebell within :data:`ARRIVED_M` of the goal (or lost anywhere inside
  it): let go of the hand where it is, over :data:`RELAX_S`, draw it :data:`RETREAT_BACK_M`
  back from the bell, lift it :data:`RETREAT_UP_M`, ``done``. (Pushing on to 5 cm from the
  goal and then backing off 15 cm made a legged robot walk again after a success, and fall: on
  the Go2 12 of 100 pushes that had reached the goal ended in a fall or a tipped bell, 6 with
  this end.)

The first approach, from the start pose over a standing body, runs at
:data:`FIRST_APPROACH_SPEEDUP` times the ordinary speed: it took a quarter of the 20 s episode.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.umi import tcp_heading
from core.values import Observation
from policies.scripted.behaviour import Behaviour
from policies.scripted.plan import Plan
from policies.scripted.poses import tcp_forward

#: finger opening while pushing [m]: the fingers straddle the bell's back (13 cm across)
CRADLE_WIDTH_M = 0.08
PUSH_HEIGHT_M = 0.025  # TCP (finger tip) height above the floor; the 8 cm fingers span the bell's equator
#: the gripper points this much down from level [rad]: straight down
PUSH_PITCH_RAD = np.radians(90.0)
#: with the handle within this angle of the push line [rad] ...
HANDLE_IN_LINE_RAD = np.radians(20.0)
#: ... the gripper points this much down instead [rad]: the palm, 8-14 cm above the tips, leans
#: back 1.2 cm, off the near handle post (which it met at the first contact and tipped the bell)
HANDLE_IN_LINE_PITCH_RAD = np.radians(84.0)
CLEAR_HEIGHT_M = 0.06  # above the kettlebell's top while moving over it
STANDOFF_M = 0.1  # finger tips this far behind the bell surface before a push
PUSH_SPEED_M_S = 0.2
AROUND_GAIN_1_S = 3.0
MAX_AROUND_SPEED_M_S = 0.1
MAX_LEAD_M = 0.2
LOST_RAD = 0.8
ARRIVED_M = 0.10  # the push ends with the bell this close to the goal's centre (goal radius 0.15 m) [m]
RETREAT_UP_M = 0.05  # after the push the hand lifts this much, straight up [m]
RELAX_S = 1.0  # the command goes back to the hand this slowly after a push [s]
RELAX_MIN_M = 0.01  # a command closer than this to the hand needs no going back [m]
#: a bell lost within this share of the goal radius is left where it is (retreat), not approached again
LOST_INSIDE_GOAL_SHARE = 1.0
#: the first approach, from the start pose with the hand high over a standing body, goes this much faster
FIRST_APPROACH_SPEEDUP = 2.0
RETREAT_BACK_M = 0.04  # the retreat first draws the hand this far back from the bell [m] ...
RETREAT_BACK_S = 0.4  # ... in this time [s]
#: within this distance of the goal's centre [m] ...
FINISH_M = 0.35
#: ... a bell that, pushed straight on, passes the goal's centre this close [m] is no longer steered
FINISH_MISS_M = 0.08
#: the gripper turns from the line through the bell's centre towards the goal line by the tip's
#: angle round the bell, at most this much [rad] (the cradle steers the bell it holds)
CRADLE_STEER_RAD = np.radians(20.0)
#: the pushing gripper turns about the vertical at most this fast [rad/s]
MAX_TURN_RATE_RAD_S = 1.0


def push_pitch(T_task_kettlebell: np.ndarray, yaw: float) -> float:
    """The gripper's pitch [rad] for a push along ``yaw`` [rad]: :data:`HANDLE_IN_LINE_PITCH_RAD`
    when the handle (the kettlebell's x axis, either end) is within :data:`HANDLE_IN_LINE_RAD` of
    that line, else :data:`PUSH_PITCH_RAD`."""
    handle = float(np.arctan2(T_task_kettlebell[1, 0], T_task_kettlebell[0, 0]))
    off = abs(geo.wrap_angle(2.0 * (handle - yaw))) / 2.0  # between two lines: either end of the handle
    return HANDLE_IN_LINE_PITCH_RAD if off < HANDLE_IN_LINE_RAD else PUSH_PITCH_RAD


def around_angle(r: np.ndarray, u: np.ndarray) -> float:
    """Signed angle [rad] (counter-clockwise) of the tip offset ``r`` (from the kettlebell's
    centre, xy) from the push point straight behind it, direction ``-u``."""
    back = -u
    return float(np.arctan2(geo.cross_2d(back, r), float(np.dot(back, r))))


def finishing_line(r: np.ndarray, to_goal: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Near the goal, the straight push that needs no more steering, or None.

    ``r`` the tip's offset from the kettlebell's centre, ``to_goal`` from the centre to the
    goal's (task xy, m). Pushed through its centre, the bell moves along ``-r``; when the goal
    is within :data:`FINISH_M` and that line passes its centre within :data:`FINISH_MISS_M`, the
    result is ``(direction, along)``: the unit push direction and the distance [m] to the
    line's closest point to the goal centre. (Aimed at the centre to the end, the push's line
    turns fast as the bell nears it: 11 cm off the line 24 cm out is 27 deg, and swinging
    the hand round that far slid it off the bell's side, the push lost 20 cm from the goal.)"""
    if float(np.linalg.norm(to_goal)) >= FINISH_M:
        return None
    direction = geo.unit_vector(-r)
    along = float(np.dot(to_goal, direction))
    miss = abs(geo.cross_2d(direction, to_goal))
    if along <= 0.0 or miss > FINISH_MISS_M:
        return None
    return direction, along


class PushBehaviour(Behaviour):
    task = "kettlebell_push"
    rate_hz = 10.0
    horizon_steps = 32
    step_dt_s = 0.05
    required_keys = ("kettlebell_pose", "goal_position", "kettlebell_radius", "kettlebell_height", "goal_radius")
    resync_distance_m = 0.3  # the push's command leads the hand by up to MAX_LEAD_M

    def update(self, obs: Observation) -> Plan:
        s = self.state(obs)
        c = s["kettlebell_pose"][:2, 3]
        g = s["goal_position"][:2]
        radius = float(s["kettlebell_radius"])
        to_goal = g - c
        remaining = float(np.linalg.norm(to_goal))
        u = geo.unit_vector(to_goal)
        tip = obs.T_task_tcp[:2, 3]
        t = obs.t
        if self.phase == "start":
            return self._approach(obs, s, u)
        assert self.plan is not None
        if self.phase == "approach" and t >= self.plan.end:
            self.set_phase(t, "push")
        if self.phase == "push":
            travel = remaining  # how far the bell is to go [m]: to the goal's centre ...
            straight = finishing_line(tip - c, to_goal)
            if straight is not None:  # ... or, near the goal, on along the line it is on
                u, travel = straight
            beta = around_angle(tip - c, u)
            lost = abs(beta) > LOST_RAD or np.linalg.norm(tip - c) > radius + 2 * STANDOFF_M
            if lost and remaining < LOST_INSIDE_GOAL_SHARE * float(s["goal_radius"]):
                return self._retreat(obs, c, pressing=False)
            if remaining < ARRIVED_M:
                return self._retreat(obs, c, pressing=True)
            if lost:
                return self._approach(obs, s, u)
            return self._push(obs, s["kettlebell_pose"], u, beta, travel)
        if self.phase == "retreat" and t >= self.plan.end:
            self.set_phase(t, "done")
        if self.phase == "done":  # hold where the retreat ended
            self.plan = self.new_plan(obs).hold(1.0)
        return self.plan

    def _approach(self, obs: Observation, s: dict, u: np.ndarray) -> Plan:
        slow = 1.0 / FIRST_APPROACH_SPEEDUP if self.phase == "start" else 1.0
        self.set_phase(obs.t, "approach")
        c = s["kettlebell_pose"][:3, 3]
        radius = float(s["kettlebell_radius"])
        yaw = float(np.arctan2(u[1], u[0]))
        clear = c[2] + float(s["kettlebell_height"]) + CLEAR_HEIGHT_M
        start = c[:2] - (radius + STANDOFF_M) * u
        pitch = push_pitch(s["kettlebell_pose"], yaw)
        plan = self._plan_from_hand(obs)  # the first approach, or a bell lost: nothing is pressed
        here = plan.last.T[:3, 3]
        if here[2] < clear - 0.005:
            self.move(plan, tcp_forward(yaw, [here[0], here[1], clear], pitch), CRADLE_WIDTH_M, slow=slow)
        self.move(plan, tcp_forward(yaw, [start[0], start[1], clear], pitch), CRADLE_WIDTH_M, slow=slow)
        self.move(plan, tcp_forward(yaw, [start[0], start[1], PUSH_HEIGHT_M], pitch), CRADLE_WIDTH_M).hold(0.2)
        self.plan = plan
        return plan

    def _push(self, obs: Observation, T_bell: np.ndarray, u: np.ndarray, beta: float, travel: float) -> Plan:
        c = T_bell[:2, 3]
        T0, _ = self.commanded(obs)
        p0 = T0[:3, 3].copy()
        tip = obs.T_task_tcp[:3, 3]
        r = tip[:2] - c
        to_centre = geo.unit_vector(-r)
        ccw = np.array([to_centre[1], -to_centre[0]])  # counter-clockwise tangent at the tip (z x r / |r|)
        lead = float(np.dot(p0[:2] - tip[:2], to_centre))
        if lead > MAX_LEAD_M:
            p0[:2] -= (lead - MAX_LEAD_M) * to_centre
        p0[2] = PUSH_HEIGHT_M
        distance = float(np.linalg.norm(r))
        around = float(np.clip(-AROUND_GAIN_1_S * beta * distance, -MAX_AROUND_SPEED_M_S, MAX_AROUND_SPEED_M_S))
        forward = PUSH_SPEED_M_S * max(0.2, 1.0 - abs(beta) / LOST_RAD)  # slow down to get round behind it
        v = np.array([*(forward * to_centre + around * ccw), 0.0])
        # the kettlebell has `travel` to go; the command goes as far beyond where it is now
        # (on a compliant arm the lead is the hand's give, not distance the bell will move)
        yaw = float(np.arctan2(to_centre[1], to_centre[0]))
        yaw -= float(np.clip(beta, -CRADLE_STEER_RAD, CRADLE_STEER_RAD))  # face the goal line
        commanded_yaw = tcp_heading(T0[:3, :3])
        step = MAX_TURN_RATE_RAD_S / self.rate_hz
        yaw = commanded_yaw + float(np.clip(geo.wrap_angle(yaw - commanded_yaw), -step, step))
        plan = Plan(obs.t, tcp_forward(yaw, p0, push_pitch(T_bell, yaw)), CRADLE_WIDTH_M, v0=v)
        horizon = self.horizon_steps * self.step_dt_s
        speed = float(np.linalg.norm(v))
        if travel < speed * horizon:
            duration = 1.5 * travel / speed + 1e-3  # decelerate to rest at the stop (see Plan)
            plan.move_in(p0 + v / speed * travel, duration).hold(1.0)
        else:
            plan.move_in(p0 + v * horizon, horizon, v=v)
        self.plan = plan
        return plan

    def _plan_from_hand(self, obs: Observation) -> Plan:
        """A plan that lets go at once: it starts at the observed tip, with the commanded
        orientation and width (the first approach, and a hand that slid off the bell: it
        presses on nothing)."""
        T, w = self.commanded(obs)
        return Plan(obs.t, geo.make_transform(T[:3, :3], obs.T_task_tcp[:3, 3]), w)

    def _plan_letting_go(self, obs: Observation) -> Plan:
        """A plan that first lets the push off: after a push the command may lead the hand by up
        to :data:`MAX_LEAD_M`, into the bell; the command goes back to the observed TCP over
        :data:`RELAX_S` (a plan from the lead would drag the hand through the bell, a jump back
        would fling a compliant arm that was pressing hard)."""
        plan = self.new_plan(obs)
        hand = obs.T_task_tcp[:3, 3]
        if np.linalg.norm(hand - plan.last.T[:3, 3]) > RELAX_MIN_M:
            plan.move_in(hand, RELAX_S)
        return plan

    def _retreat(self, obs: Observation, c: np.ndarray, pressing: bool) -> Plan:
        """Let go of the hand where it *is*, then draw it back :data:`RETREAT_BACK_M` from the
        bell's centre ``c`` (task xy) and raise it :data:`RETREAT_UP_M`. A hand still
        ``pressing`` on the bell is let go gently (:meth:`_plan_letting_go`: the command comes
        back from its lead into the bell to the observed tip over :data:`RELAX_S`, so the push's
        force fades; let go at once, the body that had leaned into the push lurched, and
        trotting it fell: on the Go2, seeds 0-99, 9 falls with the bell in the goal, 4 now). A hand
        that slid off the bell is let go at once (relaxed from the lead, the command drew it on
        past the bell, and rising there it hooked and tipped the bell)."""
        self.set_phase(obs.t, "retreat")
        plan = self._plan_letting_go(obs) if pressing else self._plan_from_hand(obs)
        T = plan.last.T
        away = geo.unit_vector(T[:2, 3] - c)
        plan.move_in(np.array([*(T[:2, 3] + RETREAT_BACK_M * away), T[2, 3]]), RETREAT_BACK_S)
        T = plan.last.T.copy()
        T[2, 3] += RETREAT_UP_M
        self.move(plan, T).hold(0.5)
        self.plan = plan
        return plan
