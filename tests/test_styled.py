"""Style-conditioned policies: array rewards, styled environments, training, the model API, calibration."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from sumo_helpers import linear_model

from sumo_rlcf.core.episodes import EnvConfig, scaled_ou
from sumo_rlcf.core.leader import OUParams
from sumo_rlcf.core.observation import StyleRanges
from sumo_rlcf.core.reward import RewardParams, follow_reward, free_reward
from sumo_rlcf.model.policy import Policy
from sumo_rlcf.model.registry import load_model
from sumo_rlcf.model.styled import StyledModel
from sumo_rlcf.training.styled_env import StyledFollowEnv, StyledFreeEnv

FOLLOW_STYLE = StyleRanges(T=[0.6, 2.5], g_min=[1.0, 5.0], b_comf=[1.0, 3.5], v_des=[10.0, 35.0], a_max=[1.0, 4.0])
FREE_STYLE = StyleRanges(v_des=[10.0, 35.0], a_max=[1.0, 4.0])


def styled_linear_model(k_free: float = 3.0, follow_style: StyleRanges = FOLLOW_STYLE) -> StyledModel:
    """``sumo_helpers.linear_model`` with zero-weight style inputs: the style still acts, through each
    driver's own v_des (observation ``v / v_des``) and a_max (action mapping)."""
    base = linear_model(k_free=k_free)

    def pad(pol: Policy, style: StyleRanges) -> Policy:
        (w0, b0), *rest = pol.weights
        w0 = np.concatenate([w0, np.zeros((w0.shape[0], style.n_inputs))], axis=1)
        return Policy(pol.kind, [(w0, b0), *rest], {**pol.meta, "style": style.to_dict()})

    return StyledModel(pad(base.free, FREE_STYLE), pad(base.follow, follow_style), name="styled-linear")


def test_rewards_broadcast_over_per_driver_parameters():
    rng = np.random.default_rng(0)
    n = 7
    g, v, vl = rng.uniform(1, 80, n), rng.uniform(0, 30, n), rng.uniform(0, 30, n)
    a, ap = rng.uniform(-3, 2, n), rng.uniform(-3, 2, n)
    T, gm, b, vd = rng.uniform(0.6, 2.5, n), rng.uniform(1, 5, n), rng.uniform(1, 3.5, n), rng.uniform(10, 35, n)
    arr = RewardParams(T=T, g_min=gm, b_comf=b, v_des=vd)
    want = [follow_reward(g[i : i + 1], v[i : i + 1], vl[i : i + 1], a[i : i + 1], ap[i : i + 1],
                          RewardParams(T=T[i], g_min=gm[i], b_comf=b[i], v_des=vd[i]))[0] for i in range(n)]
    np.testing.assert_allclose(follow_reward(g, v, vl, a, ap, arr), want, rtol=1e-12)
    np.testing.assert_allclose(
        free_reward(v, a, ap, arr)[:2], [free_reward(v[i], a[i], ap[i], RewardParams(v_des=vd[i])) for i in range(2)]
    )
    with pytest.raises(ValueError, match="T_lim"):
        RewardParams(T=np.array([1.0, 8.0]))
    with pytest.raises(ValueError, match="v_des"):
        RewardParams(v_des=np.array([10.0, np.nan]))


def test_style_ranges_normalise_and_reject_bad_ranges():
    p = RewardParams(T=np.array([0.6, 2.5]), v_des=np.array([22.5, 10.0]))
    x = FOLLOW_STYLE.normalize(p)
    assert x.shape == (2, 5)
    np.testing.assert_allclose(x[:, 0], [-1, 1])
    np.testing.assert_allclose(FOLLOW_STYLE.denormalize(x[:, 3], "v_des"), [22.5, 10.0])
    assert StyleRanges.from_dict(FOLLOW_STYLE.to_dict()) == FOLLOW_STYLE
    with pytest.raises(ValueError, match="low < high"):
        StyleRanges(T=[2.0, 1.0])
    with pytest.raises(ValueError, match="unknown style"):
        StyleRanges.from_dict({"tau": [1, 2]})


def test_styled_follow_env_draws_styles_and_scales_leaders():
    env = StyledFollowEnv(64, RewardParams(), OUParams(), EnvConfig(), seed=1, style=FOLLOW_STYLE)
    obs = env.reset()
    assert obs.shape == (64, 9) and env.obs_dim == 9
    assert np.all(np.abs(obs[:, 4:]) <= 1)
    for k in FOLLOW_STYLE.names:
        lo, hi = FOLLOW_STYLE.bounds(k)
        vals = np.asarray(getattr(env.params, k))
        assert vals.shape == (64,) and vals.min() >= lo and vals.max() <= hi and vals.std() > 0
    # each leader stays inside its own scaled OU clip; fast drivers meet fast leaders
    vmax = 16.6 * env.params.v_des / 15.0
    assert np.all(env.leader_v.max(axis=1) <= vmax + 1e-9)
    assert env.leader_v.max() > 20.0
    assert scaled_ou(OUParams(), 30.0).v_max == pytest.approx(33.2) and scaled_ou(OUParams(), 30.0).mu == pytest.approx(
        15.0
    )
    before = np.array(env.params.T)
    obs, r, _, _ = env.step(np.zeros(64))
    assert obs.shape == (64, 9) and np.isfinite(r).all()
    env.reset(np.arange(64) < 8)  # only the reset environments get a new style
    assert np.all(env.params.T[8:] == before[8:]) and np.any(env.params.T[:8] != before[:8])


def test_styled_free_env_uses_each_drivers_a_max():
    env = StyledFreeEnv(16, RewardParams(), seed=2, style=FREE_STYLE)
    env.reset()
    env.v[:] = 5.0
    env.step(np.ones(16))  # full throttle: each car accelerates at its own a_max
    np.testing.assert_allclose(env.a, env.params.a_max)
    with pytest.raises(ValueError, match="free policy"):
        from sumo_rlcf.training.config import TrainConfig
        from sumo_rlcf.training.styled_env import make_env

        make_env(TrainConfig(kind="free", style=FOLLOW_STYLE), 0)
    with pytest.raises(ValueError, match="neither can be hidden"):
        make_env(TrainConfig(kind="free", style=replace(FREE_STYLE, hidden=["v_des"], speed_scale=25.0)), 0)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A few thousand steps of styled follow training: enough to exercise the whole path, not to drive well."""
    from sumo_rlcf.training.config import load_config
    from sumo_rlcf.training.gates import make_gate
    from sumo_rlcf.training.td3 import save_run, train

    out = tmp_path_factory.mktemp("styled")
    cfg = load_config("training/styled_follow.toml", total_steps=1600, eval_every=1600, learning_starts=800, free_policy="",
                      eval_episodes=20)
    res = train(cfg, make_gate(cfg), progress=False, log=None)
    save_run(res, out)
    return out


def test_styled_training_records_style_and_round_trips(trained):
    from sumo_rlcf.model.policy import load_policy

    pol = load_policy(trained / "policy.safetensors")
    assert pol.style == replace(FOLLOW_STYLE, derived=["g_opt", "gap_err"]) and pol.weights[0][0].shape[1] == 11
    meta = json.loads(json.dumps(pol.meta))
    assert meta["style"]["T"] == [0.6, 2.5]
    assert set(meta["gate"]["checks"]) >= {"ou_no_collision", "external_no_collision", "time_gap_T1.5_v15"}
    v = np.array([10.0, 20.0])
    p = replace(RewardParams(), T=np.array([1.0, 2.0]), a_max=np.array([1.0, 3.0]))
    acc = pol.drive(v, np.zeros(2), v, np.array([30.0, 60.0]), params=p)
    assert np.all(acc <= p.a_max + 1e-12)


def test_experimental_tolerance_config_trains_a_v_des_blind_policy_with_a_gap_tolerance_input(tmp_path):
    """training/experiments/styled_follow_tolerance.toml, a few thousand steps: the style record, a follow actor
    blind to v_des, and the gap tolerance as a model input (README, 'Tried to close the time-gap target')."""
    from sumo_rlcf.model.policy import load_policy
    from sumo_rlcf.training.config import load_config
    from sumo_rlcf.training.gates import make_gate
    from sumo_rlcf.training.td3 import save_run, train

    cfg = load_config("training/experiments/styled_follow_tolerance.toml", total_steps=1600, eval_every=1600,
                      learning_starts=800, free_policy="", eval_episodes=20)
    assert cfg.reward.gap_sd_frac == 0.25 and cfg.style.hidden == ["v_des"]
    save_run(train(cfg, make_gate(cfg), progress=False, log=None), tmp_path)
    pol = load_policy(tmp_path / "policy.safetensors")
    assert pol.style.input_names == ("T", "g_min", "b_comf", "a_max", "gap_sd_frac") and pol.style.speed_scale == 25.0
    assert pol.weights[0][0].shape[1] == 4 + 5 + 2
    v, g = np.array([10.0, 10.0]), np.array([30.0, 30.0])
    a1 = pol.drive(v, np.zeros(2), v, g, params=replace(pol.params, v_des=np.array([10.0, 35.0])))
    assert a1[0] == a1[1]  # v_des is not an input of the follow actor
    m = StyledModel(styled_linear_model().free, pol, name="tol")
    assert "gap_sd_frac" in m.style.names
    m.acceleration(v, np.zeros(2), v, g, T=1.0, gap_sd_frac=np.array([0.2, 0.6]))
    with pytest.raises(ValueError, match="gap_sd_frac"):
        m.acceleration(v, np.zeros(2), v, g, gap_sd_frac=0.9)


def test_fine_tune_starts_from_a_trained_actor_keeps_it_frozen_during_warm_up_and_draws_beyond_its_inputs(tmp_path):
    """training/experiments/styled_follow_finetune_lowT.toml, a few thousand steps: the actor starts from the shipped
    styled follow policy, stays exactly that while only the critics warm up, and T is drawn below the 0.6 s its input
    is normalised over (README, 'Tried to close the time-gap target')."""
    from sumo_rlcf.model.policy import load_policy
    from sumo_rlcf.training.config import load_config
    from sumo_rlcf.training.gates import make_gate
    from sumo_rlcf.training.styled_env import make_env
    from sumo_rlcf.training.td3 import TD3, save_run, train

    shipped = load_model("styled").follow
    cfg = load_config("training/experiments/styled_follow_finetune_lowT.toml", total_steps=960, eval_every=960,
                      learning_starts=96, actor_warmup_steps=2000, free_policy="", eval_episodes=20)
    assert cfg.style.bounds("T") == (0.6, 2.5) and cfg.style.draw_bounds("T") == (0.35, 2.5)
    assert StyleRanges.from_dict(cfg.style.to_dict()) == cfg.style
    env = make_env(replace(cfg, n_envs=256), 0)
    env.reset()
    assert np.min(env.params.T) < 0.6 and np.min(env.params.T) >= 0.35 and np.max(env.params.T) <= 2.5
    res = train(cfg, make_gate(cfg), progress=False, log=None)
    save_run(res, tmp_path)
    pol = load_policy(tmp_path / "policy.safetensors")
    assert pol.style == cfg.style and pol.meta["train_config"]["init_policy"] == "styled"
    for (w, b), (w0, b0) in zip(pol.weights, shipped.weights):  # frozen: the shipped weights (to float32 rounding)
        np.testing.assert_allclose(w, w0, atol=1e-6)
        np.testing.assert_allclose(b, b0, atol=1e-6)
    # a style-conditioned model accepts only the normalisation range; the map alone feeds below it
    m = StyledModel(load_model("styled").free, pol, name="ft")
    with pytest.raises(ValueError, match="outside the trained range"):
        m.acceleration(np.array([10.0]), np.zeros(1), np.array([10.0]), np.array([20.0]), T=0.4)
    with pytest.raises(ValueError, match="init_policy"):
        TD3(replace(cfg, init_policy="T1.0"))  # a policy without the style inputs
    # the run continues from its agent state with another draw range (inputs unchanged), not with other inputs
    state = str(tmp_path / "checkpoints" / "step_00000960.agent.pt")
    cont = TD3(replace(cfg, init_policy="", init_agent=state, style=replace(cfg.style, draw={})))
    np.testing.assert_array_equal(cont.actor.net[0].weight.detach().double().numpy(), pol.weights[0][0])
    with pytest.raises(ValueError, match="belongs to another agent: style"):
        TD3(replace(cfg, init_policy="", init_agent=state, style=replace(cfg.style, T=[0.5, 2.5])))
    with pytest.raises(ValueError, match="draw range"):
        replace(cfg.style, draw={"T": [0.8, 2.5]})  # must contain the input range
    with pytest.raises(ValueError, match="draw range"):
        replace(cfg.style, draw={"j_comf": [1.0, 2.0]})


def test_derived_inputs():
    s = replace(FOLLOW_STYLE, derived=["g_opt", "gap_err"])
    p = RewardParams(T=np.array([1.0, 2.0]), g_min=np.array([2.0, 4.0]))
    x = s.inputs(p, np.array([10.0, 0.0]), np.array([24.0, np.inf]))
    assert x.shape == (2, 7)
    np.testing.assert_allclose(x[:, 5], [12.0 / 200.0, 4.0 / 200.0])
    np.testing.assert_allclose(x[:, 6], [1.0, 3.0])  # 24 / 12 - 1; no leader: capped at g_max, clipped at 3
    assert StyleRanges.from_dict(s.to_dict()) == s and "derived" not in FOLLOW_STYLE.to_dict()
    with pytest.raises(ValueError, match="needs the gap"):
        s.inputs(p, np.array([10.0, 0.0]))
    with pytest.raises(ValueError, match="unknown derived"):
        StyleRanges(derived=["tti"])


def test_hidden_v_des_is_drawn_but_not_observed():
    s = replace(FOLLOW_STYLE, hidden=["v_des"], speed_scale=25.0)
    assert s.input_names == ("T", "g_min", "b_comf", "a_max") and s.n_inputs == 4 and "v_des" in s.names
    assert StyleRanges.from_dict(s.to_dict()) == s
    env = StyledFollowEnv(32, RewardParams(), OUParams(), EnvConfig(), seed=3, style=s)
    obs = env.reset()
    assert obs.shape == (32, 8)
    assert np.ptp(env.params.v_des) > 5  # still drawn per episode: it spreads the leaders' speeds
    np.testing.assert_allclose(obs[:, 0], env.v / 25.0)  # speeds on the constant scale, not v / v_des
    # the policy's inputs do not change with v_des: two drivers differing only in v_des get the same observation
    from sumo_rlcf.core.observation import follow_observation

    p1, p2 = RewardParams(v_des=10.0), RewardParams(v_des=35.0)
    args = (np.array([12.0]), np.array([0.5]), np.array([10.0]), np.array([30.0]))
    np.testing.assert_array_equal(
        np.concatenate([follow_observation(*args, p1, 25.0), s.inputs(p1, args[0], args[3])], axis=1),
        np.concatenate([follow_observation(*args, p2, 25.0), s.inputs(p2, args[0], args[3])], axis=1),
    )
    # the comfortable jerk can be a style input too (the last in input order)
    j = replace(FOLLOW_STYLE, j_comf=[1.0, 4.0])
    assert j.names[-1] == "j_comf" and StyleRanges.from_dict(j.to_dict()) == j
    np.testing.assert_allclose(j.normalize(RewardParams(j_comf=np.array([1.0, 2.5])))[:, -1], [-1.0, 0.0])
    with pytest.raises(ValueError, match="need a range"):
        StyleRanges(T=[1.0, 2.0], hidden=["v_des"], speed_scale=25.0)
    with pytest.raises(ValueError, match="speed_scale"):
        replace(FOLLOW_STYLE, hidden=["v_des"])
    with pytest.raises(ValueError, match="speed_scale"):
        replace(FOLLOW_STYLE, speed_scale=-1.0)


def test_styled_model_api_and_errors(tmp_path):
    m = styled_linear_model()
    path = tmp_path / "m.safetensors"
    m.save(path)
    m2 = load_model(path)
    assert isinstance(m2, StyledModel)
    v = np.array([5.0, 12.0, 30.0])
    args = (v, np.zeros(3), v - 1, np.array([20.0, np.inf, 50.0]))
    a1 = m2.acceleration(*args, T=np.array([0.8, 1.5, 2.4]), v_des=30.0)
    np.testing.assert_array_equal(a1, m2.acceleration(*args, style={"T": [0.8, 1.5, 2.4], "v_des": 30.0}))
    np.testing.assert_allclose(
        a1, m.acceleration(*args, T=[0.8, 1.5, 2.4], v_des=30.0), rtol=1e-6
    )  # weights stored as float32
    # defaults are Table 3: equals the same linear model without style inputs (zero style weights)
    np.testing.assert_allclose(m2.acceleration(*args), linear_model().acceleration(*args), rtol=1e-6)
    # a_max per vehicle caps the acceleration, v_des per vehicle sets the free target
    acc = m2.acceleration(
        np.zeros(2),
        np.zeros(2),
        np.zeros(2),
        np.full(2, np.inf),
        a_max=np.array([1.0, 3.0]),
        v_des=np.array([10.0, 30.0]),
    )
    np.testing.assert_allclose(acc, [1.0, 3.0])
    with pytest.raises(ValueError, match=r"trained range \[0.6, 2.5\] s"):
        m2.acceleration(*args, T=3.0)
    with pytest.raises(ValueError, match="shape"):
        m2.acceleration(*args, T=np.ones(2))
    with pytest.raises(ValueError, match="NaN"):
        m2.acceleration(*args, g_min=np.array([2.0, np.nan, 2.0]))
    with pytest.raises(ValueError, match="unknown style"):
        m2.acceleration(*args, style={"tau": 1.0})
    with pytest.raises(ValueError, match="given twice"):
        m2.acceleration(*args, T=1.0, style={"T": 1.2})
    fn = m2.with_style(T=1.0, g_min=3.0)
    np.testing.assert_array_equal(fn(*args), m2.acceleration(*args, T=1.0, g_min=3.0))


def test_calibrate_styled_fits_its_own_trajectory(tmp_path):
    """A follower driven by the styled model with a known v_des: the calibration recovers a fit at least as good."""
    from sumo_rlcf.core.data import Platoon
    from sumo_rlcf.core.rollout import follow_speed_profile
    from sumo_rlcf.eval.calibrate import calibrate_styled
    from sumo_rlcf.sumo.control import vtype_snippet

    m = styled_linear_model()
    t = np.arange(0, 60.0, 0.1)
    lv = 12.0 + 4.0 * np.sin(2 * np.pi * t / 30.0)
    true = {"v_des": 20.0}
    tr = follow_speed_profile(m.with_style(**true), lv[None], np.array([12.0]), np.array([30.0]))
    pl = Platoon("synthetic", t, np.vstack([lv, tr.speed[0]]), tr.gap[:1], {})
    res = calibrate_styled(pl, m, n_starts=1, n_screen=8, maxiter=5)
    assert res["sse_ln_gap"] < 1.0 and not res["collision"]
    assert set(res["params"]) == set(FOLLOW_STYLE.names)
    xml = vtype_snippet(res["params"])
    assert 'tau="' in xml and 'minGap="' in xml and 'decel="' in xml and 'maxSpeed="' in xml and 'accel="' in xml
    assert '<param key="rlcf.policy" value="styled"' in xml
    # a style input without a SUMO attribute (the gap tolerance) becomes an rlcf.* param
    xml = vtype_snippet({"T": 1.2, "gap_sd_frac": 0.3})
    assert 'tau="1.2"' in xml and '<param key="rlcf.gap_sd_frac" value="0.3"' in xml


def test_calibrate_cli_bad_input(tmp_path, capsys):
    from sumo_rlcf.calibrate import main

    assert main(["--data", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("time,speed_0\n0,1\n0.1,x\n")
    assert main(["--data", str(bad), "--model", "idm", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o" / "calibration.json").exists()


def test_calibrate_cli_seed_reaches_the_optimiser(tmp_path):
    """--seed draws the random starts (and the evolution) anew and is recorded in calibration.json."""
    import json

    from sumo_rlcf.calibrate import main
    from sumo_rlcf.core.data import Platoon, write_canonical
    from sumo_rlcf.core.idm import IDMParams
    from sumo_rlcf.core.rollout import follow_speed_profile
    from sumo_rlcf.eval.experiments import idm_follower

    t = np.arange(0, 40.0, 0.1)
    lv = 12.0 + 3.0 * np.sin(2 * np.pi * t / 20.0)
    tr = follow_speed_profile(idm_follower(IDMParams(T=1.2)), lv[None], np.array([12.0]), np.array([20.0]))
    csv = tmp_path / "p.csv"
    write_canonical(Platoon("p", t, np.vstack([lv, tr.speed[0]]), tr.gap[:1], {}), csv)
    starts = {}
    for seed in (0, 3):
        out = tmp_path / f"s{seed}"
        args = ["--data", str(csv), "--model", "idm", "--generations", "0", "--starts", "1", "--maxiter", "2"]
        assert main([*args, "--seed", str(seed), "--out", str(out)]) == 0
        res = json.loads((out / "calibration.json").read_text())
        assert res["seed"] == seed
        starts[seed] = res["models"]["idm"]["starts"][0]["start"]
    assert starts[0] != starts[3]


def test_calibration_goes_into_the_validation_report(tmp_path):
    from sumo_rlcf.eval.calibrate import report_calibration
    from sumo_rlcf.eval.report import Report

    p = {"T": 1.2, "g_min": 2.0, "b_comf": 1.5, "v_des": 25.0, "a_max": 1.1}
    res = {"platoon": "x", "steps": 10, "models": {"styled": {"params": p, "sse_ln_gap": 300.0, "collision": False},
                                                   "idm": {"params": p, "sse_ln_gap": 400.0, "collision": False}}}
    rep = Report("t")
    summary = report_calibration(rep, res, tmp_path / "calibration.json")
    assert rep.checks[-1].mark == "PASS" and summary["styled"]["sse_ln_gap"] == 300.0
    res["models"]["styled"]["sse_ln_gap"] = 500.0
    rep = Report("t")
    report_calibration(rep, res, tmp_path / "calibration.json")
    assert rep.checks[-1].mark == "FAIL"
    assert "300" not in rep.markdown() and "500" in rep.markdown()


def test_styled_check_pieces():
    from sumo_rlcf.core.data import Platoon
    from sumo_rlcf.eval.styled_check import grid_styles, measured_time_gaps, ou_collisions, report_md

    m = styled_linear_model()
    grid = grid_styles(m)
    assert len(grid) == 45 and {s["T"] for s in grid} == {0.6, 1.0, 1.5, 2.0, 2.5}
    styles = [grid[0], grid[-1]]
    coll = ou_collisions(m, styles, episodes=5)
    assert [c["T"] for c in coll] == [0.6, 2.5] and all(c["collisions"] >= 0 for c in coll)
    t = np.arange(0, 30.0, 0.1)
    lv = np.full(t.size, 8.0)
    pl = Platoon("const", t, np.vstack([lv, lv]), np.full((1, t.size), 10.0), {})
    tgs = measured_time_gaps(m, styles, [pl])
    # the batched evaluation equals the gate's one-style-at-a-time measured_time_gap
    from sumo_rlcf.eval.gate import measured_time_gap

    for s, tg in zip(styles, tgs):
        want, n, crashes = measured_time_gap(m.with_style(**s), [pl], m.style_params(None, **s))
        assert (
            tg["steps"] == n > 0 and tg["time_gap_s"] == pytest.approx(want, rel=1e-9) and tg["collisions"] == crashes
        )
    from sumo_rlcf.eval.styled_check import string_stability

    gains = string_stability(m, styles)
    assert [g["T"] for g in gains] == [0.6, 2.5] and all(np.isfinite(g["gain_max"]) and g["gain_max"] > 0 for g in gains)
    from sumo_rlcf.eval.experiments import frequency_response
    from sumo_rlcf.eval.gate import GateLimits
    from sumo_rlcf.eval.styled_check import GAIN_SPEED_FRACTIONS

    for s, g in zip(styles, gains):  # the one batched rollout gives each style what its own rollout gives
        fr = frequency_response(m.with_style(**s), m.style_params(None, **s), np.array(GateLimits().gain_freqs_hz),
                                tuple(c * s["v_des"] for c in GAIN_SPEED_FRACTIONS))
        assert g["gain_max"] == pytest.approx(fr.gain.max(), rel=1e-9) and g["collisions"] == fr.collisions
    res = {"model": "x", "trained_range": m.trained_range(), "episodes_per_style": 5,
           "grid": [{**c, **{f"measured_{k}": v for k, v in g.items() if k not in c}, "gain_max": s["gain_max"],
                     "gain_max_freq_hz": s["gain_max_freq_hz"]} for c, g, s in zip(coll, tgs, gains)],
           "dedicated": [{"T": 1.0, "dedicated": "d", "error": "absent"}],
           "summary": {"styles": 2, "styles_with_collisions": 0, "total_collisions": 0, "time_gap_within_15pct": 1,
                       "max_time_gap_rel_err": 0.1, "measured_collisions": 0, "min_reward_ratio": float("nan"),
                       "string_stable_styles": 1, "max_gain": 1.2}}
    md = report_md(res)
    assert "| 0.6 | 1 | 10 |" in md and "string stable" in md and f"| {gains[0]['gain_max']:.3f} |" in md
    from sumo_rlcf.eval.styled_check import standstill_starts

    starts = standstill_starts(m, duration_s=5.0)
    assert [r["gap0_m"] for r in starts] == [30.0, 100.0, 200.0, None] and all(r["styles"] == 135 for r in starts)
    assert starts[-1]["not_started"] == 0  # the linear model drives off on an empty road


def test_no_leader_within_g_max_is_free_driving():
    """The styled arbitration: min(free, follow), but the free policy alone where the gap is at least g_max."""
    m = styled_linear_model()
    v = np.array([0.0, 5.0, 5.0, 5.0])
    g = np.array([np.inf, 250.0, 200.0, 30.0])
    p = m.style_params(4)
    acc = m.acceleration(v, np.zeros(4), np.zeros(4), g)
    a_free = m.free.drive(v, np.zeros(4), params=p)
    a_follow = m.follow.drive(v, np.zeros(4), np.zeros(4), g, params=p)
    np.testing.assert_allclose(acc[:3], a_free[:3])
    np.testing.assert_allclose(acc[3], min(a_free[3], a_follow[3]))
    assert a_follow[3] < a_free[3]  # the case where the min matters


def test_shipped_styled_model_is_collision_free_on_the_style_grid():
    from sumo_rlcf.eval.styled_check import grid_styles, ou_collisions
    from sumo_rlcf.model.registry import shipped_models

    if "styled" not in shipped_models():
        pytest.skip("no shipped 'styled' model")
    m = load_model("styled")
    assert isinstance(m, StyledModel) and m.emergency_brake
    assert m.meta["gate"]["passed"] is True
    res = ou_collisions(m, grid_styles(m), episodes=100, seed=99)
    assert len(res) == 45
    assert [r for r in res if r["collisions"]] == []
