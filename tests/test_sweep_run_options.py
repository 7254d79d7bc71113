"""The run options the sweeps' axes use: ``--rl-share`` (penetration rate) and ``--scale`` (demand)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sumo_helpers import rl_vtype, save_linear_model, write_scenario

from sumo_rlcf.run import main
from sumo_rlcf.sumo.control import in_rl_share


def test_rl_share_draw_is_stable_and_proportional():
    ids = [f"flow.{i}" for i in range(4000)]
    for share in (0.0, 25.0, 50.0, 100.0):
        picked = [in_rl_share(v, share, seed=7) for v in ids]
        assert picked == [in_rl_share(v, share, seed=7) for v in ids]  # same draw every time
        assert abs(np.mean(picked) - share / 100) < 0.03
    # another seed draws other vehicles; a larger share keeps the vehicles of a smaller one
    assert [in_rl_share(v, 50, 1) for v in ids] != [in_rl_share(v, 50, 2) for v in ids]
    assert all(in_rl_share(v, 75, 3) for v in ids if in_rl_share(v, 25, 3))


@pytest.fixture(scope="module")
def flow_scenario(tmp_path_factory):
    folder = tmp_path_factory.mktemp("flow")
    policy = save_linear_model(folder / "linear.safetensors")
    routes = rl_vtype(policy) + '<route id="r" edges="road"/>'
    routes += '<flow id="f" type="rl" route="r" begin="0" end="60" vehsPerHour="720" departSpeed="10"/>'
    return write_scenario(folder, routes, end_s=60.0)


def _metrics(out, name="metrics.json") -> dict:
    return json.loads((out / name).read_text())


def test_rl_share_and_scale_in_a_run(flow_scenario, tmp_path):
    out = tmp_path / "half"
    args = [str(flow_scenario), "--trajectory-period", "0", "--seed", "5"]
    assert main([*args, "--rl-share", "50", "--compare-idm", "--out", str(out)]) == 0
    rl, idm = _metrics(out), _metrics(out, "idm/metrics.json")
    share = rl["rl_share"]
    assert share["target_pct"] == 50 and share["candidates"] == 12
    assert share["realized_pct"] == pytest.approx(100 * rl["controlled_vehicles"] / 12)
    assert 0 < rl["controlled_vehicles"] < 12
    # the IDM run switches exactly the vehicles the RL run drove
    assert {v for v, m in rl["vehicles"].items() if m["policy"]} == {
        v for v, m in idm["vehicles"].items() if m["policy"]
    }
    assert rl["scale"] is None
    out2 = tmp_path / "double"
    assert main([*args, "--scale", "2", "--out", str(out2)]) == 0
    assert _metrics(out2)["controlled_vehicles"] == 24 and _metrics(out2)["scale"] == 2.0


@pytest.mark.parametrize(
    ("flag", "value", "expect"),
    [("--rl-share", "120", "argument --rl-share: expected a percentage from 0 to 100"),
     ("--scale", "0", "argument --scale: expected a factor > 0")],
)
def test_bad_share_or_scale(flow_scenario, tmp_path, capsys, flag, value, expect):
    out = tmp_path / "out"
    assert main([str(flow_scenario), flag, value, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and expect in err and "\n" not in err
    assert not out.exists()
