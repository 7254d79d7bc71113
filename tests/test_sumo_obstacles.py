"""The pure decisions of sumo_rlcf.sumo.obstacles: which link stops a vehicle, queues beyond junctions, speed limits
as virtual leaders and speed caps, standing obstacles, the minimum over constraints, junction conflicts."""

from __future__ import annotations

import numpy as np
import pytest

from sumo_rlcf.sumo import obstacles as ob

SUMO_LINK_STATES = "GgrsuyYwmM=ZoO-"
"""Every link state SUMO reports (``LinkState``: green, green minor, red, stop, red-yellow, yellow, yellow minor,
all-way stop, minor, major, equal, zipper, blinking, off, dead end)."""


def test_every_sumo_link_state_is_in_exactly_one_class():
    classes = [ob.RED_STATES, ob.YELLOW_STATES, ob.YIELD_STATES, ob.PASS_STATES, frozenset(ob.DEAD_END)]
    for state in SUMO_LINK_STATES:
        assert sum(state in c for c in classes) == 1, state
    assert set().union(*classes) == set(SUMO_LINK_STATES)


# -- link_stops --------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("state", sorted(ob.RED_STATES) + [ob.DEAD_END])
@pytest.mark.parametrize("is_open", [True, False])
def test_red_and_dead_end_always_stop(state, is_open):
    for dist, v in [(0.0, 0.0), (1.0, 15.0), (500.0, 30.0)]:
        assert ob.link_stops(state, is_open, dist, v, b_comf=2.0)
        assert ob.link_stops(state, is_open, dist, v, b_comf=2.0, passing_yellow=True)


@pytest.mark.parametrize("state", sorted(ob.YELLOW_STATES))
def test_yellow_stops_only_where_the_vehicle_can_stop_at_b_comf(state):
    # 10 m/s at 2 m/s^2 needs exactly 25 m
    assert ob.link_stops(state, True, 25.0, 10.0, b_comf=2.0)
    assert ob.link_stops(state, False, 60.0, 10.0, b_comf=2.0)
    assert not ob.link_stops(state, True, 24.9, 10.0, b_comf=2.0)  # too close: it passes, as SUMO's drivers do
    assert ob.link_stops(state, True, 24.9, 10.0, b_comf=3.0)  # a harder stop allowed (tls.yellow.min-decel)
    assert ob.link_stops(state, True, 0.0, 0.0, b_comf=2.0)  # standing at the line: it stays


@pytest.mark.parametrize("state", sorted(ob.YELLOW_STATES))
def test_a_decision_to_pass_the_yellow_is_kept(state):
    assert ob.link_stops(state, True, 100.0, 5.0, b_comf=2.0)
    assert not ob.link_stops(state, True, 100.0, 5.0, b_comf=2.0, passing_yellow=True)


@pytest.mark.parametrize("state", sorted(ob.YIELD_STATES))
def test_yield_links_stop_until_close_to_the_line_and_open(state):
    vis = ob.FOE_VISIBILITY_M
    assert not ob.link_stops(state, True, vis, 3.0, b_comf=2.0)
    assert not ob.link_stops(state, True, 0.0, 0.0, b_comf=2.0)
    assert ob.link_stops(state, True, vis + 0.1, 3.0, b_comf=2.0)  # open, but not yet at the line: as if to stop
    assert ob.link_stops(state, False, vis, 3.0, b_comf=2.0)  # SUMO's junction model says wait
    assert ob.link_stops(state, False, 0.0, 0.0, b_comf=2.0)
    assert not ob.link_stops(state, True, 6.4, 3.0, b_comf=2.0, visibility_m=6.5)
    assert ob.link_stops(state, True, 6.6, 3.0, b_comf=2.0, visibility_m=6.5)


@pytest.mark.parametrize("state", sorted(ob.PASS_STATES))
def test_priority_links_never_stop(state):
    for is_open in (True, False):
        for dist, v in [(0.0, 0.0), (3.0, 15.0), (300.0, 10.0)]:
            assert not ob.link_stops(state, is_open, dist, v, b_comf=2.0)


# -- queue_blocks ------------------------------------------------------------------------------------------------------
def test_queue_beyond_the_junction_blocks_when_there_is_no_room_behind_it():
    # stop line 10 m ahead, junction 15 m long, slow leader's back 30 m ahead: 5 m of room for a 5 m car + 2 m
    assert ob.queue_blocks(30.0, 0.0, 10.0, 15.0, length_m=5.0, g_min_m=2.0)
    assert ob.queue_blocks(30.0, ob.QUEUE_SPEED_MPS - 0.1, 10.0, 15.0, length_m=5.0, g_min_m=2.0)
    assert ob.queue_blocks(31.9, 0.0, 10.0, 15.0, length_m=5.0, g_min_m=2.0)


def test_room_behind_standing_subtracts_the_moving_vehicles_behind_the_rearmost_standing_one():
    # backs 2, 12 and 30 m beyond the junction; the one at 12 m stands: the 5 m car moving behind it will
    # queue there too (with 2 m of spacing), the one beyond it does not matter
    backs, lengths = np.array([2.0, 12.0, 30.0]), np.array([5.0, 5.0, 5.0])
    assert ob.room_behind_standing(backs, np.array([6.0, 0.0, 0.0]), lengths, 2.0, 0.1) == pytest.approx(5.0)
    assert ob.room_behind_standing(backs, np.array([6.0, 0.05, 9.0]), lengths, 2.0, 0.1) == pytest.approx(5.0)
    # the rearmost stands: its back is the room; none stands: no queue to count
    assert ob.room_behind_standing(backs, np.array([0.0, 0.0, 0.0]), lengths, 2.0, 0.1) == pytest.approx(2.0)
    assert ob.room_behind_standing(backs, np.array([6.0, 3.0, 0.2]), lengths, 2.0, 0.1) is None
    assert ob.room_behind_standing(np.zeros(0), np.zeros(0), np.zeros(0), 2.0, 0.1) is None
    # vehicles still before the junction count for their length wherever they are
    with_ahead = ob.room_behind_standing(np.array([-np.inf, 12.0]), np.array([np.inf, 0.0]), np.array([4.0, 5.0]), 2.0, 0.1)
    assert with_ahead == pytest.approx(6.0)


def test_queue_does_not_block_with_room_a_moving_leader_or_no_leader_beyond_the_line():
    assert not ob.queue_blocks(32.0, 0.0, 10.0, 15.0, length_m=5.0, g_min_m=2.0)  # exactly room for the car
    assert not ob.queue_blocks(60.0, 0.0, 10.0, 15.0, length_m=5.0, g_min_m=2.0)
    assert not ob.queue_blocks(30.0, ob.QUEUE_SPEED_MPS, 10.0, 15.0, length_m=5.0, g_min_m=2.0)  # it moves on
    assert not ob.queue_blocks(np.inf, 0.0, 10.0, 15.0, length_m=5.0, g_min_m=2.0)
    assert not ob.queue_blocks(np.nan, 0.0, 10.0, 15.0, length_m=5.0, g_min_m=2.0)
    assert not ob.queue_blocks(8.0, 0.0, 10.0, 15.0, length_m=5.0, g_min_m=2.0)  # before the line: the leader itself
    assert not ob.queue_blocks(10.0, 0.0, 10.0, 15.0, length_m=5.0, g_min_m=2.0)


# -- speed limits ------------------------------------------------------------------------------------------------------
def test_limit_cap_is_the_comfortable_braking_curve_to_the_zone_limit():
    b = ob.LIMIT_DECEL_FRACTION * 2.0
    assert ob.limit_cap(50.0, 10.0, 8.33, 2.0, 0.1) == pytest.approx(np.sqrt(8.33**2 + 2 * b * (50.0 - 1.0)))
    assert ob.limit_cap(0.0, 10.0, 8.33, 2.0, 0.1) == pytest.approx(8.33)  # at or in the zone: the limit itself
    assert ob.limit_cap(0.5, 10.0, 8.33, 2.0, 0.1) == pytest.approx(8.33)  # less than one step away
    # following the curve, the speed falls by at most b per second of distance covered at that speed
    d, v = 100.0, 13.89
    for _ in range(200):
        cap = ob.limit_cap(d, v, 8.33, 2.0, 0.1)
        v_new = min(v, cap)
        assert (v - v_new) / 0.1 <= 2.0 + 1e-9
        d -= 0.5 * (v + v_new) * 0.1
        v = v_new
        if d <= 0:
            break
    assert v <= 8.33 + 0.05


def test_speed_cap_is_the_limit_but_slows_a_too_fast_vehicle_at_b_comf():
    cap = ob.speed_cap(np.array([15.0, 8.4, 5.0, 20.0]), np.array([8.33, 8.33, 8.33, np.inf]), 2.0, 0.1)
    np.testing.assert_allclose(cap, [14.8, 8.33, 8.33, np.inf])
    cap = ob.speed_cap(np.array([15.0, 15.0]), np.array([8.0, 8.0]), np.array([1.0, 3.0]), 0.1)
    np.testing.assert_allclose(cap, [14.9, 14.7])


# -- standing obstacles and the minimum --------------------------------------------------------------------------------
def test_stop_leader_is_a_standing_obstacle_never_behind_the_vehicle():
    g, v = ob.stop_leader(np.array([12.5, 0.0, -3.0]))
    np.testing.assert_allclose(g, [12.5, 0.0, 0.0])
    np.testing.assert_array_equal(v, [0.0, 0.0, 0.0])
    g, v = ob.stop_leader(7.0)
    assert float(g) == 7.0 and float(v) == 0.0
    assert ob.stop_leader(-3.0) == (0.0, 0.0)


def test_each_vehicle_takes_the_minimum_over_its_leader_and_its_constraints():
    base = np.array([1.0, 0.5, -1.0, 2.0])
    out = ob.min_over_constraints(4, base, np.array([0, 0, 2, 3]), np.array([0.2, -3.0, 0.5, 2.5]))
    np.testing.assert_allclose(out, [-3.0, 0.5, -1.0, 2.0])  # vehicle 0: two constraints, the lower wins
    np.testing.assert_allclose(base, [1.0, 0.5, -1.0, 2.0])  # the input is not modified
    none = ob.min_over_constraints(4, base, np.zeros(0, dtype=int), np.zeros(0))
    np.testing.assert_allclose(none, base)
    assert none is not base


# -- junction conflicts ------------------------------------------------------------------------------------------------
def test_time_to_cover_accelerating_cruising_and_both():
    assert ob.time_to_cover(0.0, 5.0, 2.0, 10.0) == 0.0
    assert ob.time_to_cover(-3.0, 5.0, 2.0, 10.0) == 0.0
    assert ob.time_to_cover(4.0, 0.0, 2.0, 10.0) == pytest.approx(2.0)  # 4 = 2 t^2 / 2
    assert ob.time_to_cover(50.0, 10.0, 2.0, 10.0) == pytest.approx(5.0)  # at the cap already
    assert ob.time_to_cover(50.0, 0.0, 2.0, 10.0) == pytest.approx(5.0 + 25.0 / 10.0)  # 25 m to 10 m/s, then cruise
    assert ob.time_to_cover(24.0, 12.0, 2.0, 10.0) == pytest.approx(2.0)  # above the cap: keeps its speed
    assert ob.time_to_cover(4.0, -1.0, 2.0, 10.0) == pytest.approx(2.0)  # a negative speed counts as standing
    assert np.isfinite(ob.time_to_cover(1.0, 0.0, 0.0, 10.0))  # no acceleration: still finite


def test_approach_arrival_of_a_queue_head_its_green_releases_is_its_earliest():
    a = ob.FOE_ACCEL_MPS2
    assert ob.approach_arrival_s(13.0, 0.0, starting=True) == pytest.approx((2.0 * 13.0 / a) ** 0.5)
    assert ob.approach_arrival_s(13.0, 1.0, starting=True) < 13.0 / 1.0  # sooner than at its crawl
    assert ob.approach_arrival_s(13.0, 0.0, starting=False) is None  # behind another, or bound elsewhere
    assert ob.approach_arrival_s(13.0, 0.4, starting=False) is None
    assert ob.approach_arrival_s(13.0, 1.0, starting=False) == pytest.approx(13.0)  # at its speed
    assert ob.approach_arrival_s(40.0, 10.0, starting=True) == pytest.approx(4.0)  # under way: at its speed
    assert ob.approach_arrival_s(-1.0, 10.0, starting=False) == 0.0


def _conflict(**kw):
    args = dict(ego_dist_m=3.0, ego_exit_m=8.0, foe_dist_m=40.0, foe_exit_m=45.0, foe_speed_mps=10.0,
                ego_must_yield=True, speed_mps=0.0, length_m=5.0, a_max=2.0, v_cap_mps=10.0)  # fmt: skip
    args.update(kw)
    return ob.conflict_stop(**args)


def test_conflict_a_foe_the_vehicle_must_yield_to_that_arrives_before_it_has_cleared():
    # from rest: 8 + 5 m at 2 m/s^2 take sqrt(13) = 3.61 s; + 1 s: a foe arriving within 4.61 s blocks
    t_clear = ob.time_to_cover(13.0, 0.0, 2.0, 10.0)
    assert t_clear == pytest.approx(np.sqrt(13.0))
    assert _conflict(foe_dist_m=40.0) == pytest.approx(3.0 - ob.CONFLICT_MARGIN_M)  # 4.0 s
    assert _conflict(foe_dist_m=10.0 * (t_clear + ob.CONFLICT_GAP_S) - 0.1) is not None
    assert _conflict(foe_dist_m=10.0 * (t_clear + ob.CONFLICT_GAP_S) + 0.1) is None
    assert _conflict(foe_dist_m=50.0) is None  # 5.0 s: time enough
    assert _conflict(foe_dist_m=20.0, foe_speed_mps=0.0) is None  # a standing foe arrives never


def test_conflict_a_foe_with_no_right_of_way_over_the_vehicle_is_ignored_until_it_is_in_the_area():
    assert _conflict(ego_must_yield=False, foe_dist_m=5.0) is None
    assert _conflict(ego_must_yield=False, foe_dist_m=0.0, foe_exit_m=4.0) == pytest.approx(2.0)


def test_conflict_a_foe_inside_the_area_blocks_it_until_its_back_has_left():
    assert _conflict(foe_dist_m=-2.0, foe_exit_m=3.0) == pytest.approx(2.0)
    assert _conflict(foe_dist_m=-8.0, foe_exit_m=-3.0) == pytest.approx(2.0)  # front out, back (5 m) still in
    assert _conflict(foe_dist_m=-8.0, foe_exit_m=-3.0, foe_length_m=2.0) is None  # a 2 m vehicle has left
    assert _conflict(foe_dist_m=-12.0, foe_exit_m=-6.0) is None


def test_conflict_a_committed_vehicle_or_one_inside_the_area_goes_on():
    # 10 m/s, 10 m from the area: stopping 1 m before it would need 100 / (2 x 9) = 5.6 m/s^2 > 4.5
    assert _conflict(ego_dist_m=10.0, ego_exit_m=15.0, speed_mps=10.0, foe_dist_m=-1.0, foe_exit_m=4.0) is None
    assert _conflict(ego_dist_m=10.0, ego_exit_m=15.0, speed_mps=10.0, foe_dist_m=10.0) is None
    # 12.25 m from the area: 100 / (2 x 11.25) = 4.44 m/s^2 stops it 1 m before: not committed, it stops
    assert _conflict(ego_dist_m=12.25, ego_exit_m=17.0, speed_mps=10.0, foe_dist_m=10.0) == pytest.approx(11.25)
    assert _conflict(ego_dist_m=0.0, foe_dist_m=-1.0, foe_exit_m=4.0) is None  # already in the area
    assert _conflict(ego_dist_m=-2.0, foe_dist_m=-1.0, foe_exit_m=4.0) is None


def test_conflict_stop_position_is_never_behind_the_vehicle():
    assert _conflict(ego_dist_m=0.5, foe_dist_m=-1.0, foe_exit_m=4.0) == 0.0


def test_a_standing_obstacle_met_inside_the_standstill_gap_is_stopped_for_as_hard_as_needed():
    """The constant deceleration that stops the car the emergency brake's margin short of a standing obstacle, where
    the obstacle is nearer than g_min and the stop needs at least b_comf; no constraint elsewhere."""
    g = np.array([0.73, 0.73, 5.0, 0.73, 0.73, 1.9, 0.4])
    v = np.array([1.67, 1.67, 1.67, 0.0, 1.67, 0.5, 1.0])
    vo = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    got = ob.close_stop_accel(g, v, vo, np.array([2.0, 2.0, 2.0, 2.0, 0.5, 2.0, 2.0]), 2.0, -9.0)
    assert got[0] == pytest.approx(-1.67**2 / (2 * (0.73 - 0.5)))  # about 6.06 m/s^2: a creeping car at its line
    assert np.isinf(got[1:6]).all()  # a moving obstacle, one beyond g_min, a standing car, g_min 0.5, need < b_comf
    assert got[6] == -9.0  # inside the margin: at most a_min


def test_a_car_creeping_off_its_line_and_stopped_again_brakes_short_of_it_without_the_emergency_brake(monkeypatch):
    """The shipped default creeping at 1.67 m/s meets a standing obstacle (its stop line, a foe to wait for) 0.73 m
    ahead: it stops before it braking at most the ~6.1 m/s^2 the stop needs. Without the close stop the policy brakes
    about 1 m/s^2 at first and the emergency brake then takes over at -9 m/s^2."""
    from sumo_rlcf.model.registry import load_model
    from sumo_rlcf.sumo import control

    model = load_model("default")

    def creep(close_stop: bool) -> tuple[float, float]:
        if not close_stop:
            monkeypatch.setattr(control, "close_stop_accel", lambda *a: np.full(np.shape(a[0]), np.inf))
        v, a, left = 1.67, 0.0, 0.73
        peak = 0.0
        for _ in range(30):
            obstacle = (np.array([0]), np.array([left]), np.array([0.0]))
            v_next = float(control.next_speeds(model, np.array([v]), np.array([a]), np.array([np.nan]),
                                               np.array([np.inf]), 0.1, obstacles=obstacle)[0])
            a = (v_next - v) / 0.1
            peak = max(peak, -a)
            left -= 0.5 * (v + v_next) * 0.1
            v = v_next
        monkeypatch.undo()
        return peak, left

    peak, left = creep(True)
    assert left > 0.0 and peak <= 1.67**2 / (2 * (0.73 - 0.5)) + 1e-6, (peak, left)
    peak_without, _ = creep(False)
    assert peak_without == pytest.approx(9.0), peak_without
