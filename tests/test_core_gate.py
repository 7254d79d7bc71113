"""The gate itself: it passes a sound controller (IDM) on the checks IDM should pass and fails bad ones."""

import numpy as np
import pytest

from sumo_rlcf.core.data import load_canonical, load_ngsim_chain, load_openacc, write_canonical
from sumo_rlcf.core.idm import IDMParams, idm_acceleration
from sumo_rlcf.core.leader import external_leader_profile
from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.eval.gate import GateLimits, evaluate_gate
from sumo_rlcf.eval.metrics import following_time_gap

P = RewardParams()
LIM = GateLimits(n_episodes=200)


def idm(v, a, vl, g):
    return np.clip(idm_acceleration(v, vl, g, IDMParams()), -9.0, 2.0)


def test_external_leader_profile_matches_section_5_1():
    v = external_leader_profile()
    t = np.arange(v.size) * 0.1
    assert v[t < 30].max() == 0.0  # standing until 30 s
    brake = np.diff(v)[(t[:-1] >= 46) & (t[:-1] < 47.3)] / 0.1
    assert np.allclose(brake, -9.0)  # emergency stop at -9 m/s^2
    assert v[t > 100].min() == 20.0 > P.v_des  # finally faster than v_des


def test_idm_passes_the_gate():
    g = evaluate_gate(idm, P, LIM)
    assert g.passed, g.summary()


def test_a_controller_that_never_moves_fails():
    g = evaluate_gate(lambda v, a, vl, gap: np.full_like(v, -1.0), P, LIM)
    assert not g.advisories["standstill_start"] and not g.checks["standstill_gap"] and not g.passed


def test_a_reckless_controller_crashes():
    g = evaluate_gate(lambda v, a, vl, gap: np.full_like(v, 2.0), P, LIM)
    assert not g.checks["ou_no_collision"] and g.figures["ou_collisions"] > 0


def test_time_gap_measure():
    from sumo_rlcf.core.rollout import Trajectory

    v = np.full((1, 5), 10.0)
    tr = Trajectory(pos=v, speed=v, accel=0 * v, gap=np.full((1, 5), 17.0))
    tg, n = following_time_gap(tr, np.full((1, 5), 10.0), P)
    assert (tg, n) == (1.5, 5)
    # leader faster than 0.9 v_des: not following
    assert following_time_gap(tr, np.full((1, 5), 14.0), P)[1] == 0


def test_loaders_and_their_errors(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("time,speed_0,speed_1,gap_1\n0.0,10,9,20\n0.1,10,9.1,20.1\n0.2,10,9.2,20.1\n")
    pl = load_canonical(f)
    assert pl.speed.shape == (2, 3) and pl.gap[0, 1] == 20.1 and pl.dt == pytest.approx(0.1)
    write_canonical(pl, tmp_path / "q.csv")
    np.testing.assert_allclose(load_canonical(tmp_path / "q.csv").speed, pl.speed)
    f.write_text("time,speed_0\n0.0,10\n0.1,\n0.2,10\n")
    with pytest.raises(ValueError, match="NaN/empty values at data rows \\[2\\]"):
        load_canonical(f)
    f.write_text("time,speed_0\n0.0,10\n0.1,10\n0.3,10\n0.4,10\n")
    with pytest.raises(ValueError, match="non-uniform time steps"):
        load_canonical(f)
    f.write_text("time,speed_0\n0.0,abc\n0.1,10\n")
    with pytest.raises(ValueError, match="'abc' is not a number"):
        load_canonical(f)
    orig = tmp_path / "orig.csv"
    orig.write_text(
        "Date,04,07,2019\nVehicle_order,veh1,veh2\nNumber_of_vehicles,2\nACC,1\nDistance_setting,min\n"
        "Time,Speed1,Lat1,Lon1,Alt1,E1,N1,U1,IVS1,Driver1,Speed2,Lat2,Lon2,Alt2,E2,N2,U2,Driver2\n"
        "0.0,20,0,0,0,0,0,0,30,ACC,19,0,0,0,0,0,0,Human\n0.1,20,0,0,0,0,0,0,30.1,ACC,19,0,0,0,0,0,0,Human\n"
    )
    o = load_openacc(orig)
    assert o.gap[0, 1] == 30.1 and o.meta["Distance_setting"] == ["min"] and o.meta["driver"] == "Human"
    ng = tmp_path / "ng.csv"
    ng.write_text("t1,ID1,Y1,v1,a1,ID2,Y2,v2,a2\n0.0,1,20,5,0,2,10,5,0\n0.1,1,20.5,5,0,2,10.5,5,0\n")
    assert load_ngsim_chain(ng).gap[0, 0] == pytest.approx(20 - 10 - 4.5)
    ng.write_text("t1,ID1,Y1,v1,a1,ID2,Y2,v2,a2\n0.0,1,15,5,0,2,10,5,0\n0.1,1,15.5,5,0,2,10.5,5,0\n")
    with pytest.raises(ValueError, match="implausible gap 0.50 m"):
        load_ngsim_chain(ng)


def test_string_stability_advisories():
    # IDM is string-stable and settles behind constant leaders
    g = evaluate_gate(idm, P, LIM)
    assert g.advisories["steady_following"] and g.advisories["platoon_variance_decreasing"], g.summary()

    # a follower that never settles: IDM plus a self-sustained 1 m/s^2 square wave in its own acceleration
    def hunting(v, a, vl, gap):
        return np.clip(idm(v, a, vl, gap) + np.where(a >= 0, -1.0, 1.0), -9.0, 2.0)

    h = evaluate_gate(hunting, P, LIM)
    assert not h.advisories["steady_following"] and h.figures["steady_accel_std_max"] > 0.05

    # |G(f)| <= 1: IDM is string stable; a weak linear gap controller (0.3 gap error + 0.1 speed difference) is not:
    # |G| = |(0.1 s + 0.3) / (s^2 + 0.55 s + 0.3)| peaks at 1.16 near 0.06 Hz
    assert g.advisories["string_stable"] and 0.9 < g.figures["gain_max"] <= 1.0, g.summary()

    def underdamped(v, a, vl, gap):
        return np.clip(0.3 * (gap - P.g_min - P.T * v) + 0.1 * (vl - v), -9.0, 2.0)

    u = evaluate_gate(underdamped, P, LIM)
    assert not u.advisories["string_stable"] and u.figures["gain_max"] > 1.1, u.summary()


def test_stress_emergency_advisory_and_checkpoint_order():
    from sumo_rlcf.eval.gate import GateResult

    assert evaluate_gate(idm, P, LIM).advisories["stress_emergency"]  # IDM brakes in time in every emergency stop
    late = evaluate_gate(lambda v, a, vl, gap: np.clip(idm(v, a, vl, gap), -2.0, 2.0), P, LIM)  # never brakes hard
    assert not late.advisories["stress_emergency"] and late.figures["stress_emergency_avoidable_collisions"] > 0
    # safety before comfort: a checkpoint passing the safety advisory ranks above one passing two others
    safe = GateResult(True, {"c": True}, {"score": 1.0}, advisories={"stress_emergency": True, "steady_following": False, "x": False})
    comfy = GateResult(True, {"c": True}, {"score": 9.0}, advisories={"stress_emergency": False, "steady_following": True, "x": True})
    assert safe.key() > comfy.key()


def test_the_gate_scales_to_the_driver_and_names_a_check_it_cannot_pass():
    from dataclasses import replace

    from sumo_rlcf.core.reward import RewardParams
    from sumo_rlcf.eval.gate import GateLimits, driver_limits, infeasible_checks

    table3 = RewardParams()
    assert driver_limits(table3) == GateLimits() and infeasible_checks(table3, GateLimits()) == {}
    # the OpenACC platoon3 driver: b_comf 0.66 m/s^2 cannot stop behind a leader braking at -9 within 3 b_comf
    gentle = replace(table3, b_comf=0.66, a_max=1.04, g_min=3.0, T=1.1)
    lim = driver_limits(gentle)
    assert lim.approach_decel_max == 2.5 * 0.33 and lim.emergency_decel_max == 6.0 * 0.33
    why = infeasible_checks(gentle, lim)
    assert list(why) == ["emergency_stop"] and "needs at least 2.98 m/s^2" in why["emergency_stop"]
    # the same driver keeping a 3 s time gap can
    assert infeasible_checks(replace(gentle, T=3.0), lim) == {}


def test_the_fast_leader_runs_above_any_drivers_v_des_and_a_v_des_out_of_reach_is_named():
    """The section 5.1 leader ends 5 m/s above a v_des above 15 m/s (the paper's 20 m/s otherwise): a calibrated
    driver with v_des 29.6 m/s can pass the check it could not behind a 20 m/s leader; one that cannot climb from
    the leader's 8 m/s to its v_des within the 27 s before the checked phase is told so."""
    from dataclasses import replace

    from sumo_rlcf.core.idm import IDMParams, idm_acceleration
    from sumo_rlcf.core.leader import external_leader_profile
    from sumo_rlcf.core.reward import RewardParams
    from sumo_rlcf.eval.gate import GateLimits, driver_limits, evaluate_gate, infeasible_checks

    np.testing.assert_array_equal(external_leader_profile(), external_leader_profile(v_des_mps=12.0))
    assert external_leader_profile()[-1] == 20.0 and external_leader_profile(v_des_mps=29.6)[-1] == 34.6
    fast = replace(RewardParams(), v_des=29.6, a_max=1.51)
    assert infeasible_checks(fast, driver_limits(fast)) == {}
    # an IDM of that driver (a sharp free term, delta 40) gets back to its v_des there: within 0.3 m/s
    idm = IDMParams(v_des=29.6, a_max=1.51, b_comf=2.0, delta=40.0)
    g = evaluate_gate(lambda v, a, vl, gap: np.maximum(idm_acceleration(v, vl, gap, idm), -9.0), fast,
                      GateLimits(n_episodes=20), with_advisories=False)
    assert g.checks["v_des_when_leader_fast"] and g.figures["fast_leader_speed_err"] < 0.01
    slow = replace(fast, v_des=40.0, a_max=1.0)
    why = infeasible_checks(slow, driver_limits(slow))
    assert list(why) == ["v_des_when_leader_fast"] and "takes 32.0 s" in why["v_des_when_leader_fast"]


def test_the_free_gate_waits_as_long_as_the_driver_needs_to_reach_its_v_des():
    """Table 3's driver keeps the 25 s; the OpenACC platoon3 driver (v_des 26.3 m/s, a_max 1.04 m/s^2) needs 25.3 s
    from rest at a_max alone, so no policy of it could be within 0.3 m/s at 25 s: it gets 40.4 s."""
    from dataclasses import replace

    from sumo_rlcf.core.reward import RewardParams
    from sumo_rlcf.eval.gate import FreeGateLimits, evaluate_free_gate, free_driver_limits

    assert free_driver_limits(RewardParams()) == FreeGateLimits()
    gentle = replace(RewardParams(), v_des=26.3, a_max=1.04)
    lim = free_driver_limits(gentle)
    assert lim.settle_s == pytest.approx(10.0 + 1.2 * 26.3 / 1.04) and lim.v_des_tol_mps == 0.3
    # a driver that climbs at a_max and holds v_des exactly: fails at 25 s (still climbing from rest), passes then
    hold = lambda v, a: np.clip((gentle.v_des - v) / gentle.dt, gentle.a_min, gentle.a_max)
    assert not evaluate_free_gate(hold, gentle).passed
    assert evaluate_free_gate(hold, gentle, lim).passed


def test_the_free_gate_fails_a_policy_that_settles_in_time_but_earns_a_fraction_of_the_idms_reward():
    """A bang-bang driver (+-1 m/s^2 about v_des) is within 0.3 m/s of v_des after 25 s, but its jerk costs most of
    the free reward: it scores under 0.9 of the IDM's free-road term on the same episodes, and only that check
    fails it; a driver that climbs at a_max and holds v_des passes both."""
    from sumo_rlcf.core.reward import RewardParams
    from sumo_rlcf.eval.gate import FreeGateLimits, evaluate_free_gate

    p = RewardParams()
    bang = lambda v, a: np.where(v < p.v_des, 1.0, -1.0)
    hold = lambda v, a: np.clip((p.v_des - v) / p.dt, p.a_min, p.a_max)
    g = evaluate_free_gate(bang, p)
    assert g.checks == {"settles_at_v_des": True, "scores_near_idm": False} and not g.passed
    assert g.figures["score"] < 0.5 * g.figures["idm_score"]
    assert evaluate_free_gate(bang, p, FreeGateLimits(idm_score_frac=0.0)).passed
    h = evaluate_free_gate(hold, p)
    assert h.passed and h.checks["scores_near_idm"] and h.figures["idm_score"] == g.figures["idm_score"]


def test_the_full_gate_judges_a_model_by_its_own_drivers_limits(tmp_path, monkeypatch):
    """``python -m sumo_rlcf.check`` on a calibrated model (b_comf 2.65) applies the limits training and ``pack``
    applied to it (approach 2.5 x 2.65 / 2 m/s^2), not Table 3's; Table 3's driver keeps the defaults."""
    from dataclasses import replace
    from types import SimpleNamespace

    from sumo_rlcf.core.reward import RewardParams
    from sumo_rlcf.eval import gate as gate_mod

    seen = []
    monkeypatch.setattr(gate_mod, "evaluate_gate", lambda fn, params, limits, check_free: seen.append(limits)
                        or gate_mod.GateResult(True, {}, {}, {}))
    for b_comf in (2.0, 2.65):
        model = SimpleNamespace(params=replace(RewardParams(), b_comf=b_comf), acceleration=None)
        gate_mod.full_gate(model, tmp_path)
    assert seen[0] == gate_mod.GateLimits()
    assert seen[1].approach_decel_max == pytest.approx(2.5 * 2.65 / 2.0)
    assert seen[1].emergency_decel_max == pytest.approx(6.0 * 2.65 / 2.0)


def test_a_model_that_stands_still_on_an_empty_road_fails_the_gate():
    """The IDM passes ``v_des_without_leader``; the same IDM with a car-following term that brakes gently at rest
    when it sees no leader (as a policy observing g_max there may) passes every other synthetic check, since the
    section 5.1 leader is always within 200 m while it stands and moves off again, but holds a car at rest forever
    on an empty road, and fails that check alone."""
    g = evaluate_gate(idm, P, LIM, with_advisories=False)
    assert g.checks["v_des_without_leader"] and g.figures["no_leader_speed_err"] < 0.3

    def stalls(v, a, vl, gap):
        acc = idm(v, a, vl, gap)
        return np.where(~np.isfinite(gap) & (v < 0.5), np.minimum(acc, -0.03), acc)

    s = evaluate_gate(stalls, P, LIM, with_advisories=False)
    assert [k for k, ok in s.checks.items() if not ok] == ["v_des_without_leader"]
    assert s.figures["no_leader_speed_err"] == pytest.approx(P.v_des)
    # a follow policy gated alone (no free policy to arbitrate with) is not asked
    assert "v_des_without_leader" not in evaluate_gate(stalls, P, LIM, check_free=False, with_advisories=False).checks


def test_the_standing_phase_lasts_as_long_as_a_slow_driver_needs_to_close_up():
    """Table 3's driver reaches the standing leader in 19.95 s at a_max and 2.5 m/s^2 and keeps the paper's 30 s; the
    OpenACC platoon3 driver (a_max 1.04, approach limit 0.83 m/s^2) needs 29.3 s without any jerk limit, so the
    leader stands 10 s longer than that (in whole seconds: 40 s), and every later phase comes as much later."""
    from dataclasses import replace

    from sumo_rlcf.eval.gate import approach_stand_s, driver_limits, external_phases, fastest_approach_s

    assert fastest_approach_s(P, 2.5, 198.0) == pytest.approx(19.95)
    assert approach_stand_s(P, driver_limits(P)) == 30.0 and external_phases(30.0)["emergency"] == (46.0, 52.0)
    gentle = replace(P, v_des=26.3, a_max=1.04, b_comf=0.66, g_min=2.9)
    stand = approach_stand_s(gentle, driver_limits(gentle))
    assert stand == 40.0
    late, paper = external_leader_profile(stand_s=stand), external_leader_profile()
    assert late.size == paper.size + 100 and late[:400].max() == 0.0 and late[401] > 0.0
    np.testing.assert_allclose(late[400:], paper[300:], atol=1e-9)
    assert external_phases(stand) == {"approach": (0.0, 40.0), "emergency": (56.0, 62.0), "fast_leader": (125.0, 140.0)}


def test_a_check_infeasible_for_the_driver_does_not_rank_checkpoints():
    """Of two checkpoints of a driver for whom the emergency stop is infeasible, each failing two checks, the one
    that drives (failing the infeasible emergency stop and the approach) ranks above the one that never sets off
    (passing the emergency stop by standing, failing the standstill gap and the empty road)."""
    from sumo_rlcf.eval.gate import GateResult

    names = ["ou_no_collision", "approach_comfortable", "standstill_gap", "emergency_stop", "v_des_without_leader"]
    why = {"emergency_stop": "needs at least 2.22 m/s^2"}

    def result(failing):
        return GateResult(False, {k: k not in failing for k in names}, {"score": 0.0}, infeasible=why)

    drives = result({"approach_comfortable", "emergency_stop"})
    stands = result({"standstill_gap", "v_des_without_leader"})
    assert sum(drives.checks.values()) == sum(stands.checks.values()) == 3
    assert (drives.counted(), stands.counted()) == (3, 2) and drives.key() > stands.key()
    # without an infeasible check every passed check counts
    assert GateResult(False, dict(stands.checks), {}).counted() == 3
