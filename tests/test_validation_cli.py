"""The validate, crossval and stress commands: quick runs, bad input, real data where present."""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest
from sumo_helpers import save_linear_model

from sumo_rlcf import crossval, stress, validate
from sumo_rlcf.core.data import default_data_dir, write_canonical
from sumo_rlcf.eval import crossval as crossval_eval
from sumo_rlcf.eval import stress as stress_eval
from sumo_rlcf.eval import validate as validate_eval
from sumo_rlcf.training import crossval as crossval_training

DATA = default_data_dir()
HAS_DATA = (DATA / "openacc_astazero").is_dir() and (DATA / "ngsim_i80").is_dir()
needs_data = pytest.mark.skipif(not HAS_DATA, reason=f"measured data not found under {DATA} (see ../shared/data/README.md)")


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    return str(save_linear_model(tmp_path_factory.mktemp("m") / "linear.safetensors"))


def test_validate_quick_without_data_writes_a_self_contained_report(tmp_path, model_path):
    empty = tmp_path / "no_data"
    empty.mkdir()
    out = tmp_path / "val"
    rc = validate.main(["--policy", model_path, "--data", str(empty), "--out", str(out), "--quick", "--styles", ",,", "--quiet"])
    assert rc in (0, 1)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["checks"]["crash-free everywhere (RL)"] == "PASS"
    assert summary["checks"]["RL minimum TTC >= 1.5 s on the real leaders"] == "SKIPPED"
    html = (out / "report.html").read_text()
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) >= 5 and html.count("data:image/png;base64,") == len(pngs)
    first = html.split("data:image/png;base64,")[1].split("'")[0]
    assert base64.b64decode(first)[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "report.md").read_text()
    assert "Fig. VarAccComp" in md and "Fig. manipulatedLeader" in md
    assert not (tmp_path / "val.partial").exists()


@needs_data
def test_validate_quick_on_real_data(tmp_path, model_path):
    out = tmp_path / "val"
    validate.main(["--policy", model_path, "--out", str(out), "--quick", "--styles", ",,", "--quiet"])
    s = json.loads((out / "summary.json").read_text())
    assert s["min_ttc_s"]["RL"] > 0 and s["min_ttc_s"]["IDM"] > 0
    assert "idm_calibration" in s
    for key in ("RL NGSIM I-80", "RL OpenACC AstaZero (speed-shifted)"):
        assert key in s["variance_decreasing"]
    assert (out / "fig_5_6_ttc_case.png").is_file() and (out / "fig_5_3_ngsim_platoon.png").is_file()


@pytest.mark.parametrize("args, message", [
    (["--policy", "no-such-model"], "unknown policy"),
    (["--data", "/nonexistent/dir"], "does not exist"),
    (["--styles", "a,b"], "three comma-separated"),
    (["--styles", "T1.0,,nope"], "unknown policy"),
    (["--styles", "styled:T=1.0,,styled:T=9"], "outside the trained range"),
    (["--policy", "default:T=1.0"], "takes no style"),
    (["--policy", "styled:T"], "is not KEY=VALUE"),
])
def test_validate_bad_input_one_line_error_no_output(tmp_path, capsys, model_path, args, message):
    out = tmp_path / "val"
    base = ["--policy", model_path, "--out", str(out), "--quick", "--quiet"]
    rc = validate.main(base + args)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and message in err and len(err.splitlines()) == 1
    assert not out.exists() and not (tmp_path / "val.partial").exists()


def test_validate_default_styles_follow_the_model():
    from sumo_rlcf import load_model
    from sumo_rlcf.model.registry import parse_model_spec
    from sumo_rlcf.model.styled import FixedStyle

    assert validate_eval.default_styles("default", load_model("default")) == ("T1.0", "", "T2.0")
    assert validate_eval.default_styles("styled", load_model("styled")) == ("styled:T=1.0", "", "styled:T=2.0")
    spec = "styled:g_min=3:T=1.5"
    m = parse_model_spec(spec)
    assert isinstance(m, FixedStyle) and m.params.g_min == 3.0 and m.params.T == 1.5 and m.name == "styled g_min=3 T=1.5"
    assert validate_eval.default_styles(spec, m) == ("styled:g_min=3:T=1.0", "", "styled:g_min=3:T=2.0")
    # the fixed style drives as the styled model given that style per call, brake included
    v, a, vl, g = np.array([10.0, 5.0]), np.zeros(2), np.array([8.0, 0.0]), np.array([20.0, 3.0])
    want = load_model("styled").acceleration(v, a, vl, g, T=1.5, g_min=3.0)
    assert np.array_equal(m.acceleration(v, a, vl, g), want)
    assert m.emergency_brake and not m.policies_only().emergency_brake


def _small_platoon_csv(tmp_path, seconds=60.0):
    from sumo_rlcf.core.data import Platoon
    from sumo_rlcf.core.idm import IDMParams
    from sumo_rlcf.core.leader import smooth_leaders
    from sumo_rlcf.eval.experiments import LeaderSet, idm_follower, run_platoon

    lv = smooth_leaders(n=1, duration_s=seconds, seed=5)
    run = run_platoon(idm_follower(IDMParams(T=1.0)), LeaderSet("s", lv, np.ones_like(lv, bool), ["s"]), IDMParams(T=1.0), 1)
    pl = Platoon("synthetic", np.arange(lv.shape[1]) * 0.1, np.vstack([lv[0], run.followers[0].speed[0]]), run.followers[0].gap)
    path = tmp_path / "synthetic.csv"
    write_canonical(pl, path)
    return path


def test_crossval_with_given_policy_writes_json(tmp_path, model_path, capsys):
    data = _small_platoon_csv(tmp_path)
    out = tmp_path / "cv"
    rc = crossval.main(["--data", str(data), "--out", str(out), "--policy", model_path, "--starts", "1"])
    assert rc == 0
    cv = json.loads((out / "crossval.json").read_text())
    for key in ("idm_params", "sse_ln_gap", "accumulated_reward"):
        assert key in cv
    assert set(cv["sse_ln_gap"]) == {"rl", "idm"} and set(cv["accumulated_reward"]) == {"rl", "idm"}
    assert cv["sse_ln_gap"]["idm"] < 1.0  # the data was made by an IDM: calibration fits it
    # the reference: the reward's optimum gap g_min + v T (calibrated parameters) at the measured follower's speed
    d = np.genfromtxt(data, delimiter=",", names=True)
    p = cv["idm_params"]
    want = np.sum(np.log((p["g_min"] + p["T"] * d["speed_1"]) / d["gap_1"]) ** 2)
    assert cv["sse_ln_gap_reward_optimum"] == pytest.approx(want, rel=1e-3)  # idm_params: 4 decimals
    assert "the reward's optimum gap" in capsys.readouterr().out
    assert (out / "fig_5_5_crossval.png").is_file()


def test_time_gap_band_bound_is_the_lowest_sse_of_any_follower_inside_the_band():
    from sumo_rlcf.core.data import Platoon
    from sumo_rlcf.core.reward import RewardParams
    from sumo_rlcf.eval.calibration import sse_ln_gap

    rng = np.random.default_rng(3)
    v = np.concatenate([rng.uniform(0.0, 5.0, 50), rng.uniform(5.5, 25.0, 400)])
    g = 2.0 + rng.uniform(0.3, 3.0, v.size) * 1.5 * v + rng.uniform(0.5, 3.0, v.size)
    pl = Platoon("p", np.arange(v.size) * 0.1, np.vstack([v, v]), g[None])
    p = RewardParams(T=1.5, g_min=2.0)
    bound = crossval_eval.time_gap_band_sse(p, pl)
    lo, hi = 2.0 + 0.8 * 1.5 * v, 2.0 + 1.2 * 1.5 * v
    fast = v > 5.0
    assert bound > 0
    for _ in range(200):  # no follower keeping its time gap inside the band above 5 m/s does better
        other = np.where(fast, rng.uniform(lo, hi), rng.uniform(0.5, 80.0, v.size))
        assert sse_ln_gap(other, g) >= bound - 1e-9
    # a measured follower already inside the band everywhere: the bound is 0; the reward optimum is one such follower
    inside = np.where(fast, np.clip(g, lo, hi), g)
    assert crossval_eval.time_gap_band_sse(p, Platoon("q", pl.time, pl.speed, inside[None])) == pytest.approx(0.0, abs=1e-12)
    assert crossval_eval.reward_optimum_sse(p, pl) >= bound


def _fixed_calibration(monkeypatch, **params):
    """Make crossval's and validate's IDM calibration return ``params`` (the calibration itself is tested above)."""
    from sumo_rlcf.core.idm import IDMParams
    from sumo_rlcf.eval import calibration

    fixed = lambda pl, **kw: calibration.Calibration(IDMParams(**params), 1.0)  # noqa: E731
    monkeypatch.setattr(crossval_training, "calibrate_idm", fixed)  # python -m sumo_rlcf.crossval
    monkeypatch.setattr(validate_eval, "calibrate_idm", fixed)  # validate's section 5.5


def test_crossval_drives_a_style_conditioned_model_with_the_calibrated_parameters(tmp_path, monkeypatch):
    from sumo_rlcf import load_model
    from sumo_rlcf.core.data import load_any
    from sumo_rlcf.core.idm import IDMParams
    from sumo_rlcf.core.rollout import follow
    from sumo_rlcf.eval.calibration import sse_ln_gap
    from sumo_rlcf.eval.experiments import idm_follower

    cal = {"T": 1.2, "g_min": 3.0, "a_max": 1.5, "b_comf": 2.5, "v_des": 25.0}
    _fixed_calibration(monkeypatch, **cal)
    data = _small_platoon_csv(tmp_path)
    out = tmp_path / "cv"
    rc = crossval.main(["--data", str(data), "--out", str(out), "--policy", "styled"])
    assert rc == 0
    cv = json.loads((out / "crossval.json").read_text())
    assert cv["rl_styled"] is True and cv["rl_params_mismatch"] == {}
    assert {k: cv["rl_params"][k] for k in cal} == pytest.approx(cal)
    # the RL follower is the styled model at that style, not at its Table 3 default
    pl = load_any(data)
    m = load_model("styled")
    lx, lv, v0, g0 = pl.leader_pos[None], pl.leader_speed[None], pl.speed[1, :1], pl.gap[0, :1]
    sse = lambda fn: float(sse_ln_gap(follow(fn, lx, lv, v0, g0).gap[0], pl.gap[0]))
    styled_sse = sse(m.with_style(**cal))
    assert cv["sse_ln_gap"]["rl"] == pytest.approx(styled_sse) and styled_sse != pytest.approx(sse(m.acceleration))
    assert cv["sse_ln_gap"]["idm"] == pytest.approx(sse(idm_follower(IDMParams(**cal))))


def test_crossval_styled_refuses_a_calibration_outside_its_trained_range(tmp_path, monkeypatch, capsys):
    _fixed_calibration(monkeypatch, T=1.2, g_min=3.0, a_max=1.5, b_comf=0.66, v_des=25.0)
    data = _small_platoon_csv(tmp_path)
    rc = crossval.main(["--data", str(data), "--out", str(tmp_path / "cv"), "--policy", "styled"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert rc == 2 and "b_comf" in err and "outside the trained range" in err
    assert not (tmp_path / "cv").exists()


def test_crossval_unknown_policy_fails_before_calibrating(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(crossval_training, "calibrate_idm", lambda *a, **k: pytest.fail("calibrated before checking the policy"))
    rc = crossval.main(["--data", str(_small_platoon_csv(tmp_path)), "--out", str(tmp_path / "cv"), "--policy", "nope"])
    assert rc == 2 and "unknown policy" in capsys.readouterr().err


def _human_lap(tmp_path, name):
    """The synthetic IDM platoon under the name of a human-driven OpenACC lap (what validate's 5.5 looks for)."""
    from dataclasses import replace

    from sumo_rlcf.core.data import load_any

    return replace(load_any(_small_platoon_csv(tmp_path)), name=name)


@pytest.mark.parametrize("b_comf, evaluated", [(2.5, True), (0.66, False)])
def test_validate_cross_compares_a_styled_model_on_every_human_lap_in_its_trained_range(tmp_path, monkeypatch, b_comf, evaluated):
    from sumo_rlcf import load_model
    from sumo_rlcf.eval.report import Report

    cal = {"T": 1.2, "g_min": 3.0, "a_max": 1.5, "b_comf": b_comf, "v_des": 25.0}
    _fixed_calibration(monkeypatch, **cal)
    laps = [_human_lap(tmp_path, name) for name in validate_eval.HUMAN_DRIVEN_OPENACC]
    rep, summary = Report("t"), {}
    validate_eval._crossval_section(rep, laps, None, False, lambda m: None, tmp_path, summary, load_model("styled"))
    checks = {c.name.split(" (")[0]: c for c in rep.checks}
    assert set(checks) == {"RL SSE(ln g) below IDM's", "RL accumulated reward above IDM's"}
    assert set(summary["idm_calibrations"]) == set(validate_eval.HUMAN_DRIVEN_OPENACC)
    for lap in summary["idm_calibrations"].values():
        assert lap["sse_ln_gap_reward_optimum"] >= lap["sse_ln_gap_time_gap_band"] >= 0
    if evaluated:
        res = summary["crossval_styled"]
        assert set(res) == set(validate_eval.HUMAN_DRIVEN_OPENACC)
        r = next(iter(res.values()))
        assert checks["RL SSE(ln g) below IDM's"].passed == all(x["sse_ln_gap"]["rl"] < x["sse_ln_gap"]["idm"] for x in res.values())
        assert r["rl_params"]["b_comf"] == pytest.approx(b_comf)
        assert all((tmp_path / f"fig_5_5_crossval_{lap}.png").is_file() for lap in res)
    else:
        assert summary["crossval_styled"] == {} and not list(tmp_path.glob("fig_5_5_crossval_*.png"))
        assert all(c.passed is None and "b_comf 0.66 outside [1, 3.5]" in c.detail for c in checks.values())


def test_validate_without_a_styled_model_reports_the_reward_optimum_and_asks_for_crossval(tmp_path, monkeypatch, model_path):
    from sumo_rlcf import load_model
    from sumo_rlcf.eval.report import Report

    _fixed_calibration(monkeypatch, T=1.2, g_min=3.0, a_max=1.5, b_comf=2.5, v_des=25.0)
    rep, summary = Report("t"), {}
    validate_eval._crossval_section(rep, [_human_lap(tmp_path, validate_eval.HUMAN_DRIVEN_OPENACC[0])], None, False, lambda m: None,
                               tmp_path, summary, load_model(model_path))
    (check,) = rep.checks
    assert check.passed is None and "sumo_rlcf.crossval" in check.detail
    assert "crossval_styled" not in summary and summary["idm_calibration"]["sse_ln_gap_reward_optimum"] > 0


def test_crossval_bad_data(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,speed_0,speed_1,gap_1\n0.0,10,10,20\n0.1,10,,20\n0.2,10,10,20\n")
    rc = crossval.main(["--data", str(bad), "--out", str(tmp_path / "cv")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "NaN" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "cv").exists()
    assert crossval.main(["--data", str(tmp_path / "missing.csv")]) == 2


def test_crossval_training_configs_cover_the_data_speed_range():
    from sumo_rlcf.core.idm import IDMParams

    cal = IDMParams(v_des=30.0, T=1.1, g_min=3.0, a_max=1.2, b_comf=1.5)
    lv = np.linspace(0.0, 27.0, 100)
    cfgs = crossval_training.training_configs(cal, lv, 2000, 1000, "free.safetensors")
    for kind in ("free", "follow"):
        c = cfgs[kind]
        assert (c.reward.v_des, c.reward.T, c.reward.g_min, c.reward.a_max, c.reward.b_comf) == (30.0, 1.1, 3.0, 1.2, 1.5)
        assert c.leader.v_max >= 27.0 and c.leader.mu > 7.5
    assert cfgs["follow"].free_policy == "free.safetensors" and cfgs["follow"].total_steps == 2000
    assert cfgs["follow"].n_envs == 8 and not cfgs["follow"].algo.batched_critics and cfgs["follow"].leader.smooth_frac == 0.5
    fast = crossval_training.training_configs(cal, lv, 2000, 1000, "free.safetensors", fast=True, smooth_frac=1.0)
    # the follow discount's horizon stretched by the driver's climb to v_des (25 s against Table 3's 7.5 s)
    for kind, (n_envs, critic, gamma) in (("free", (8, [32, 32], 0.95)), ("follow", (12, [32, 32], 1 - 0.03 * 7.5 / 25))):
        c = fast[kind]
        assert (c.n_envs, c.updates_per_step, c.population, c.algo.batch_size, c.algo.fused_adam) == (n_envs, 1.0, 4, 256, True)
        assert c.algo.critic_hidden == critic and c.algo.gamma == pytest.approx(gamma)
        assert c.reward.b_comf == 1.5 and c.total_steps == (1000 if kind == "free" else 2000)
    assert cfgs["follow"].algo.gamma == pytest.approx(1 - 0.05 * 7.5 / 25)
    assert crossval_training.follow_gamma(0.97, IDMParams()) == 0.97
    assert crossval_training.follow_gamma(0.97, IDMParams(v_des=10.0, a_max=3.0)) == 0.97
    assert fast["follow"].leader.smooth_frac == 1.0 and fast["follow"].env.rest_start_frac == 0.2
    f = fast["follow"]
    assert (f.exploit_every, f.algo.critic_layer_norm, f.algo.actor_lr, f.algo.critic_lr) == (3, True, 0.002, 0.002)
    # --fast stops one evaluation after the first pass, under the benchmark's caps unless steps are given
    assert cfgs["follow"].stop_after_pass == 0 and f.stop_after_pass == fast["free"].stop_after_pass == 1
    capped = crossval_training.training_configs(cal, lv, None, None, "free.safetensors", fast=True)
    assert (capped["free"].total_steps, capped["free"].eval_every) == (200_000, 5000)
    assert (capped["follow"].total_steps, capped["follow"].eval_every) == (300_000, 10_000)
    assert crossval.main(["--data", __file__, "--smooth-frac", "2"]) == 2


def test_stress_oracle_and_families(model_path):
    from sumo_rlcf import load_model

    res = stress_eval.run_stress(load_model(model_path), quick=True)
    fams = {r.family for r in res}
    assert {"emergency", "cut_in", "standing", "ou_sigma_x3"} <= fams
    by = {(r.family, r.model): r for r in res}
    # equal speeds and at least 0.5 x the equilibrium gap: braking at -9 one step late always suffices
    assert by[("emergency", "RL")].avoidable == by[("emergency", "RL")].n
    # a standing leader 10 m ahead of a follower at 1.2 v_des (stopping distance 18 m) is unavoidable
    st = by[("standing", "RL")]
    assert st.avoidable < st.n
    for r in res:
        assert r.collisions_avoidable <= r.collisions <= r.n


def test_stress_cli(tmp_path, model_path, capsys):
    rc = stress.main(["--policy", model_path, "--quick", "--out", str(tmp_path)])
    s = json.loads((tmp_path / "stress.json").read_text())
    bad = sum(r["collisions_avoidable"] for r in s["results"] if r["model"] == "RL")
    assert rc == (0 if bad == 0 else 1)
    assert "avoidable collisions" in capsys.readouterr().out
    assert stress.main(["--policy", "no-such-model"]) == 2


@pytest.mark.parametrize("family", ["emergency", "cut_in", "standing", "ou_sigma_x1.5", "ou_sigma_x2", "ou_sigma_x3"])
def test_shipped_default_has_no_avoidable_collision(family):
    from sumo_rlcf import load_model
    from sumo_rlcf.model.registry import shipped_models

    if "default" not in shipped_models():
        pytest.skip("no shipped 'default' model yet")
    m = load_model("default")
    fam = next(f for f in stress_eval.scenario_families(m.params, quick=False) if f.name == family)
    r = stress_eval.evaluate_family(fam, "RL", m.acceleration)
    assert r.collisions_avoidable == 0, r.worst
