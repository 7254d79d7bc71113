"""Validation experiments: pure functions on synthetic leaders, no data needed."""

import numpy as np
import pytest

from sumo_rlcf.core.data import Platoon
from sumo_rlcf.core.idm import IDMParams
from sumo_rlcf.core.leader import smooth_leaders
from sumo_rlcf.eval import experiments as ex
from sumo_rlcf.eval.calibration import calibrate_idm, simulate_idm, sse_ln_gap


def test_idm_follower_clips_to_braking_limit_and_a_max():
    fn = ex.idm_follower(IDMParams())
    a = fn(np.array([15.0, 0.0]), np.zeros(2), np.array([0.0, 0.0]), np.array([0.5, 200.0]))
    assert a[0] == -9.0 and 0 < a[1] <= IDMParams().a_max


def test_openacc_windows_are_shifted_below_v_des_keeping_accelerations():
    t = np.arange(0, 240.0, 0.1)
    lead = 22.0 + 3.0 * np.sin(t / 10.0)
    pl = Platoon("x", t, np.vstack([lead, lead - 0.5]), np.full((1, t.size), 30.0), {"format": "openacc"})
    ls = ex.openacc_leaders([pl], v_des=15.0, window_s=120.0)
    assert len(ls.labels) == 2
    assert ls.speed.max() <= ex.SHIFT_TO_FRACTION_OF_V_DES * 15.0 + 1e-9
    np.testing.assert_allclose(np.diff(ls.speed[0]), np.diff(lead[:1200]), atol=1e-12)
    np.testing.assert_allclose(ls.measured_speed[0][0], ls.speed[0] - 0.5, atol=1e-12)


def test_strictly_decreasing_is_strict():
    v = np.array([[3.0, 3.0], [2.0, 3.0], [1.0, 1.0]])
    assert ex.strictly_decreasing(v).tolist() == [True, False]


def test_idm_platoon_attenuates_smooth_leader_and_variance_decreases():
    ls = ex.LeaderSet("smooth", smooth_leaders(n=4, duration_s=60.0), np.ones((4, 601), bool), list("abcd"))
    run = ex.run_platoon(ex.idm_follower(IDMParams()), ls, IDMParams(), n_followers=3)
    var = ex.accel_variance(run)
    assert var.shape == (4, 4)
    assert run.n_collisions == 0
    assert ex.strictly_decreasing(var).all()


def test_platoons_start_the_profile_settled_in_their_own_equilibrium():
    """The IDM near v_des keeps far more than g_min + T v: started there with no warm-up it brakes at once, after
    the warm-up every follower enters the profile at its equilibrium (speed v_l(0), acceleration 0, equal gaps)."""
    p = IDMParams(v_des=15.0, T=1.5, g_min=2.0)
    ls = ex.LeaderSet.synthetic("const", np.full((1, 301), 13.0))
    cold = ex.run_platoon(ex.idm_follower(p), ls, p, n_followers=3, warmup_s=0.0)
    warm = ex.run_platoon(ex.idm_follower(p), ls, p, n_followers=3)
    assert cold.followers[0].gap[0, 0] == pytest.approx(2.0 + 1.5 * 13.0) and cold.followers[0].accel[0, 1] < -0.5
    for tr in warm.followers:
        assert tr.speed.shape == (1, 301)
        np.testing.assert_allclose(tr.speed[0], 13.0, atol=0.1)  # the IDM near v_des settles slowly
        np.testing.assert_allclose(tr.accel[0], 0.0, atol=0.02)
        assert tr.gap[0, 0] > 2.0 + 1.5 * 13.0 + 10.0  # s*(v) / sqrt(1 - (v / v_des)^4), not the nominal gap
    np.testing.assert_allclose([tr.gap[0, 0] for tr in warm.followers], warm.followers[0].gap[0, 0], rtol=0.03)
    assert warm.n_collisions == 0 and (ex.accel_variance(warm) < 1e-4).all()


def test_mixed_platoon_drives_each_member_with_its_own_parameters_and_counts_warmup_collisions():
    ls = ex.LeaderSet.synthetic("const", np.full((2, 101), 10.0))
    a, b = IDMParams(T=1.0, g_min=2.0), IDMParams(T=2.0, g_min=4.0)
    run = ex.run_mixed_platoon([(ex.idm_follower(a), a), (ex.idm_follower(b), b)], ls)
    assert run.followers[1].gap[0, 0] > run.followers[0].gap[0, 0] + 5.0 and run.n_collisions == 0
    ram = lambda v, acc, vl, g: np.full_like(v, 3.0)  # accelerates into the leader during the warm-up
    assert ex.run_mixed_platoon([(ram, a)], ls).n_collisions == 2
    with pytest.raises(ValueError, match="at least one follower"):
        ex.run_mixed_platoon([], ls)


def test_padded_steps_are_ignored():
    speed, valid = ex._pad([np.full(10, 5.0), np.arange(30.0)])
    assert speed.shape == (2, 30) and valid.sum() == 40 and speed[0, -1] == 5.0
    x = np.tile(np.arange(30.0), (1, 2, 1))
    got = ex.masked_stat(x, valid, np.max, skip=0)
    assert got[0].tolist() == [9.0, 29.0]


def test_frequency_response_low_pass():
    fr = ex.frequency_response(ex.idm_follower(IDMParams()), IDMParams(), np.array([0.005, 0.5]), (10.0,), settle_s=60, measure_s=200)
    assert fr.collisions == 0
    assert fr.gain[0, 0] == pytest.approx(1.0, abs=0.05)
    assert fr.gain[0, 1] < 0.5


def test_calibration_recovers_idm_parameters_from_its_own_trajectory():
    truth = IDMParams(v_des=20.0, T=1.2, g_min=3.0, a_max=1.5, b_comf=2.0)
    lv = smooth_leaders(n=1, duration_s=150.0, seed=3)[0]
    lx = np.concatenate([[0.0], np.cumsum(0.5 * (lv[1:] + lv[:-1]) * 0.1)])
    x = np.array([[truth.T, truth.g_min, truth.a_max, truth.b_comf, truth.v_des]])
    tr = simulate_idm(x, lx, lv, lv[0], 3.0 + 1.2 * lv[0])
    assert sse_ln_gap(tr.gap, tr.gap[0])[0] == 0.0
    pl = Platoon("synthetic", np.arange(lv.size) * 0.1, np.vstack([lv, tr.speed[0]]), tr.gap, {"format": "canonical"})
    cal = calibrate_idm(pl, n_starts=1, n_screen=24, maxiter=60, seed=1)
    assert cal.sse_ln_gap < 0.5
    assert cal.params.T == pytest.approx(1.2, rel=0.1)
    assert cal.params.g_min == pytest.approx(3.0, rel=0.15)


def test_calibration_optimiser_escapes_ripples_that_stop_lbfgsb():
    """A rugged objective (a 2-D Rastrigin, minimum 0 at (0.3, -0.6), many local minima): the differential
    evolution finds the global minimum; L-BFGS-B from the best of 48 random points alone stops on a ripple."""
    from sumo_rlcf.eval.calibration import minimise_sse_ln_gap

    data_gap = np.full(10, 20.0)
    target = np.array([0.3, -0.6])

    def simulate_rows(x):
        d = x - target
        f = 2 * 10.0 + np.sum(d**2 - 10.0 * np.cos(2 * np.pi * d), axis=1)  # >= 0, 0 only at the target
        return data_gap * np.exp(np.sqrt(f / data_gap.size))[:, None]  # so that SSE(ln g) = f

    bounds = {"a": (-5.12, 5.12), "b": (-5.12, 5.12)}
    best, sse, records = minimise_sse_ln_gap(simulate_rows, data_gap, ("a", "b"), bounds, n_starts=2, seed=3)
    assert sse < 1e-4 and best == pytest.approx({"a": 0.3, "b": -0.6}, abs=1e-3)
    assert [r["from"] for r in records] == ["differential evolution", "differential evolution (seed 3)",
                                            "best 1 of 48 random points"]
    _, sse_local, records_local = minimise_sse_ln_gap(simulate_rows, data_gap, ("a", "b"), bounds, n_starts=2, seed=3, generations=0)
    assert sse_local > 0.5 and all(r["from"].endswith("random points") for r in records_local)
    # several evolutions from consecutive seeds, in forked processes or not: the same records, polished from the best
    few = {"generations": 5, "n_starts": 1, "seed": 3}
    _, _, seq = minimise_sse_ln_gap(simulate_rows, data_gap, ("a", "b"), bounds, de_runs=3, jobs=1, **few)
    _, _, par = minimise_sse_ln_gap(simulate_rows, data_gap, ("a", "b"), bounds, de_runs=3, jobs=2, **few)
    assert seq == par and [r.get("seed") for r in seq[:3]] == [3, 4, 5]
    best_seed = min(seq[:3], key=lambda r: r["sse_ln_gap"])["seed"]
    assert seq[3]["from"] == f"differential evolution (seed {best_seed})"
    with pytest.raises(ValueError, match="at least one differential evolution"):
        minimise_sse_ln_gap(simulate_rows, data_gap, ("a", "b"), bounds, de_runs=0)


def _report_sigterm_disposition(seed):
    """In place of one evolution (module level, so that the pool can send it): 1.0 where the worker's SIGTERM has the
    system's default action."""
    import signal

    return np.full(2, 0.5), float(signal.getsignal(signal.SIGTERM) is signal.SIG_DFL), 0, 0


def _raising_sigterm_handler(signum, frame):
    raise SystemExit(128 + signum)  # as run.main installs


def test_calibration_workers_end_on_sigterm_whatever_handler_their_parent_installed(monkeypatch):
    """The forked evolutions get the default SIGTERM action even where the parent has a Python handler (as ``run``
    and ``sweep`` install one): a Python handler can miss the pool's terminating SIGTERM and hang its join."""
    import signal

    from sumo_rlcf.eval import calibration

    monkeypatch.setattr(calibration, "_de_run", _report_sigterm_disposition)
    signal.signal(signal.SIGTERM, _raising_sigterm_handler)  # the conftest fixture restores the previous one
    _, _, records = calibration.minimise_sse_ln_gap(lambda x: np.full((len(x), 3), 20.0), np.full(3, 20.0), ("a", "b"),
                                                    {"a": (0.0, 1.0), "b": (0.0, 1.0)}, n_starts=1, seed=0,
                                                    de_runs=2, jobs=2, generations=1)
    de = [r for r in records if "seed" in r]
    assert len(de) == 2 and all(r["sse_ln_gap"] == 1.0 for r in de)
    assert signal.getsignal(signal.SIGTERM) is _raising_sigterm_handler  # the parent's own handler is untouched


def test_calibration_rejects_platoon_without_follower():
    pl = Platoon("lead-only", np.arange(10) * 0.1, np.ones((1, 10)), np.zeros((0, 10)))
    with pytest.raises(ValueError, match="measured first follower"):
        calibrate_idm(pl)
