"""The scripted policy's dispatch and timing, and the geometry its behaviours rely on."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from core import geometry as geo
from core.errors import ConfigError
from core.registry import BuildContext
from core.umi import R_TCP_DOWN, R_TCP_FORWARD, tcp_heading
from core.values import Observation
from policies.scripted.config import ScriptedOptions
from policies.scripted.cup import MAX_GRASP_SKEW_RAD, choose_grasp_yaw, plan_grasp
from policies.scripted.plan import Plan
from policies.scripted.policy import BEHAVIOURS, ScriptedPolicy
from policies.scripted.poses import tcp_down, tcp_forward
from policies.scripted.push import (
    CRADLE_STEER_RAD,
    FINISH_M,
    FINISH_MISS_M,
    HANDLE_IN_LINE_PITCH_RAD,
    MAX_TURN_RATE_RAD_S,
    PUSH_PITCH_RAD,
    RELAX_S,
    RETREAT_BACK_M,
    RETREAT_BACK_S,
    RETREAT_UP_M,
    PushBehaviour,
    around_angle,
    finishing_line,
    push_pitch,
)
from policies.scripted.toss import GRAVITY_M_S2, release_speed


@pytest.mark.parametrize(
    ("task", "rate", "steps", "dt"),
    [("cup_rearrangement", 5.0, 16, 0.05), ("kettlebell_push", 10.0, 32, 0.05), ("ball_toss", 12.0, 64, 0.02)],
)
def test_behaviour_is_chosen_by_task_with_the_paper_timing(task, rate, steps, dt):
    policy = ScriptedPolicy(ScriptedOptions(), BuildContext(task_name=task))
    assert isinstance(policy.behaviour, BEHAVIOURS[task])
    assert (policy.rate_hz, policy.horizon_steps, policy.step_dt_s) == (rate, steps, dt)
    assert policy.observation_spec.privileged


def test_unknown_task_lists_the_supported_ones():
    with pytest.raises(ConfigError, match="ball_toss, cup_rearrangement, kettlebell_push"):
        ScriptedPolicy(ScriptedOptions(), BuildContext(task_name="reach"))


def test_options_override_the_task_and_the_timing():
    policy = ScriptedPolicy(ScriptedOptions(behaviour="ball_toss", rate_hz=6.0, horizon_steps=8, step_dt_s=0.1),
                            BuildContext(task_name="reach"))
    assert policy.behaviour.task == "ball_toss"
    assert (policy.rate_hz, policy.horizon_steps, policy.step_dt_s) == (6.0, 8, 0.1)


def test_missing_privileged_state_is_a_clear_error():
    policy = ScriptedPolicy(ScriptedOptions(), BuildContext(task_name="cup_rearrangement"))
    policy.reset(0)
    obs = Observation(0.0, tcp_down(0.0, [0.0, 0.0, 0.2]), 0.085, {}, {"ball_position": np.zeros(3)})
    with pytest.raises(ConfigError, match="needs privileged keys .*cup_pose"):
        policy.predict(obs)


def test_tcp_orientations_follow_the_umi_convention():
    for R in (R_TCP_DOWN, R_TCP_FORWARD):
        assert geo.is_rigid(geo.make_transform(R))
    np.testing.assert_allclose(R_TCP_DOWN[:, 2], [0, 0, -1])  # fingers point down
    np.testing.assert_allclose(R_TCP_FORWARD[:, 2], [1, 0, 0])  # fingers point along +x
    np.testing.assert_allclose(R_TCP_FORWARD[:, 1], [0, 0, -1])  # TCP y is down


@given(st.floats(-np.pi, np.pi), st.floats(-1.5, 1.5))
def test_tcp_forward_points_along_its_yaw_and_down_by_its_pitch_fingers_closing_level(yaw, pitch):
    T = tcp_forward(yaw, [0.1, 0.2, 0.3], pitch)
    assert geo.is_rigid(T)
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.2, 0.3])
    c = np.cos(pitch)
    np.testing.assert_allclose(T[:3, 2], [np.cos(yaw) * c, np.sin(yaw) * c, -np.sin(pitch)], atol=1e-12)
    assert abs(T[2, 0]) < 1e-12  # the fingers close along a horizontal line
    np.testing.assert_allclose(tcp_forward(yaw, np.zeros(3))[:3, :3], geo.yaw_rotation(yaw) @ R_TCP_FORWARD, atol=1e-12)


@given(st.floats(-np.pi, np.pi))
def test_grasp_yaw_closes_across_the_cup_and_turns_the_handle_left(handle):
    yaw, turn = choose_grasp_yaw(handle)
    closing = tcp_down(yaw, np.zeros(3))[:3, 0]  # the fingers close along the TCP x axis
    assert abs(closing @ np.array([np.cos(handle), np.sin(handle), 0.0])) < 1e-9  # across the handle
    final = handle + turn
    assert np.cos(final - np.pi / 2) == pytest.approx(1.0)  # handle to +y
    assert abs(turn) <= np.pi + 1e-12
    assert max(abs(yaw), abs(yaw + turn)) <= np.pi + 1e-9  # the wrist stays within half a turn of neutral


@given(st.floats(-np.pi, np.pi))
def test_fixed_side_grasp_always_ends_at_the_same_wrist_yaw(handle):
    yaw, turn = choose_grasp_yaw(handle, fixed_side=True)
    T = tcp_down(yaw, np.zeros(3))
    handle_in_tcp = T[:3, :3].T @ np.array([np.cos(handle), np.sin(handle), 0.0])
    np.testing.assert_allclose(handle_in_tcp, tcp_down(0.0, np.zeros(3))[:3, :3].T @ [1.0, 0.0, 0.0], atol=1e-9)
    assert abs(T[:3, 0] @ np.array([np.cos(handle), np.sin(handle), 0.0])) < 1e-9  # still across the handle
    assert np.cos(handle + turn - np.pi / 2) == pytest.approx(1.0)  # handle to +y
    assert np.cos(yaw + turn - np.pi / 2) == pytest.approx(1.0)  # the wrist always ends at yaw +90 deg
    # the two rules differ only in the grasp's side: the same turn, the yaw the same or half a turn apart
    yaw_neutral, turn_neutral = choose_grasp_yaw(handle)
    assert turn == turn_neutral
    assert abs(np.sin(yaw - yaw_neutral)) < 1e-9


@given(st.floats(-np.pi, np.pi), st.floats(-0.6, 0.6), st.floats(-0.6, 0.6))
def test_limited_wrist_fixed_side_grasp_never_flips(handle, az_cup, az_saucer):
    yaw, turn, complete = plan_grasp(handle, az_cup, az_saucer, np.pi / 2 - 0.15, fixed_side=True)
    assert abs(geo.wrap_angle(yaw - handle)) <= MAX_GRASP_SKEW_RAD + 1e-9  # the handle on the same side, skewed at most
    if complete:
        assert np.cos(handle + turn - np.pi / 2) == pytest.approx(1.0)


@given(st.floats(-1.5, 1.5), st.floats(-np.pi, np.pi))
def test_around_angle(beta, heading):
    u = np.array([np.cos(heading), np.sin(heading)])
    back = -u
    r = 0.07 * (geo.yaw_rotation(beta)[:2, :2] @ back)
    assert around_angle(r, u) == pytest.approx(beta, abs=1e-9)


@given(st.floats(0.5, 1.2), st.floats(0.3, 0.9), st.floats(np.radians(30), np.radians(60)))
def test_release_speed_lands_on_the_target(dx, height, elevation):
    release = np.array([0.05, 0.02, height])
    target = release + np.array([dx, 0.0, -height + 0.05])
    v = release_speed(release, target, elevation)
    t = dx / (v * np.cos(elevation))  # time to cover the horizontal distance
    z = release[2] + v * np.sin(elevation) * t - 0.5 * GRAVITY_M_S2 * t**2
    assert z == pytest.approx(target[2], abs=1e-9)


def test_release_speed_refuses_an_unreachable_target():
    with pytest.raises(ConfigError, match="out of reach"):
        release_speed(np.zeros(3), np.array([0.1, 0.0, 1.0]), np.radians(30))


@given(st.floats(-np.pi, np.pi), st.floats(-0.6, 0.6), st.floats(-0.6, 0.6))
def test_limited_wrist_grasp_stays_within_the_roll_limit(handle, az_cup, az_saucer):
    limit = np.pi / 2 - 0.15  # the ARX5 wrist roll less the margin
    yaw, turn, complete = plan_grasp(handle, az_cup, az_saucer, limit)
    skew = geo.wrap_angle(yaw - handle)  # 0 or pi: perpendicular to the handle
    assert min(abs(skew), np.pi - abs(skew)) <= MAX_GRASP_SKEW_RAD + 1e-9
    w_grasp = geo.wrap_angle(yaw - az_cup)
    assert abs(w_grasp) <= limit + 1e-9
    if complete:
        assert np.cos(handle + turn - np.pi / 2) == pytest.approx(1.0)  # handle to +y
        assert abs(w_grasp + turn + geo.wrap_angle(az_cup - az_saucer)) <= limit + 1e-9
    else:  # a partial turn in place, in the direction of the needed one, within the limit
        assert abs(w_grasp + turn) <= limit + 1e-9
        assert turn * geo.wrap_angle(np.pi / 2 - handle) > 0


def test_unlimited_wrist_grasp_is_the_perpendicular_one():
    for handle in np.linspace(-3.0, 3.0, 13):
        assert plan_grasp(handle, 0.3, -0.2, None) == (*choose_grasp_yaw(handle), True)


def test_a_turn_beyond_the_wrist_is_split():
    # handle to the robot's right, cup and saucer straight ahead: a half turn, more than +-1.42 rad allows
    yaw, turn, complete = plan_grasp(-np.pi / 2, 0.0, 0.0, np.pi / 2 - 0.15)
    assert not complete and 0.0 < abs(turn) < np.pi
    yaw2, turn2, complete2 = plan_grasp(-np.pi / 2 + turn, 0.0, 0.0, np.pi / 2 - 0.15)
    assert complete2  # the rest fits in one move


def test_wrist_roll_limit_comes_from_the_last_joint():
    from core.registry import BuildContext, default_registry
    from policies.scripted.policy import WRIST_ROLL_MARGIN_RAD, wrist_roll_limit

    registry = default_registry()
    limits = {}
    for name in ("go2_arx5", "ur5e", "umi_gripper"):
        embodiment = registry.get("embodiments", name).build(None, BuildContext(task_name="cup_rearrangement", seed=0))
        limits[name] = wrist_roll_limit(BuildContext(embodiment=embodiment, task_name="cup_rearrangement", seed=0))
    assert limits["go2_arx5"] == pytest.approx(np.pi / 2 - WRIST_ROLL_MARGIN_RAD)  # ARX5 joint6 +-pi/2
    assert limits["ur5e"] is None  # +-2 pi
    assert limits["umi_gripper"] is None  # floating
    assert wrist_roll_limit(None) is None


def _push_observation(t, tip_xy, bell_xy, goal_xy=(1.0, 0.0)):
    """The push's privileged state: a 10 lb bell at ``bell_xy``, the goal disc (0.15 m) at ``goal_xy``."""
    T_bell = geo.make_transform(np.eye(3), np.array([*bell_xy, 0.0]))
    state = {"kettlebell_pose": T_bell, "goal_position": np.array([*goal_xy, 0.0]), "kettlebell_radius": np.array(0.065),
             "kettlebell_height": np.array(0.19), "goal_radius": np.array(0.15)}
    return Observation(t, tcp_forward(0.0, [*tip_xy, 0.025], PUSH_PITCH_RAD), 0.08, {}, state)


def test_after_a_push_the_command_goes_back_to_the_hand_gently():
    """The push's command leads the hand into the bell; the next plan starts there (no jump)
    and reaches the observed hand after RELAX_S."""
    behaviour = PushBehaviour(ScriptedOptions())
    obs = _push_observation(3.0, (0.0, 0.0), (0.07, 0.0))
    lead = tcp_forward(0.0, [0.15, 0.0, 0.025], PUSH_PITCH_RAD)
    behaviour.plan = Plan(2.0, lead, 0.08).hold(5.0)  # commands 15 cm ahead of the hand
    plan = behaviour._plan_letting_go(obs)
    np.testing.assert_allclose(plan.pose_at(3.0)[0][:3, 3], lead[:3, 3], atol=1e-9)
    np.testing.assert_allclose(plan.pose_at(3.0 + RELAX_S)[0][:3, 3], obs.T_task_tcp[:3, 3], atol=1e-9)


@pytest.mark.parametrize(
    ("bell_x", "phase"),
    # lost 6, 11 or 14 cm from the goal (radius 15 cm): done; lost half way: start over
    [(0.94, "retreat"), (0.89, "retreat"), (0.86, "retreat"), (0.5, "approach")],
)
def test_a_push_that_loses_the_bell_lets_go_at_once_and_inside_the_goal_stops(bell_x, phase):
    behaviour = PushBehaviour(ScriptedOptions())
    behaviour.update(_push_observation(0.0, (-0.3, 0.0), (0.0, 0.0)))
    assert behaviour.phase == "approach"
    behaviour.set_phase(1.0, "push")
    # the command leads the hand by 10 cm, the tip beside the bell: lost
    behaviour.plan = Plan(0.5, tcp_forward(0.0, [bell_x + 0.1, 0.1, 0.025], PUSH_PITCH_RAD), 0.08).hold(5.0)
    obs = _push_observation(1.0, (bell_x, 0.1), (bell_x, 0.0))
    plan = behaviour.update(obs)
    assert behaviour.phase == phase
    # slid off the bell, the hand presses on nothing: either way it is let go of at once (relaxed
    # from the lead, it ran on past the bell, and rising there it tipped the bell over)
    np.testing.assert_allclose(plan.pose_at(1.0)[0][:3, 3], obs.T_task_tcp[:3, 3], atol=1e-9)


def test_a_push_ends_10_cm_from_the_goal_by_letting_go_where_the_hand_is_and_lifting_it():
    """Bell within ARRIVED_M (10 cm) of the goal's centre: the push ends. The command leaves its
    lead into the bell for the hand as observed then, over RELAX_S (the push's force
    fades: a body leaning into it is not thrown), draws it RETREAT_BACK_M back from the bell's
    centre and lifts it RETREAT_UP_M."""
    behaviour = PushBehaviour(ScriptedOptions())
    behaviour.update(_push_observation(0.0, (-0.3, 0.0), (0.0, 0.0)))
    behaviour.set_phase(1.0, "push")
    behaviour.update(_push_observation(1.0, (0.735, 0.0), (0.8, 0.0)))  # 20 cm to go: pushing
    assert behaviour.phase == "push"
    lead = behaviour.commanded(_push_observation(2.0, (0.845, 0.0), (0.91, 0.0)))[0][:3, 3]
    assert lead[0] > 0.845 + 0.01  # the command leads the hand into the bell
    obs = _push_observation(2.0, (0.845, 0.03), (0.91, 0.0))  # 9 cm to go, the tip 3 cm to the left
    plan = behaviour.update(obs)
    assert behaviour.phase == "retreat"
    tip = obs.T_task_tcp[:3, 3]
    np.testing.assert_allclose(plan.pose_at(2.0)[0][:3, 3], lead, atol=1e-9)  # no jump: the force fades
    np.testing.assert_allclose(plan.pose_at(2.0 + RELAX_S)[0][:3, 3], tip, atol=1e-9)
    half = plan.pose_at(2.0 + RELAX_S / 2)[0][:3, 3]
    assert tip[0] < half[0] < lead[0]  # between the lead and the hand, never beyond the lead
    away = (tip[:2] - np.array([0.91, 0.0])) / np.linalg.norm(tip[:2] - np.array([0.91, 0.0]))
    back = plan.pose_at(2.0 + RELAX_S + RETREAT_BACK_S)[0][:3, 3]
    np.testing.assert_allclose(back, [*(tip[:2] + RETREAT_BACK_M * away), tip[2]], atol=1e-9)
    end = plan.pose_at(plan.end)[0][:3, 3]
    np.testing.assert_allclose(end[:2], tip[:2] + RETREAT_BACK_M * away, atol=1e-9)
    assert end[2] == pytest.approx(tip[2] + RETREAT_UP_M)


@given(st.floats(-np.pi, np.pi), st.floats(-0.2, 0.5), st.floats(-0.2, 0.2), st.floats(0.06, 0.15))
def test_the_finishing_line_passes_the_goal_within_its_miss(heading, goal_along, goal_across, tip_distance):
    """Wherever the tip is behind the bell, a finishing line exists exactly when the goal is
    within FINISH_M and ahead, and the straight push through the bell's centre passes it within
    FINISH_MISS_M; ``along`` then ends the line at its closest point to the goal."""
    assume(abs(goal_along) > 1e-6 and abs(abs(goal_across) - FINISH_MISS_M) > 1e-6)  # not on a boundary
    d = np.array([np.cos(heading), np.sin(heading)])  # the push: from the tip through the centre
    n = np.array([-d[1], d[0]])
    r = -tip_distance * d
    to_goal = goal_along * d + goal_across * n
    line = finishing_line(r, to_goal)
    near = np.linalg.norm(to_goal) < FINISH_M and goal_along > 0.0 and abs(goal_across) <= FINISH_MISS_M
    assert (line is not None) == near
    if line is not None:
        direction, along = line
        np.testing.assert_allclose(direction, d, atol=1e-9)
        assert np.linalg.norm(to_goal - along * direction) == pytest.approx(abs(goal_across), abs=1e-9)


@pytest.mark.parametrize(("bell_y", "steered"), [(0.06, False), (0.12, True)])
def test_near_the_goal_a_bell_on_a_line_through_it_is_pushed_straight_on(bell_y, steered):
    """25 cm short of the goal and 6 cm off its centre, the push goes on straight along the line
    the bell is on (aiming at the centre would swing the hand 14 deg round the bell); 12 cm off,
    it would miss the goal's middle, and the push still steers."""
    behaviour = PushBehaviour(ScriptedOptions())
    behaviour.update(_push_observation(0.0, (-0.3, 0.0), (0.0, 0.0)))
    behaviour.set_phase(1.0, "push")
    plan = behaviour.update(_push_observation(1.0, (0.68, bell_y), (0.75, bell_y)))  # tip right behind, along +x
    assert behaviour.phase == "push"
    sideways = plan.pose_at(1.5)[0][1, 3] - plan.pose_at(1.0)[0][1, 3]
    assert (abs(sideways) > 0.01) == steered
    if not steered:
        assert sideways == pytest.approx(0.0, abs=1e-9)
        # the line ends where the bell, 7 cm ahead of the tip, is closest to the goal's centre
        assert plan.pose_at(plan.end)[0][0, 3] == pytest.approx(0.68 + 0.25)


def _pushing_headings(beta, calls=5):
    """The commanded gripper heading [rad] at each of ``calls`` pushing calls (10 Hz) with the
    tip held ``beta`` [rad] round the bell from straight behind it, the goal 0.7 m along +x
    (the approach leaves the gripper facing the goal line, heading 0)."""
    behaviour = PushBehaviour(ScriptedOptions())
    behaviour.update(_push_observation(0.0, (-0.3, 0.0), (0.0, 0.0)))
    behaviour.set_phase(1.0, "push")
    tip = np.array([0.3, 0.0]) - 0.07 * np.array([np.cos(beta), np.sin(beta)])
    headings = []
    for t in 1.0 + np.arange(calls) / behaviour.rate_hz:
        plan = behaviour.update(_push_observation(t, tip, (0.3, 0.0)))
        assert behaviour.phase == "push"
        headings.append(tcp_heading(plan.pose_at(t)[0][:3, :3]))
    return headings


@pytest.mark.parametrize(("beta_deg", "heading_deg"), [(10.0, 0.0), (-15.0, 0.0), (35.0, 15.0), (-35.0, -15.0)])
def test_the_cradle_turns_to_face_the_goal_line_by_the_tip_s_angle_round_the_bell(beta_deg, heading_deg):
    """The bell sits between the fingers and goes where the cradle faces: the tip ``beta`` round
    the bell from straight behind it, the gripper turns from the line through the bell's centre
    (``beta`` off the goal line) back to the goal line, by at most CRADLE_STEER_RAD (20 deg).
    (Facing along the line through the centre, the hand carried the bell sideways instead of
    getting round it: the push ran 10 deg off the goal line for seconds.)"""
    headings = _pushing_headings(np.radians(beta_deg))  # the turn takes a few calls (MAX_TURN_RATE_RAD_S)
    assert np.degrees(headings[-1]) == pytest.approx(heading_deg, abs=1e-6)
    assert np.degrees(CRADLE_STEER_RAD) == pytest.approx(20.0)


def test_the_pushing_gripper_turns_at_most_its_turn_rate_per_call():
    """The tip 35 deg round the bell asks the cradle to face 35 deg off the commanded heading
    (the goal line, 0 deg): each call at 10 Hz turns it MAX_TURN_RATE_RAD_S / 10 further, then
    it stays at the 15 deg the steering asks for."""
    headings = _pushing_headings(np.radians(35.0))
    step = 0.1  # rad per call: 1 rad/s at 10 Hz
    assert MAX_TURN_RATE_RAD_S / PushBehaviour.rate_hz == pytest.approx(step)
    np.testing.assert_allclose(headings, np.minimum(step * np.arange(1, 6), np.radians(15.0)), atol=1e-9)


@pytest.mark.parametrize(
    ("handle_deg", "push_deg", "pitch"),
    # either end of the handle within 20 deg of the push line: the palm leans back off its post
    [(0.0, 0.0, HANDLE_IN_LINE_PITCH_RAD), (170.0, -5.0, HANDLE_IN_LINE_PITCH_RAD), (15.0, 0.0, HANDLE_IN_LINE_PITCH_RAD),
     (-25.0, 0.0, PUSH_PITCH_RAD), (90.0, 0.0, PUSH_PITCH_RAD), (60.0, 100.0, PUSH_PITCH_RAD)],
)
def test_the_push_leans_the_palm_back_when_the_handle_lies_along_the_push(handle_deg, push_deg, pitch):
    T_bell = geo.make_transform(geo.yaw_rotation(np.radians(handle_deg)), np.zeros(3))
    assert push_pitch(T_bell, np.radians(push_deg)) == pitch
    assert HANDLE_IN_LINE_PITCH_RAD < PUSH_PITCH_RAD  # tips forward: the palm 8-14 cm up goes back


def test_the_approach_to_a_bell_with_its_handle_along_the_push_comes_down_leaning_back():
    behaviour = PushBehaviour(ScriptedOptions())
    plan = behaviour.update(_push_observation(0.0, (-0.3, 0.0), (0.0, 0.0)))  # handle along x, goal along x
    T_end = plan.pose_at(plan.end)[0]
    np.testing.assert_allclose(T_end, tcp_forward(0.0, T_end[:3, 3], HANDLE_IN_LINE_PITCH_RAD), atol=1e-9)
