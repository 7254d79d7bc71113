"""What the controller reads from SUMO and how it copes: gaps, no leader, leader changes, leaving, teleports, lane ends, collisions."""

from __future__ import annotations

import numpy as np
import pytest
from sumo_helpers import leader_vtype, rl_vtype, rows_of, save_linear_model, write_scenario

from sumo_rlcf.sumo.runner import RunOptions, prepare, simulate


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return save_linear_model(tmp_path_factory.mktemp("m") / "linear.safetensors", k_gap=30.0, k_dv=15.0)


def _run(cfg, end_s: float, mode: str = "rl"):
    opts = RunOptions(end_s=end_s, progress=False)
    out = cfg.parent / f"out_{mode}"
    res = simulate(prepare(cfg, opts), mode, out, opts)
    return res, out / "trajectories.csv"


def _f(x: str) -> float:
    return float(x) if x != "" else np.inf


def test_gap_is_bumper_to_bumper_with_min_gap_added_back(policy, tmp_path):
    """getLeader's gap excludes the ego's minGap (here 3.7 m, unlike g_min): the recorded gap is front-to-back."""
    routes = (
        rl_vtype(policy, min_gap=3.7, tau=0.5) + '<vType id="car" length="4.2" minGap="1"/><route id="r" edges="road"/>'
    )
    routes += '<vehicle id="A" type="car" route="r" depart="0" departPos="100" departSpeed="8"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departPos="70" departSpeed="8"/>'
    res, traj = _run(write_scenario(tmp_path, routes, end_s=20.0), 20.0)
    a, f = rows_of(traj, "A"), rows_of(traj, "F")
    assert len(a) == len(f) == 200
    expected = np.array([float(ra["pos"]) - 4.2 - float(rf["pos"]) for ra, rf in zip(a, f)])
    gaps = np.array([float(r["gap"]) for r in f])
    assert gaps[0] == pytest.approx(100 - 4.2 - 70)
    np.testing.assert_allclose(gaps, expected, atol=2e-3)  # CSV rounding only
    assert {r["leader"] for r in f} == {"A"}
    assert res["metrics"]["min_gap"] == pytest.approx(gaps.min(), abs=1e-3)


def test_no_leader_drives_free_towards_v_des(policy, tmp_path):
    routes = (
        rl_vtype(policy)
        + '<route id="r" edges="road"/><vehicle id="F" type="rl" route="r" depart="0" departSpeed="5"/>'
    )
    res, traj = _run(write_scenario(tmp_path, routes, end_s=40.0), 40.0)
    rows = rows_of(traj, "F")
    assert all(r["leader"] == "" and r["gap"] == "" and r["leader_speed"] == "" for r in rows)
    assert all(r["controlled"] == "1" for r in rows)
    assert float(rows[-1]["speed"]) == pytest.approx(15.0, abs=0.3)
    m = res["metrics"]
    assert m["min_gap"] is None and m["min_ttc"] is None and m["collisions"] == 0


def test_leader_changes_by_cut_in_and_own_lane_change(policy, tmp_path):
    """B merges from the ending lane in front of F; then F overtakes on that lane (SUMO's lane-change model)."""
    routes = rl_vtype(policy) + '<vType id="car" length="5" minGap="2" maxSpeed="10"/><route id="r" edges="up down"/>'
    routes += '<vehicle id="A" type="car" route="r" depart="0" departLane="0" departPos="300" departSpeed="10"/>'
    routes += '<vehicle id="B" type="car" route="r" depart="0" departLane="1" departPos="200" departSpeed="10"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departLane="0" departPos="100" departSpeed="10"/>'
    res, traj = _run(write_scenario(tmp_path, routes, net="bottleneck", end_s=60.0), 60.0)
    rows = rows_of(traj, "F")
    leaders = [r["leader"] for r in rows]
    assert leaders[0] == "A" and "B" in leaders
    k = leaders.index("B")
    assert _f(rows[k]["gap"]) < _f(rows[k - 1]["gap"])  # the cut-in shortened the gap
    assert {r["lane"] for r in rows} >= {"up_0", "up_1"}  # F changed lanes too: its leader follows its lane
    assert res["metrics"]["collisions"] == 0


def test_leader_and_follower_leave(policy, tmp_path):
    """The leader arrives at 500 m: the follower then has no leader; then the follower arrives itself."""
    routes = rl_vtype(policy) + '<vType id="car" length="5" minGap="2"/><route id="r" edges="road"/>'
    routes += '<vehicle id="A" type="car" route="r" depart="0" departPos="150" departSpeed="8" arrivalPos="500"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departPos="100" departSpeed="8" arrivalPos="900"/>'
    res, traj = _run(write_scenario(tmp_path, routes, end_s=200.0), 200.0)
    rows = rows_of(traj, "F")
    leaders = [r["leader"] for r in rows]
    assert leaders[0] == "A" and leaders[-1] == ""
    gone = leaders.index("")
    assert all(lead == "" for lead in leaders[gone:])
    assert float(rows[-1]["pos"]) > 880
    f = res["metrics"]["vehicles"]["F"]
    assert f["arrival"] is not None and f["arrival"] < 200
    assert "A" not in res["metrics"]["vehicles"]  # not selected, not scripted: SUMO's, not observed
    assert res["metrics"]["steps"] < 2000  # stops once nobody is left


def test_teleported_leader_disappears_and_comes_back(policy, tmp_path):
    """A scripted leader standing still is teleported by SUMO (time-to-teleport 5 s) to the next edge."""
    (tmp_path / "stand.csv").write_text("time,speed\n0,0\n60,0\n")
    routes = rl_vtype(policy) + leader_vtype("stand.csv") + '<route id="r" edges="up down"/>'
    routes += '<vehicle id="L" type="lead" route="r" depart="0" departLane="0" departPos="500" departSpeed="0"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departLane="0" departPos="400" departSpeed="10"/>'
    cfg = write_scenario(tmp_path, routes, net="bottleneck", end_s=30.0, processing='<time-to-teleport value="5"/>')
    res, traj = _run(cfg, 30.0)
    lanes = [r["lane"] for r in rows_of(traj, "L")]
    assert lanes[0] == "up_0" and "down_0" in lanes
    assert res["metrics"]["teleports"] >= 1
    assert len(rows_of(traj, "F")) == 300


def test_lane_end_is_a_standing_obstacle(policy, tmp_path):
    """An RL vehicle on the ending lane that may not change lanes stops before the lane's end (g_min)."""
    lc_off = ' lcStrategic="-1" lcKeepRight="0" lcSpeedGain="0" lcCooperative="0"'
    routes = rl_vtype(policy, extra=lc_off) + '<route id="r" edges="up down"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departLane="1" departPos="1500" departSpeed="10"/>'
    cfg = write_scenario(tmp_path, routes, net="bottleneck", end_s=120.0, processing='<time-to-teleport value="-1"/>')
    res, traj = _run(cfg, 120.0)
    rows = rows_of(traj, "F")
    assert {r["lane"] for r in rows} == {"up_1"}
    pos = np.array([float(r["pos"]) for r in rows])
    assert pos.max() < 2000.0 - 1.0 and pos[-1] > 2000.0 - 3.0
    assert float(rows[-1]["speed"]) < 0.05
    assert res["metrics"]["collisions"] == 0


def test_forced_collision_is_counted_once(policy, tmp_path):
    """A leader stopping dead (10 -> 0 m/s in one step) 3 m ahead: the follower cannot avoid it; one event."""
    (tmp_path / "wall.csv").write_text("time,speed\n0,10\n0.1,0\n30,0\n")
    routes = rl_vtype(policy, tau=0.1) + leader_vtype("wall.csv") + '<route id="r" edges="road"/>'
    routes += '<vehicle id="L" type="lead" route="r" depart="0" departPos="100" departSpeed="10"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departPos="92" departSpeed="10"/>'
    res, traj = _run(write_scenario(tmp_path, routes, end_s=10.0), 10.0)
    m = res["metrics"]
    assert m["collisions"] == 1
    ev = m["collision_events"][0]
    assert (ev["collider"], ev["victim"]) == ("F", "L")
    assert 0.1 < ev["time"] < 1.5
    assert m["min_gap"] < 0 and m["min_ttc"] == 0.0
    gaps = [_f(r["gap"]) for r in rows_of(traj, "F")]
    assert sum(g < 0 for g in gaps) > 1  # the overlap lasts several steps, still one collision


def test_idm_run_switches_selected_vehicles_to_idm(policy, tmp_path):
    """--compare-idm: same vehicles observed, driven by SUMO's IDM with the model's parameters, not by the policy."""
    routes = rl_vtype(policy) + '<route id="r" edges="road"/>'
    routes += '<vehicle id="A" type="rl" route="r" depart="0" departPos="200" departSpeed="0"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departPos="100" departSpeed="0"/>'
    cfg = write_scenario(tmp_path, routes, end_s=30.0)
    res, traj = _run(cfg, 30.0, mode="idm")
    rows = rows_of(traj, "A")
    assert all(r["controlled"] == "0" for r in rows)
    speed = np.array([float(r["speed"]) for r in rows])
    # IDM free road from rest with a = 2, v0 = 15, delta 4: a(0) = 2, below v0 at 30 s, never above it
    assert float(rows[0]["speed"]) == 0.0 and 0.17 < speed[1] < 0.23
    assert speed.max() <= 15.0 + 1e-9 and speed[-1] > 13.0
    assert res["metrics"]["vehicles"]["A"]["role"] == "idm"
    add = (tmp_path / "out_idm" / "idm_vtypes.add.xml").read_text()
    assert 'id="rl@rlcf_idm"' in add and 'carFollowModel="IDM"' in add and 'tau="1.5"' in add and 'delta="4.0"' in add


def test_two_driver_styles_in_one_scenario(tmp_path):
    """Two vTypes with their own policy files (v_des 10 and 15 m/s), batched per policy; a vehicle-level profile."""
    from sumo_rlcf.core.reward import RewardParams

    slow = save_linear_model(tmp_path / "slow.safetensors", params=RewardParams(v_des=10.0))
    fast = save_linear_model(tmp_path / "fast.safetensors")
    routes = rl_vtype(slow).replace('id="rl"', 'id="slow"') + rl_vtype(fast).replace('id="rl"', 'id="fast"')
    routes += '<vType id="car" maxSpeed="40"/><route id="r" edges="road"/>'
    routes += '<vehicle id="S" type="slow" route="r" depart="0" departPos="300" departSpeed="5"/>'
    routes += '<vehicle id="F" type="fast" route="r" depart="0" departPos="600" departSpeed="5"/>'
    routes += '<vehicle id="P" type="car" route="r" depart="0" departPos="100" departSpeed="3">'
    routes += '<param key="rlcf.speed_profile" value="ou:seed=5,duration=20"/></vehicle>'
    res, traj = _run(write_scenario(tmp_path, routes, end_s=60.0), 60.0)
    assert float(rows_of(traj, "S")[-1]["speed"]) == pytest.approx(10.0, abs=0.3)
    assert float(rows_of(traj, "F")[-1]["speed"]) == pytest.approx(15.0, abs=0.3)
    veh = res["metrics"]["vehicles"]
    assert veh["S"]["policy"].endswith("slow.safetensors") and veh["F"]["policy"].endswith("fast.safetensors")
    assert veh["P"]["role"] == "profile" and veh["P"]["profile_end"] == pytest.approx(20.1, abs=0.15)
    assert veh["P"]["time_gap_steps"] == 0 and veh["P"]["mean_time_gap"] is None  # a scripted vehicle has no driver
    assert veh["S"]["time_gap_steps"] > 0 and veh["S"]["mean_time_gap"] > 0  # S follows P below 0.9 of its v_des
    assert {r["controlled"] for r in rows_of(traj, "P")} == {"0"}


def test_policy_takes_over_when_the_profile_ends(policy, tmp_path):
    """A selected vehicle with a 5 s warm-up profile: scripted (controlled 0) until then, the policy from the next step."""
    (tmp_path / "warmup.csv").write_text("time,speed\n0,0\n5,5\n")
    routes = rl_vtype(policy) + '<route id="r" edges="road"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departSpeed="0">'
    routes += '<param key="rlcf.speed_profile" value="warmup.csv"/></vehicle>'
    res, traj = _run(write_scenario(tmp_path, routes, end_s=30.0), 30.0)
    rows = rows_of(traj, "F")
    flags = [r["controlled"] for r in rows]
    first = flags.index("1")
    assert set(flags[:first]) == {"0"} and set(flags[first:]) == {"1"}
    assert float(rows[first]["time"]) == pytest.approx(5.1, abs=0.01)  # profile's last speed reached at 5.1 s
    assert float(rows[first - 1]["speed"]) == pytest.approx(4.9, abs=1e-3)
    assert float(rows[-1]["speed"]) > 12.0  # the policy drives on towards v_des
    assert res["metrics"]["vehicles"]["F"]["profile_end"] == pytest.approx(5.1, abs=0.01)
