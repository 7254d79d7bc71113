"""The quality gate on the shipped models (numpy, seconds) and what their files record."""

import subprocess
import sys

import numpy as np
import pytest

from sumo_rlcf import __version__, load_model
from sumo_rlcf.core.data import default_data_dir, measured_leaders
from sumo_rlcf.eval.gate import evaluate_gate, measured_time_gap
from sumo_rlcf.model.registry import shipped_models

STYLES = {"T1.0": 1.0, "default": 1.5, "T2.0": 2.0}
KNOWN_ADVISORY_FAILURES: dict[str, set[str]] = {}
"""None: every shipped style passes every advisory (the default is step 490 000 of training/default_follow.toml;
T1.0, trained with 80 % lagged leaders, keeps |G| at 0.998; docs/research-log.md has the earlier checkpoints)."""


def test_styles_are_shipped():
    assert set(STYLES) <= set(shipped_models())


@pytest.mark.parametrize("name", STYLES)
def test_metadata_records_how_the_model_was_made(name):
    m = load_model(name)
    assert m.params.T == STYLES[name]
    assert m.free.hidden == [16] and m.follow.hidden == [32, 32]
    for pol in (m.free, m.follow):
        meta = pol.meta
        assert meta["algorithm"] in ("td3", "ddpg")
        assert meta["package_version"] == __version__
        assert isinstance(meta["seed"], int) and meta["steps"] > 0
        # every recorded parameter is the one the policy uses; fields added to RewardParams after the model was
        # trained (gap_sd_frac) are absent from its record and take their paper value
        recorded = meta["reward_params"]
        assert recorded == {k: v for k, v in pol.params.to_dict().items() if k in recorded}
        assert set(pol.params.to_dict()) - set(recorded) <= {"gap_sd_frac"} and pol.params.gap_sd_frac == 0.5
        assert meta["train_config"]["kind"] == pol.kind
    assert m.meta["gate"]["passed"] is True


@pytest.mark.parametrize("name", STYLES)
def test_shipped_model_passes_the_synthetic_gate(name):
    m = load_model(name)
    g = evaluate_gate(m.acceleration, m.params, check_free=True)
    assert g.passed, g.summary()
    assert g.figures["ou_collisions"] == 0
    # string stability and starting from rest (advisories of the gate): passed except the known failures
    failed = {k for k, ok in g.advisories.items() if not ok}
    assert failed == KNOWN_ADVISORY_FAILURES.get(name, set()), g.summary()


@pytest.mark.parametrize("name", [*STYLES, "styled"])
def test_emergency_brake_is_silent_in_ordinary_driving(name):
    from sumo_rlcf.core.episodes import ou_episodes
    from sumo_rlcf.core.rollout import follow_speed_profile
    from sumo_rlcf.eval.metrics import external_leader_run

    if name not in shipped_models():
        pytest.skip(f"no shipped {name!r} model")
    m = load_model(name)  # the styled model with its default (Table 3) style
    prof, v0, g0 = ou_episodes(300, m.params, 7)
    with_brake = follow_speed_profile(m.acceleration, prof, v0, g0)
    alone = follow_speed_profile(m.policies_only().acceleration, prof, v0, g0)
    np.testing.assert_array_equal(with_brake.accel, alone.accel)
    np.testing.assert_array_equal(external_leader_run(m.acceleration)[2].accel, external_leader_run(m.policies_only().acceleration)[2].accel)


@pytest.mark.parametrize("name", STYLES)
def test_time_gap_behind_measured_lead_cars(name):
    platoons, _ = measured_leaders()
    ngsim = [p for p in platoons if p.meta.get("format") == "ngsim"]
    if not ngsim:
        pytest.skip(f"no NGSIM chains under {default_data_dir()} (../shared/data absent)")
    m = load_model(name)
    tg, steps, crashes = measured_time_gap(m.acceleration, ngsim, m.params)
    assert crashes == 0
    assert steps > 1000
    assert abs(tg - m.params.T) <= 0.2 * m.params.T, tg


def test_styles_order_their_gaps():
    v = np.full(3, 10.0)
    gaps = []
    for name in ("T1.0", "default", "T2.0"):
        m = load_model(name)
        # equilibrium search: the gap at which a follower at 10 m/s behind a 10 m/s leader holds its speed
        g = np.linspace(5, 60, 221)
        acc = m.acceleration(np.full(g.size, 10.0), np.zeros(g.size), np.full(g.size, 10.0), g)
        gaps.append(g[np.argmin(np.abs(acc))])
    assert gaps[0] < gaps[1] < gaps[2], gaps
    del v


def test_inference_needs_no_torch():
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import numpy as np\n"
        "from sumo_rlcf import load_model\n"
        "m = load_model()\n"
        "print(m.acceleration(np.array([10.0]), np.zeros(1), np.array([8.0]), np.array([20.0]))[0])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert -9.0 <= float(out.stdout) <= 2.0
