"""The shipped networks and scenarios: up to date with their generators, loadable, and runnable."""

from __future__ import annotations

import re
import shutil

import pytest
from sumo_helpers import REPO, save_linear_model, write_scenario

from sumo_rlcf.sumo import generate as scenarios
from sumo_rlcf.sumo import networks
from sumo_rlcf.sumo.control import select
from sumo_rlcf.sumo.runner import RunOptions, prepare, simulate
from sumo_rlcf.sumo.scenario import ScenarioError, load_scenario

SHIPPED = sorted((REPO / "scenarios").glob("[1245]_*/*.sumocfg"))
DATA = scenarios.DATA / scenarios.DEFAULT_SOURCE


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return save_linear_model(tmp_path_factory.mktemp("m") / "linear.safetensors", k_gap=30.0, k_dv=15.0)


def test_shipped_scenario_files_are_what_the_generator_writes():
    for folder, make in scenarios.SHIPPED.items():
        for name, text in make().items():
            assert (REPO / "scenarios" / folder / name).read_text() == text, (
                f"{folder}/{name}: rerun python -m sumo_rlcf.scenarios"
            )


def _lanes(net_xml: str) -> list[tuple[str, str]]:
    return sorted(re.findall(r'<lane id="([^"]+)" index="\d+" speed="[^"]+" length="([^"]+)"', net_xml))


def test_networks_rebuild_to_the_committed_ones(tmp_path):
    built = networks.build(tmp_path)
    assert len(built) == len(networks.sources())
    for net in built:
        committed = REPO / "networks" / net.parent.name / net.name
        assert _lanes(net.read_text()) == _lanes(committed.read_text()), f"rebuild {committed}"
        for src in net.parent.glob("*.[nec][ido][dgn].xml"):
            assert src.read_text() == (committed.parent / src.name).read_text()
    ring = dict(_lanes((REPO / "networks/ring/ring.net.xml").read_text()))
    assert sum(float(x) for x in ring.values()) == pytest.approx(230.0)


@pytest.mark.parametrize("cfg", SHIPPED, ids=lambda p: p.stem)
def test_shipped_scenarios_load_and_select(cfg):
    sc = load_scenario(cfg)
    sel = select(sc)
    assert sel.policies() == ["default"]
    assert set(sel.by_type) & sc.used_types()
    assert sc.end_s is not None


@pytest.mark.parametrize("cfg", SHIPPED, ids=lambda p: p.stem)
def test_shipped_scenarios_run_briefly(cfg, policy, tmp_path):
    end = 200.0 if "bottleneck" in cfg.stem else 15.0  # the first vehicles reach the downstream loop after 167 s
    opts = RunOptions(policy=str(policy), end_s=end, trajectory_period_s=1.0, progress=False)
    res = simulate(prepare(cfg, opts), "rl", tmp_path, opts)
    m = res["metrics"]
    assert m["controlled_vehicles"] > 0
    assert m["steps"] == round(end / 0.1)
    assert (tmp_path / "trajectories.csv").stat().st_size > 0
    if "bottleneck" in cfg.stem:
        assert set(m["detectors"]) == {"up_0", "up_1", "down"} and m["detectors"]["down"]["count"] > 0
        assert m["sections"]["up"]["loops"] == ["up_0", "up_1"]
        assert m["sections"]["up"]["count"] == m["detectors"]["up_0"]["count"] + m["detectors"]["up_1"]["count"]


@pytest.mark.skipif(not DATA.is_file(), reason=f"measured data not present: {DATA}")
def test_real_leader_scenario_from_measured_data(tmp_path, policy):
    folder = tmp_path / "3_real_leader"
    files, duration = scenarios.real_leader(DATA)
    scenarios.write(files, folder)
    shutil.copy(REPO / "scenarios/3_real_leader/real_leader.sumocfg", folder)
    cfg = folder / "real_leader.sumocfg"
    cfg.write_text(cfg.read_text().replace("../../networks", str(REPO / "networks")))
    assert duration == pytest.approx(25.0)
    opts = RunOptions(policy=str(policy), progress=False)
    m = simulate(prepare(cfg, opts), "rl", tmp_path / "out", opts)["metrics"]
    assert m["controlled_vehicles"] == 5 and m["end"] == pytest.approx(25.0)
    lead = m["vehicles"]["leader"]
    assert lead["role"] == "profile" and lead["profile_end"] is None  # the recording lasts the whole run


def test_selection_by_control_names(tmp_path):
    routes = (
        '<vType id="a"/><vType id="b"><param key="rlcf.policy" value="T2.0"/></vType><vType id="c"/>'
        '<vTypeDistribution id="mix" vTypes="a c"/><route id="r" edges="road"/>'
        '<vehicle id="v1" type="a" route="r" depart="0"/><flow id="f" type="mix" route="r" begin="0" end="9" number="3"/>'
        '<vehicle id="v2" type="b" route="r" depart="0"/>'
    )
    sc = load_scenario(write_scenario(tmp_path, routes))
    sel = select(sc)
    assert sel.policy_for("v2", "b") == "T2.0" and sel.policy_for("v1", "a") is None
    sel = select(sc, ("v1", "f"))
    assert sel.policy_for("v1", "a") == "default" and sel.policy_for("f.2", "c") == "default"
    assert sel.policy_for("g.2", "c") is None
    sel = select(sc, ("mix",), policy="T1.0")
    assert sel.policy_for("x", "a") == sel.policy_for("x", "c") == sel.policy_for("v2", "b") == "T1.0"
    with pytest.raises(ScenarioError, match="--control 'nobody'"):
        select(sc, ("nobody",))


def test_selected_type_without_vehicles_is_an_error(tmp_path):
    routes = (
        '<vType id="rl"><param key="rlcf.policy" value="default"/></vType><vType id="car"/><route id="r" edges="road"/>'
    )
    routes += '<vehicle id="v1" type="car" route="r" depart="0"/>'
    with pytest.raises(ScenarioError, match="no vehicle or flow uses them"):
        select(load_scenario(write_scenario(tmp_path, routes)))


def test_warns_about_step_length_and_euler(tmp_path, policy):
    cfg = write_scenario(tmp_path, f'<vType id="rl"><param key="rlcf.policy" value="{policy}"/></vType>'
                         '<route id="r" edges="road"/><vehicle id="v" type="rl" route="r" depart="0"/>')
    cfg.write_text(
        cfg.read_text()
        .replace('value="0.1"', 'value="1.0"')
        .replace('ballistic value="true"', 'ballistic value="false"')
    )
    warnings = prepare(cfg, RunOptions()).warnings
    assert any("step-length 1.0 s" in w for w in warnings) and any("Euler" in w for w in warnings)


def test_a_config_with_gui_only_options_runs_headless(tmp_path, policy):
    """SUMO's headless binary refuses a config with ``<gui_only>`` options (``osg-view``: SUMO's own ``bs3d``
    example): the run leaves them out, with a warning, and the config's relative inputs and outputs still resolve
    against its own folder."""
    cfg = write_scenario(tmp_path / "sc", f'<vType id="rl"><param key="rlcf.policy" value="{policy}"/></vType>'
                         '<route id="r" edges="road"/><vehicle id="v" type="rl" route="r" depart="0"/>')
    cfg.write_text(cfg.read_text().replace(
        "</configuration>",
        '  <output><fcd-output value="fcd.xml"/></output>\n'
        '  <gui_only><gui-settings-file value="view.xml"/><osg-view value="true"/></gui_only>\n</configuration>',
    ))
    opts = RunOptions(end_s=2.0, trajectory_period_s=0.0)
    prep = prepare(cfg, opts)
    assert any("GUI-only options (gui-settings-file, osg-view)" in w for w in prep.warnings)
    res = simulate(prep, "rl", tmp_path / "out", opts)
    assert res["metrics"]["steps"] > 0
    assert (tmp_path / "sc" / "fcd.xml").is_file()  # where the original config puts it
    run_cfg = (tmp_path / "out" / "headless.sumocfg").read_text()
    assert "<gui_only" not in run_cfg and "osg-view" not in run_cfg
    assert f"\"{tmp_path / 'sc' / 'routes.rou.xml'}\"" in run_cfg  # absolute now
