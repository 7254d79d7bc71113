"""A controlled follower in SUMO drives exactly as the core's kinematic rollout with the same model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sumo_helpers import REPO, leader_vtype, rl_vtype, save_linear_model, write_scenario

from sumo_rlcf import load_model, shipped_models
from sumo_rlcf.core.leader import external_leader_profile
from sumo_rlcf.core.rollout import follow_speed_profile
from sumo_rlcf.sumo.runner import RunOptions, prepare, simulate

SCENARIO_1 = REPO / "scenarios" / "1_external_leader" / "external_leader.sumocfg"
TOLERANCE_M = 0.05
STEPS_60S = 600


def _models(tmp_path_factory) -> list[tuple[str, Path]]:
    out = [("linear", save_linear_model(tmp_path_factory.mktemp("m") / "linear.safetensors", k_gap=30.0, k_dv=15.0))]
    out += [(name, name) for name in ("default",) if name in shipped_models()]
    return out


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return _models(tmp_path_factory)


def _sumo_follower(cfg: Path, policy, out: Path, vehicle: str = "rl_1", end_s: float = 60.0) -> dict:
    opts = RunOptions(policy=str(policy), end_s=end_s, trajectory_period_s=0.0, progress=False)
    res = simulate(prepare(cfg, opts), "rl", out, opts)
    return res["series"]["vehicles"][vehicle] | {"metrics": res["metrics"]}


def test_external_leader_follower_matches_internal_rollout(models, tmp_path):
    """Section 5.1 in SUMO (scripted leader from leader.csv) against follow_speed_profile: same gap over 60 s."""
    lv = external_leader_profile()[None, : STEPS_60S + 1]
    for name, policy in models:
        s = _sumo_follower(SCENARIO_1, policy, tmp_path / name)
        ref = follow_speed_profile(load_model(policy).acceleration, lv, np.zeros(1), np.full(1, 200.0))
        n = min(s["gap"].size, STEPS_60S + 1)
        assert n == STEPS_60S  # SUMO's first reading is at t = 0.1 s, the departure state
        err = np.abs(s["gap"][:n] - ref.gap[0, :n])
        assert err.max() < TOLERANCE_M, f"{name}: gap differs by {err.max():.4f} m at t={err.argmax() * 0.1:.1f} s"
        assert np.abs(s["speed"][:n] - ref.speed[0, :n]).max() < 0.01
        assert np.abs(s["accel"][:n] - ref.accel[0, :n]).max() < 0.05
        if name == "linear":  # no stop within a step: the two agree to rounding
            assert err.max() < 1e-6
            assert ref.speed[0, :n].max() > 12.0 and ref.gap[0, :n].min() < 12.0  # it really drove and followed


def test_stops_within_a_step_stay_within_tolerance(tmp_path):
    """A follower braking hard to stops: SUMO's setSpeed(0) covers v dt / 2 in the stopping step, the core's
    ballistic step v^2 / (2|a|), at most |a| dt^2 / 8 = 1.1 cm apart per stop; exact until the first stop."""
    t = np.arange(0.0, 40.05, 0.1)
    lead = np.interp(t, [0.0, 5.0, 5.0 + 10.0 / 9.0, 40.0], [10.0, 10.0, 0.0, 0.0])
    (tmp_path / "brake.csv").write_text("time,speed\n" + "".join(f"{a:.1f},{b:.6f}\n" for a, b in zip(t, lead)))
    policy = save_linear_model(tmp_path / "stiff.safetensors", k_gap=400.0, k_dv=0.0)  # stops, creeps, stops ...
    # tau only for SUMO's insertion check, which would otherwise delay a follower this close
    routes = leader_vtype("brake.csv") + rl_vtype(policy, tau=0.3) + '<route id="r" edges="road"/>'
    routes += '<vehicle id="L" type="lead" route="r" depart="0" departPos="200" departSpeed="10"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departPos="183" departSpeed="10"/>'
    cfg = write_scenario(tmp_path, routes, end_s=40.0)
    s = _sumo_follower(cfg, policy, tmp_path / "out", "F", 40.0)
    ref = follow_speed_profile(load_model(policy).acceleration, lead[None], np.full(1, 10.0), np.full(1, 12.0))
    n = s["gap"].size
    assert n == 400
    v = ref.speed[0, :n]
    stop_steps = np.flatnonzero((v[1:] == 0) & (v[:-1] > 0)) + 1
    assert stop_steps.size >= 1, "the follower should come to a stop within a step"
    err = np.abs(s["gap"] - ref.gap[0, :n])
    assert err[: stop_steps[0]].max() < 1e-6
    assert err.max() <= stop_steps.size * 9.0 * 0.1**2 / 8 + 1e-9
    assert err.max() < TOLERANCE_M
    assert s["metrics"]["collisions"] == 0
