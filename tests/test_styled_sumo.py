"""The SUMO plugin with a style-conditioned model: each vType's attributes (and rlcf.* params) set its driver style."""

from __future__ import annotations

import pytest
from sumo_helpers import rows_of, write_scenario
from test_styled import styled_linear_model

from sumo_rlcf.sumo.control import vtype_style
from sumo_rlcf.sumo.runner import RunOptions, prepare, simulate
from sumo_rlcf.sumo.scenario import ScenarioError, VType


@pytest.fixture(scope="module")
def styled(tmp_path_factory):
    path = tmp_path_factory.mktemp("m") / "styled.safetensors"
    styled_linear_model().save(path)
    return path


def test_vtype_attributes_map_to_the_style():
    m = styled_linear_model()
    vt = VType(
        "a",
        {"tau": "0.9", "minGap": "3", "decel": "2.5", "maxSpeed": "30", "desiredMaxSpeed": "25", "accel": "1.2"},
        {},
        None,
    )
    assert vtype_style(m, vt) == {"T": 0.9, "g_min": 3.0, "b_comf": 2.5, "v_des": 25.0, "a_max": 1.2}
    # rlcf.* params on the vType, then on the vehicle, override; unset attributes take Table 3, not SUMO's defaults
    vt2 = VType("b", {"tau": "0.9"}, {"rlcf.T": "2.0"}, None)
    assert vtype_style(m, vt2, {"rlcf.v_des": "12"}) == {
        "T": 2.0,
        "g_min": 2.0,
        "b_comf": 2.0,
        "v_des": 12.0,
        "a_max": 2.0,
    }
    assert vtype_style(m, None) == {"T": 1.5, "g_min": 2.0, "b_comf": 2.0, "v_des": 15.0, "a_max": 2.0}
    with pytest.raises(ScenarioError, match=r"vType 'c'.*decel|vType 'c'.*b_comf.*trained range"):
        vtype_style(m, VType("c", {"decel": "4.5"}, {}, None))
    with pytest.raises(ScenarioError, match="not a number"):
        vtype_style(m, VType("d", {}, {"rlcf.T": "fast"}, None))


def test_a_style_input_without_a_sumo_attribute_comes_from_its_rlcf_param():
    from dataclasses import replace

    from test_styled import FOLLOW_STYLE

    m = styled_linear_model(follow_style=replace(FOLLOW_STYLE, gap_sd_frac=[0.2, 0.6]))
    assert vtype_style(m, VType("e", {"tau": "1.2"}, {"rlcf.gap_sd_frac": "0.3"}, None))["gap_sd_frac"] == 0.3
    assert vtype_style(m, None)["gap_sd_frac"] == 0.5  # the paper's width, the model's base parameter
    with pytest.raises(ScenarioError, match="gap_sd_frac.*trained range"):
        vtype_style(m, VType("f", {}, {"rlcf.gap_sd_frac": "0.9"}, None))


def _vtype(vid: str, policy, attrs: str, params: str = "") -> str:
    return f'<vType id="{vid}" length="5" {attrs}><param key="rlcf.policy" value="{policy}"/>{params}</vType>'


def test_one_model_many_styles_in_one_route_file(styled, tmp_path):
    routes = _vtype("slow", styled, 'maxSpeed="10" minGap="2" tau="1" decel="2" accel="1.5"')
    routes += _vtype(
        "fast", styled, 'maxSpeed="30" minGap="3" tau="2" decel="3" accel="2"', '<param key="rlcf.v_des" value="20"/>'
    )
    routes += '<route id="r" edges="road"/>'
    routes += '<vehicle id="S" type="slow" route="r" depart="0" departPos="100" departSpeed="5"/>'
    routes += '<vehicle id="F" type="fast" route="r" depart="0" departPos="600" departSpeed="5"/>'
    cfg = write_scenario(tmp_path, routes, end_s=60.0)
    opts = RunOptions(end_s=60.0, progress=False)
    res = simulate(prepare(cfg, opts), "rl", tmp_path / "out", opts)
    traj = tmp_path / "out" / "trajectories.csv"
    assert float(rows_of(traj, "S")[-1]["speed"]) == pytest.approx(10.0, abs=0.3)
    assert float(rows_of(traj, "F")[-1]["speed"]) == pytest.approx(20.0, abs=0.3)
    veh = res["metrics"]["vehicles"]
    assert veh["S"]["style"] == {"T": 1.0, "g_min": 2.0, "b_comf": 2.0, "v_des": 10.0, "a_max": 1.5}
    assert veh["F"]["style"] == {"T": 2.0, "g_min": 3.0, "b_comf": 3.0, "v_des": 20.0, "a_max": 2.0}


def test_out_of_range_vtype_fails_before_sumo_starts(styled, tmp_path):
    routes = (
        _vtype("x", styled, 'maxSpeed="50"')
        + '<route id="r" edges="road"/><vehicle id="X" type="x" route="r" depart="0"/>'
    )
    cfg = write_scenario(tmp_path, routes)
    with pytest.raises(ScenarioError, match=r"vType 'x'.*v_des.*\[10, 35\] m/s"):
        prepare(cfg, RunOptions(progress=False))
