"""``python -m sumo_rlcf.run``: bad input fails with one line and leaves nothing; a good run writes every output."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from sumo_helpers import REPO, leader_vtype, rl_vtype, save_linear_model, write_scenario

from sumo_rlcf.run import main


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return save_linear_model(tmp_path_factory.mktemp("m") / "linear.safetensors", k_gap=30.0, k_dv=15.0)


def _platoon(policy) -> str:
    routes = rl_vtype(policy) + leader_vtype("ou:seed=1,duration=20") + '<route id="r" edges="road"/>'
    routes += '<vehicle id="L" type="lead" route="r" depart="0" departPos="100" departSpeed="7"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departPos="80" departSpeed="7"/>'
    return routes


def _fails(capsys, tmp_path, args: list[str], expect: str) -> str:
    out = tmp_path / "out"
    rc = main([*args, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc != 0
    assert err.startswith("error: ") and "\n" not in err, err
    assert expect in err, err
    assert not out.exists()
    assert not list(tmp_path.glob(".out.*"))
    return err


def test_missing_sumocfg(capsys, tmp_path):
    _fails(capsys, tmp_path, [str(tmp_path / "nope.sumocfg")], "does not exist")


def test_malformed_sumocfg(capsys, tmp_path):
    cfg = tmp_path / "bad.sumocfg"
    cfg.write_text("<configuration><input><net-file value='x.net.xml'/></input>")
    _fails(capsys, tmp_path, [str(cfg)], "not well-formed XML")


def test_missing_network(capsys, tmp_path):
    cfg = tmp_path / "s.sumocfg"
    cfg.write_text('<configuration><input><net-file value="missing.net.xml"/></input></configuration>')
    _fails(capsys, tmp_path, [str(cfg)], "network file")


def test_malformed_route_file(capsys, tmp_path, policy):
    cfg = write_scenario(tmp_path, _platoon(policy))
    (tmp_path / "routes.rou.xml").write_text("<routes><vehicle id='x'></routes>")
    _fails(capsys, tmp_path, [str(cfg)], "route file")


def test_unknown_policy(capsys, tmp_path, policy):
    cfg = write_scenario(tmp_path, _platoon(policy))
    _fails(capsys, tmp_path, [str(cfg), "--policy", "no_such_model"], "unknown policy 'no_such_model'")


def test_policy_file_that_does_not_load(capsys, tmp_path, policy):
    bad = tmp_path / "broken.safetensors"
    bad.write_bytes(b"\x00garbage" * 10)
    cfg = write_scenario(tmp_path, _platoon(policy))
    _fails(capsys, tmp_path, [str(cfg), "--policy", str(bad)], "broken.safetensors")


def test_nothing_selected(capsys, tmp_path):
    routes = '<vType id="car"/><route id="r" edges="road"/><vehicle id="A" type="car" route="r" depart="0"/>'
    cfg = write_scenario(tmp_path, routes)
    _fails(capsys, tmp_path, [str(cfg)], "no vehicle selected")


def test_unknown_control_name(capsys, tmp_path):
    routes = '<vType id="car"/><route id="r" edges="road"/><vehicle id="A" type="car" route="r" depart="0"/>'
    cfg = write_scenario(tmp_path, routes)
    _fails(capsys, tmp_path, [str(cfg), "--control", "truck"], "--control 'truck'")


def test_bad_profile(capsys, tmp_path, policy):
    cfg = write_scenario(tmp_path, _platoon(policy).replace("ou:seed=1,duration=20", "ou:sigma=abc"))
    _fails(capsys, tmp_path, [str(cfg)], "sigma='abc' is not a number")


def test_sumo_rejects_a_route(capsys, tmp_path, policy):
    """A semantic error only SUMO sees (an unknown edge): SUMO's own message as the one error line on stderr,
    exit status 2 like every other bad input, no output."""
    cfg = write_scenario(tmp_path, _platoon(policy).replace('edges="road"', 'edges="nowhere"'))
    out = tmp_path / "out"
    rc = main([str(cfg), "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 2 and not out.exists() and not list(tmp_path.glob(".out.*"))
    assert captured.out == ""
    assert captured.err.strip() == "error: test: rl run: The edge 'nowhere' within the route 'r' is not known."


def test_cli_run_writes_all_outputs(tmp_path, policy):
    """The real command, in a subprocess: trajectories, metrics, plots, and the IDM comparison."""
    cfg = write_scenario(tmp_path, _platoon(policy), end_s=20.0)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "sumo_rlcf.run", str(cfg), "--compare-idm", "--out", str(out), "--seed", "3"]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert f"-> {out}" in res.stdout
    header = (out / "trajectories.csv").read_text().splitlines()[0]
    assert header == "time,vehicle,vtype,controlled,lane,pos,speed,accel,gap,leader,leader_speed"
    assert len((out / "trajectories.csv").read_text().splitlines()) == 1 + 2 * 200
    m = json.loads((out / "metrics.json").read_text())
    for key in ("collisions", "min_gap", "min_ttc", "mean_speed", "vehicles", "detectors"):
        assert key in m
    assert set(m["vehicles"]["F"]) >= {"accel_std", "peak_jerk", "mean_speed", "min_gap"}
    assert m["collisions"] == 0 and m["controlled_vehicles"] == 1
    comp = json.loads((out / "comparison.json").read_text())
    assert set(comp["wall_s"]) == {"rl", "idm"} and comp["idm"]["mode"] == "idm"
    for png in ("platoon.png", "accel_variance.png", "comparison_platoon.png", "idm/platoon.png"):
        assert (out / png).stat().st_size > 10_000
    assert not list(tmp_path.glob(".out.*"))
    # the OU leader is reproducible: same seed in the profile, same trajectory in both runs
    lead_rl = [r for r in (out / "trajectories.csv").read_text().splitlines() if r.split(",")[1] == "L"]
    lead_idm = [r for r in (out / "idm" / "trajectories.csv").read_text().splitlines() if r.split(",")[1] == "L"]
    assert lead_rl == lead_idm
