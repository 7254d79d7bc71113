"""The city scenarios 8-11: the committed files are what the generator writes, they load and select the right
vehicles, they have the features they are for, and SUMO alone runs each of them without error."""

from __future__ import annotations

import re
import subprocess
import xml.etree.ElementTree as ET

import pytest
from sumo_helpers import REPO

from sumo_rlcf.sumo import city as city_scenarios
from sumo_rlcf.sumo.adapter import sumo_binary
from sumo_rlcf.sumo.control import select
from sumo_rlcf.sumo.scenario import load_scenario

SCENARIOS = REPO / "scenarios"
CFGS = [cfg for name in city_scenarios.CITY for cfg in sorted((SCENARIOS / name).glob("*.sumocfg"))]


def _netconvert_version(net_xml: str) -> str | None:
    m = re.search(r"Eclipse SUMO netconvert (\S+)", net_xml[:400])
    return m.group(1) if m else None


def _lanes(net_xml: str) -> list[tuple[str, str, str]]:
    lane = r'<lane id="([^"]+)" index="\d+" (?:allow="[^"]*" |disallow="[^"]*" )?speed="([^"]+)" length="([^"]+)"'
    return sorted(re.findall(lane, net_xml))


@pytest.mark.parametrize("name", ["10_arterial", "11_motorway"])
def test_committed_city_files_are_what_the_generator_writes(name):
    files = city_scenarios.CITY[name]()
    folder = SCENARIOS / name
    assert sorted(files) == sorted(p.name for p in folder.iterdir()), "rerun python -m sumo_rlcf.scenarios city"
    for fname, text in files.items():
        committed = (folder / fname).read_text()
        if fname.endswith(".net.xml") and _netconvert_version(committed) != _netconvert_version(text):
            # another SUMO version writes the same network in other bytes: compare its lanes
            assert _lanes(committed) == _lanes(text) and _lanes(text), f"{name}/{fname}: rebuild it"
        else:
            assert committed == text, f"{name}/{fname}: rerun python -m sumo_rlcf.scenarios city {name}"


def test_net_header_has_no_date():
    net = (SCENARIOS / "11_motorway/motorway.net.xml").read_text()
    assert "generated on" not in net[:400] and _netconvert_version(net)


def test_trips_are_deterministic_poisson_and_sorted():
    od = [("a", "b", 600.0), ("c", "d", 300.0)]
    first = city_scenarios.poisson_trips(od, 600.0, seed=5)
    assert first == city_scenarios.poisson_trips(od, 600.0, seed=5)
    assert first != city_scenarios.poisson_trips(od, 600.0, seed=6)
    departs = [float(re.search(r'depart="([^"]+)"', t).group(1)) for t in first]
    assert departs == sorted(departs) and 0 <= departs[0] and departs[-1] <= 600
    assert 100 < len(first) < 200  # 150 expected


@pytest.mark.parametrize("cfg", CFGS, ids=lambda p: p.parent.name)
def test_city_scenarios_load_and_select_the_cars_only(cfg):
    sc = load_scenario(cfg)
    sel = select(sc)
    assert sel.policies() == ["default"]
    assert set(sel.by_type) == {"car"}  # buses are SUMO's
    assert sc.time_to_teleport_s == 300 and sc.step_length_s == pytest.approx(0.1) and sc.ballistic
    assert sc.loops and sc.end_s in (600.0, 900.0)
    assert sc.net_file.parent == cfg.parent


def _net(name: str) -> ET.Element:
    (net,) = (SCENARIOS / name).glob("*.net.xml")
    return ET.parse(net).getroot()


def _trips(name: str) -> list[ET.Element]:
    (rou,) = (SCENARIOS / name).glob("*.rou.xml")
    return ET.parse(rou).getroot().findall("trip")


def test_grid_has_fixed_and_actuated_lights_turning_traffic_and_1000_vehicles():
    net = _net("8_signal_grid")
    types = [tl.get("type") for tl in net.iter("tlLogic")]
    assert len(types) == 16 and types.count("static") == 8 and types.count("actuated") == 8
    trips = _trips("8_signal_grid")
    assert len(trips) >= 1000
    side = {t.get("from")[0] + t.get("to")[-2] for t in trips}  # entry side, exit side (W0A0 -> B3NB: "WN")
    assert {"WN", "WS", "SE", "NW"} <= side  # destinations round a corner: routes that turn


def test_unsignalised_has_priority_right_before_left_and_all_way_stop_junctions():
    kinds = [j.get("type") for j in _net("9_unsignalised").iter("junction") if not j.get("id").startswith(":")]
    assert kinds.count("priority") >= 3 and kinds.count("right_before_left") == 5 and kinds.count("allway_stop") == 1
    assert "traffic_light" not in kinds


def test_arterial_has_speed_limit_changes_and_a_bus_line_with_stops():
    net = _net("10_arterial")
    edges = [e for e in net.iter("edge") if e.get("function") != "internal"]
    speed = {e.get("id"): float(e.find("lane").get("speed")) for e in edges}
    assert [round(speed[e] * 3.6) for e in ("WA", "AB", "BJ", "JE")] == [50, 30, 50, 50]
    add = ET.parse(SCENARIOS / "10_arterial/stops.add.xml").getroot()
    stops = {s.get("id") for s in add.iter("busStop")}
    assert len(stops) == 6
    rou = ET.parse(SCENARIOS / "10_arterial/arterial.rou.xml").getroot()
    buses = [f for f in rou.iter("flow") if f.get("type") == "bus"]
    assert len(buses) == 2 and all({s.get("busStop") for s in f.iter("stop")} <= stops for f in buses)
    (bus_type,) = [v for v in rou.iter("vType") if v.get("id") == "bus"]
    assert bus_type.get("vClass") == "bus" and bus_type.find("param") is None


def test_motorway_has_three_lanes_at_120_and_acceleration_lanes():
    net = _net("11_motorway")
    lanes = {e.get("id"): e.findall("lane") for e in net.iter("edge") if e.get("function") != "internal"}
    assert [len(lanes[e]) for e in ("up", "acc1", "mid", "mid2", "acc2", "down")] == [3, 4, 3, 3, 4, 3]
    assert round(float(lanes["up"][0].get("speed")) * 3.6) == 120
    assert {"on1", "on2", "off"} <= set(lanes)


@pytest.mark.parametrize("cfg", CFGS, ids=lambda p: p.parent.name)
def test_city_scenarios_run_30_s_in_sumo_alone(cfg):
    res = subprocess.run(
        [sumo_binary("sumo"), "-c", str(cfg), "--end", "30", "--no-step-log", "--duration-log.statistics",
         "--collision.mingap-factor", "0"],
        capture_output=True, text=True, timeout=120, check=False,
    )
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert "Error" not in out, out
    assert int(re.search(r"Inserted: (\d+)", out).group(1)) > 0
    assert "Teleports" not in out and "Collisions" not in out, out
