"""SUMO's rules bind the RL drivers: signals, right of way, speed limits, stops, lane changes, queues beyond junctions.

Each test builds a tiny network in ``tmp_path`` with SUMO's netconvert (internal
links on, so junctions behave as in real networks), drives the shipped
``default`` model through it and reads ``trajectories.csv``, ``metrics.json``'s
figures and SUMO's own outputs.

Each behaviour is also run with the plugin's look-ahead switched off
(``no_rules``: ``Lookahead.scan`` finds no obstacle, ``Lookahead.speed_caps``
caps nothing): the same measurements must then show the behaviour missing, so
every test is proven able to fail. The lane-change test also injects leaders one
step old (``stale_leader``), the fault it is about."""

from __future__ import annotations

import csv
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from sumo_rlcf.sumo.adapter import Simulation, sumo_binary
from sumo_rlcf.sumo.lookahead import Lookahead
from sumo_rlcf.sumo.runner import Controller, RunOptions, prepare, simulate

DT = 0.1
B_COMF = 2.0
"""The default model's comfortable deceleration, m/s^2."""
RL_VTYPE = (
    '<vType id="rl" length="5" minGap="2" maxSpeed="30" accel="2" decel="{decel}" tau="{tau}" speedFactor="{sf}" '
    'speedDev="0"><param key="rlcf.policy" value="default"/></vType>'
)
CAR_VTYPE = '<vType id="car" length="5" minGap="2.5" speedDev="0"{extra}/>'
RULES = pytest.mark.parametrize("rules", [True, False], ids=["rules", "no_rules"])


def _rl(sf: float = 1.0, tau: float = 1.0, decel: float = 2.0) -> str:
    """The RL vType (``tau`` and ``decel`` only matter to SUMO's insertion check)."""
    return RL_VTYPE.format(sf=sf, tau=tau, decel=decel)


def _car(extra: str = "") -> str:
    return CAR_VTYPE.format(extra=extra)


def _net(folder: Path, nodes: str, edges: str, connections: str = "", tll: str = "") -> Path:
    """``net.net.xml`` built by netconvert from plain nod/edg (con, tll) XML bodies."""
    folder.mkdir(parents=True, exist_ok=True)
    files = {
        "nod": ("nodes", nodes), "edg": ("edges", edges), "con": ("connections", connections), "tll": ("tlLogics", tll)
    }  # fmt: skip
    opt = {"nod": "--node-files", "edg": "--edge-files", "con": "--connection-files", "tll": "--tllogic-files"}
    cmd = [sumo_binary("netconvert"), "--no-turnarounds", "true", "--output-file", "net.net.xml"]
    for ext, (root, body) in files.items():
        if body:
            (folder / f"net.{ext}.xml").write_text(f"<{root}>{body}</{root}>\n")
            cmd += [opt[ext], f"net.{ext}.xml"]
    res = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    return folder / "net.net.xml"


def _lane_length(net: Path, lane: str) -> float:
    for el in ET.parse(net).getroot().iter("lane"):
        if el.get("id") == lane:
            return float(el.get("length"))
    raise KeyError(lane)


def _scenario(folder: Path, routes: str, end_s: float, additional: str = "", output: str = "") -> Path:
    """``test.sumocfg`` on ``net.net.xml`` with these routes (and additionals), junction collisions checked."""
    (folder / "routes.rou.xml").write_text(f"<routes>{routes}</routes>\n")
    add = ""
    if additional:
        (folder / "extra.add.xml").write_text(f"<additional>{additional}</additional>\n")
        add = '<additional-files value="extra.add.xml"/>'
    cfg = folder / "test.sumocfg"
    cfg.write_text(
        "<configuration>"
        f'<input><net-file value="net.net.xml"/><route-files value="routes.rou.xml"/>{add}</input>'
        f'<time><begin value="0"/><end value="{end_s}"/></time>'
        '<processing><collision.check-junctions value="true"/><time-to-teleport value="-1"/></processing>'
        f"{output}</configuration>\n"
    )
    return cfg


@dataclass
class Run:
    metrics: dict
    rows: dict[str, list[dict]]
    """trajectories.csv rows per vehicle."""

    def col(self, vid: str, key: str) -> np.ndarray:
        return np.array([float(r[key]) if r[key] != "" else np.nan for r in self.rows[vid]])

    def lanes(self, vid: str) -> list[str]:
        return [r["lane"] for r in self.rows[vid]]

    def first_time(self, vid: str, pred) -> float:
        """Time of the vehicle's first row whose lane satisfies ``pred`` (inf: never)."""
        return next((float(r["time"]) for r in self.rows[vid] if pred(r["lane"])), np.inf)

    def peak_decel(self, vid: str, rows: slice = slice(None)) -> float:
        """Largest deceleration over ``rows``, m/s^2: SUMO's realized acceleration (``accel``) and, as a
        cross-check that also sees SUMO's own emergency stops, the speed difference to the previous row."""
        v = self.col(vid, "speed")
        dv = np.r_[0.0, np.diff(v) / DT]
        return float(max(0.0, -self.col(vid, "accel")[rows].min(initial=0.0), -dv[rows].min(initial=0.0)))


def _run(cfg: Path, end_s: float, rules: bool, monkeypatch) -> Run:
    if not rules:
        monkeypatch.setattr(Lookahead, "scan", lambda self, *a, **k: (np.zeros(0, int), np.zeros(0), np.zeros(0)))
        monkeypatch.setattr(Lookahead, "speed_caps", lambda self, ids, speed: np.full(len(ids), np.inf))
    run = _simulate(cfg, end_s, cfg.parent / "out")
    monkeypatch.undo()
    return run


def _simulate(cfg: Path, end_s: float, out: Path) -> Run:
    """An RL run of ``cfg`` to ``end_s`` into ``out``: its metrics and trajectories."""
    opts = RunOptions(end_s=end_s, progress=False)
    res = simulate(prepare(cfg, opts), "rl", out, opts)
    rows: dict[str, list[dict]] = {}
    with (out / "trajectories.csv").open() as f:
        for r in csv.DictReader(f):
            rows.setdefault(r["vehicle"], []).append(r)
    return Run(res["metrics"], rows)


def _expect(facts: dict[str, bool], rules: bool, fail_without: tuple[str, ...]) -> None:
    """With the rules every fact holds; without them at least one of ``fail_without`` does not."""
    if rules:
        assert all(facts.values()), facts
    else:
        assert not all(facts[k] for k in fail_without), f"the test cannot fail without the rules: {facts}"


def _signal_net(folder: Path, phases: list[tuple[float, str]], approach_m: float) -> tuple[Path, float]:
    """A straight road through one fixed-time signal (program from a .tll.xml): ``in`` (``approach_m``) -> ``out``."""
    tll = '<tlLogic id="J" type="static" programID="0" offset="0">'
    tll += "".join(f'<phase duration="{d:g}" state="{s}"/>' for d, s in phases) + "</tlLogic>"
    net = _net(
        folder,
        f'<node id="A" x="0" y="0"/><node id="J" x="{approach_m:g}" y="0" type="traffic_light"/>'
        f'<node id="B" x="{approach_m + 300:g}" y="0"/>',
        '<edge id="in" from="A" to="J" speed="20"/><edge id="out" from="J" to="B" speed="20"/>',
        tll=tll,
    )
    return net, _lane_length(net, "in_0")


def _cross(
    folder: Path, node_type: str, major_priority: int = 1, tll: str = "", lanes: dict[str, int] | None = None
) -> Path:
    """A four-arm junction ``J``: edges ``SJ JN`` (south to north), ``WJ JE`` (west to east), ``EJ JW``, ``NJ JS``;
    the west-east road gets ``major_priority`` (above 1: a priority road); ``tll``: a signal program for ``J``;
    ``lanes``: lane counts of some edges (the others have one)."""
    pts = {"W": (-300, 0), "E": (300, 0), "S": (0, -300), "N": (0, 300)}
    nodes = f'<node id="J" x="0" y="0" type="{node_type}"/>'
    nodes += "".join(f'<node id="{k}" x="{x}" y="{y}"/>' for k, (x, y) in pts.items())
    edges = ""
    for a, b in ("SJ", "JN", "NJ", "JS", "WJ", "JE", "EJ", "JW"):
        prio = major_priority if "W" in a + b or "E" in a + b else 1
        n = (lanes or {}).get(a + b, 1)
        edges += f'<edge id="{a}{b}" from="{a}" to="{b}" speed="13.89" priority="{prio}" numLanes="{n}"/>'
    return _net(folder, nodes, edges, tll=tll)


# -- traffic lights --------------------------------------------------------------------------------------------------
@RULES
def test_light_turning_red_stops_the_car_before_the_line_at_comfortable_deceleration(rules, tmp_path, monkeypatch):
    """Green 8 s, yellow 3 s, red from 11 s: the car, at 15 m/s, is about 100 m from the line when red starts."""
    net, length = _signal_net(tmp_path, [(8, "G"), (3, "y"), (40, "r"), (20, "G")], 500.0)
    routes = _rl() + '<route id="r" edges="in out"/>'
    routes += f'<vehicle id="E" type="rl" route="r" depart="0" departPos="{length - 265:g}" departSpeed="15"/>'
    run = _run(_scenario(tmp_path, routes, 40.0), 40.0, rules, monkeypatch)
    t, pos, v, lanes = run.col("E", "time"), run.col("E", "pos"), run.col("E", "speed"), run.lanes("E")
    red = (t >= 11.0) & (t < 51.0)
    at_red = int(np.argmax(t >= 11.0))
    assert lanes[at_red] == "in_0" and 85.0 < length - pos[at_red] < 115.0  # the scenario is the one described
    facts = {
        "front_behind_line_while_red": all(lane == "in_0" and p <= length for lane, p, r in zip(lanes, pos, red) if r),
        "stands_at_the_line": lanes[-1] == "in_0" and length - 5.0 < pos[-1] <= length and v[-1] < 0.1,
        "peak_decel_within_b_comf": run.peak_decel("E") <= B_COMF,
        "no_red_light_violation": run.metrics["red_light_violations"] == 0,
    }
    _expect(facts, rules, ("front_behind_line_while_red", "stands_at_the_line"))


def _count_calls(monkeypatch, name: str, vehicle_of) -> dict[str, int]:
    """Calls of ``Lookahead.<name>`` per vehicle while ``monkeypatch`` holds (``vehicle_of`` takes the call's
    arguments and names its vehicle), filled as the run goes."""
    counts: dict[str, int] = {}
    real = getattr(Lookahead, name)

    def counted(self, *a):
        vid = vehicle_of(self, *a)
        counts[vid] = counts.get(vid, 0) + 1
        return real(self, *a)

    monkeypatch.setattr(Lookahead, name, counted)
    return counts


def test_a_queue_at_red_is_scanned_only_at_its_head_and_drives_as_if_all_were(tmp_path, monkeypatch):
    """Four RL cars queue at a red light, then the light turns green. While a car stands behind a standing leader
    short of the lane's end the look-ahead skips it (nothing it could find lies nearer than that leader), and takes
    it up again as soon as either moves: the head is scanned every step, the cars behind far less, and every car
    drives exactly as when every car is scanned every step (the queue's trajectories agree to a micrometre)."""
    import sumo_rlcf.sumo.lookahead as la

    _signal_net(tmp_path, [(60, "r"), (60, "G")], 400.0)
    routes = _rl() + '<route id="r" edges="in out"/>'
    for k, vid in enumerate("ABCD"):
        routes += f'<vehicle id="{vid}" type="rl" route="r" depart="{2 * k}" departPos="0" departSpeed="10"/>'
    cfg = _scenario(tmp_path, routes, 90.0)

    def drive(margin_m: float) -> tuple[Run, dict[str, int]]:
        scans = _count_calls(monkeypatch, "_scan_one", lambda self, t, vid, *a: vid)
        monkeypatch.setattr(la, "QUEUE_MARGIN_M", margin_m)
        run = _simulate(cfg, 90.0, tmp_path / f"out_{margin_m}")
        monkeypatch.undo()
        return run, scans

    run, scans = drive(la.QUEUE_MARGIN_M)
    every, scans_every = drive(np.inf)  # never queued: each car scanned whenever it is due
    t = run.col("D", "time")
    assert run.col("D", "speed")[(t > 50.0) & (t < 60.0)].max() < 0.1  # D stands at the queue's tail at red
    assert all(np.isfinite(run.first_time(v, lambda lane: lane == "out_0")) for v in "ABCD")  # all cross at green
    for vid in "ABCD":
        assert np.abs(run.col(vid, "pos") - every.col(vid, "pos")).max() < 1e-6, vid
    assert scans["A"] == scans_every["A"]
    assert all(scans[v] < scans_every[v] - 100 for v in "BCD"), (scans, scans_every)  # 10 s and more skipped
    assert run.metrics["red_light_violations"] == 0


@RULES
def test_green_light_is_passed_without_slowing_down(rules, tmp_path, monkeypatch):
    """G reaches the line at green and keeps its speed; R, behind it, arrives after the light turned red and stops
    there: the light is seen, green is no obstacle (without the rules R runs the red)."""
    net, length = _signal_net(tmp_path, [(20, "G"), (3, "y"), (40, "r")], 800.0)
    routes = _rl() + '<route id="r" edges="in out"/>'
    routes += f'<vehicle id="G" type="rl" route="r" depart="0" departPos="{length - 265:g}" departSpeed="15"/>'
    routes += f'<vehicle id="R" type="rl" route="r" depart="0" departPos="{length - 450:g}" departSpeed="15"/>'
    run = _run(_scenario(tmp_path, routes, 50.0), 50.0, rules, monkeypatch)
    g_pos, g_v, g_lanes = run.col("G", "pos"), run.col("G", "speed"), run.lanes("G")
    approach = [i for i, (lane, p) in enumerate(zip(g_lanes, g_pos)) if lane == "in_0" and p >= length - 150.0]
    v_app = g_v[approach[0]]
    passed = run.first_time("G", lambda lane: lane == "out_0")
    r_t, r_lanes = run.col("R", "time"), run.lanes("R")
    facts = {
        "green_passed_at_green": passed < 20.0,
        "green_not_slowed": v_app > 14.0 and g_v[approach[0] :].min() >= v_app - 0.1,
        "red_stops_the_next_car": all(lane == "in_0" for lane, t in zip(r_lanes, r_t) if 23.0 <= t < 50.0),
    }
    _expect(facts, rules, ("red_stops_the_next_car",))


def _signalled_cross(folder: Path, green_from: tuple[str, ...]) -> None:
    """The four-arm junction of :func:`_cross` under a signal, the west-east road the major one in the network's
    static right of way, with one phase: green for the links from ``green_from``, red for the others."""
    net = _cross(folder, "traffic_light", major_priority=3)
    cons = [c for c in ET.parse(net).getroot().iter("connection") if c.get("tl") == "J"]
    state = ["r"] * (1 + max(int(c.get("linkIndex")) for c in cons))
    for c in cons:
        if c.get("from") in green_from:
            state[int(c.get("linkIndex"))] = "G"
    phase = f'<phase duration="200" state="{"".join(state)}"/>'
    _cross(folder, "traffic_light", 3, tll=f'<tlLogic id="J" type="static" programID="0" offset="0">{phase}</tlLogic>')


@RULES
def test_green_light_does_not_yield_to_cross_traffic_facing_red(rules, tmp_path, monkeypatch):
    """Green for the minor road (south to north), red for the major one: G crosses on green without stopping while
    X, on the major road and due at the junction at the same moment, stops at its red. SUMO's junction foe pairs
    rank X first (the network's static right of way); at a signal only the light counts."""
    _signalled_cross(tmp_path, ("SJ", "NJ"))
    routes = _rl() + '<route id="minor" edges="SJ JN"/><route id="major" edges="WJ JE"/>'
    routes += '<vehicle id="G" type="rl" route="minor" depart="0" departPos="100" departSpeed="13.89"/>'
    routes += '<vehicle id="X" type="rl" route="major" depart="0" departPos="100" departSpeed="13.89"/>'
    run = _run(_scenario(tmp_path, routes, 40.0), 40.0, rules, monkeypatch)
    g_v, g_lanes = run.col("G", "speed"), run.lanes("G")
    x_lanes = run.lanes("X")
    facts = {
        "green_not_slowed": min(v for lane, v in zip(g_lanes, g_v) if lane == "SJ_0" or lane.startswith(":")) > 13.0,
        "green_crosses": "JN_0" in g_lanes,
        "red_stops": all(lane == "WJ_0" for lane in x_lanes),
        "no_red_light_violation": run.metrics["red_light_violations"] == 0,
        "no_collision": run.metrics["collisions"] == 0,
    }
    _expect(facts, rules, ("red_stops",))


def test_a_car_waiting_at_red_skips_its_crossing_scan_and_drives_as_if_it_did_not(tmp_path, monkeypatch):
    """X waits at its red on the major road while three cars cross on the minor road's green. A car that already
    stops at its line for its link's state is told nothing more by the crossings (outside the junction every wait
    they impose is at that same line), so their scan is skipped for it: X's crossings are scanned far less, the
    crossing cars' as often, and every car drives exactly as with the scan (trajectories agree to a micrometre)."""
    import sumo_rlcf.sumo.lookahead as la

    _signalled_cross(tmp_path, ("SJ", "NJ"))
    routes = _rl() + '<route id="minor" edges="SJ JN"/><route id="major" edges="WJ JE"/>'
    routes += '<vehicle id="X" type="rl" route="major" depart="0" departPos="100" departSpeed="13.89"/>'
    for k in range(3):
        routes += f'<vehicle id="G{k}" type="rl" route="minor" depart="{4 * k}" departPos="60" departSpeed="13.89"/>'
    cfg = _scenario(tmp_path, routes, 40.0)

    def drive(skip: bool) -> tuple[Run, dict[str, int]]:
        scans = _count_calls(monkeypatch, "_crossing_foes", lambda self, d, *a: next(
            v for v, dd in self.drivers.items() if dd is d))
        if not skip:
            monkeypatch.setattr(la.Lookahead, "_stops_at_line_anyway", staticmethod(lambda *a: False))
        run = _simulate(cfg, 40.0, tmp_path / f"out_{skip}")
        monkeypatch.undo()
        return run, scans

    run, scans = drive(True)
    every, scans_every = drive(False)
    assert all(lane == "WJ_0" for lane in run.lanes("X"))  # X stands at its red throughout
    assert all("JN_0" in run.lanes(f"G{k}") for k in range(3))  # the minor road's cars cross
    for vid in ["X", "G0", "G1", "G2"]:
        assert np.abs(run.col(vid, "pos") - every.col(vid, "pos")).max() < 1e-6, vid
        assert np.abs(run.col(vid, "speed") - every.col(vid, "speed")).max() < 1e-6, vid
    assert all(scans.get(f"G{k}") == scans_every.get(f"G{k}") for k in range(3)), (scans, scans_every)
    assert scans.get("X", 0) < scans_every["X"] - 100, (scans, scans_every)  # 10 s and more skipped
    assert run.metrics["red_light_violations"] == 0 and run.metrics["collisions"] == 0


class _SiblingSim:
    """Just what ``Lookahead._sibling_leaders`` asks of SUMO: lane ``in_0`` has two movements, straight through
    ``:J_0_0`` and right through ``:J_1_0`` (both 20 m), and one vehicle F, 5 m long, on the right turn."""

    def __init__(self, f_pos_m: float):
        self.f_pos_m = f_pos_m

    def lane_vias(self, lane):
        return (":J_0_0", ":J_1_0")

    def lane_vehicles(self, lane):
        return ("F",) if lane == ":J_1_0" else ()

    def length_m(self, veh):
        return 5.0

    def positions_and_speeds(self, vehs):
        return [(w, self.f_pos_m, 3.0) for w in vehs]

    def lane_info(self, lane):
        return 20.0, 13.89

    def lane_next(self, lane):
        return "out_0"


@pytest.mark.parametrize(
    "ego_to_end_m, f_pos_m, leader_gap_m",
    [(10.0, 7.0, 12.0), (-1.0, 7.0, 1.0), (-15.0, 7.0, None), (-6.0, 7.0, None)],
    ids=["ego_before_the_line", "ego_just_inside", "ego_far_inside", "f_back_level_with_ego_front"],
)
def test_a_vehicle_turning_off_is_a_leader_only_ahead_of_the_ego(ego_to_end_m, f_pos_m, leader_gap_m):
    """F has left the ego's lane for the right turn and its back (2 m into the junction) is still where the two
    movements share the junction: a leader of the straight-on ego while it is ahead of the ego's front, never once
    the ego has passed it (that had read as a negative gap and set off the emergency brake inside junctions)."""
    look = Lookahead(_SiblingSim(f_pos_m), DT)
    got = look._sibling_leaders("in_0", ":J_0_0", ego_to_end_m)
    if leader_gap_m is None:
        assert got == []
    else:
        assert got == [(pytest.approx(leader_gap_m), 3.0)]


class _EntrySim:
    """Lane ``in_0`` with one link, through ``:J_0_0``, whose state is ``state`` now."""

    def __init__(self, state: str):
        self.state = state

    def via_origin(self, via):
        return ("in_0", 0) if via == ":J_0_0" else None

    def lane_links(self, lane):
        return [("out_0", False, self.state not in "rRu", False, ":J_0_0", self.state, "s", 10.0)]


@pytest.mark.parametrize("before, now, counted", [("r", "G", False), ("y", "r", True), ("r", "r", True), ("G", "G", False)],
                         ids=["set_off_as_it_turned_green", "crossed_as_it_turned_red", "crossed_on_red", "green"])
def test_a_red_light_entry_is_judged_by_the_state_in_the_step_of_entry(before, now, counted):
    """SUMO switches a light at the start of a step: a car that enters its link in the step the light turns green
    did not run the red it saw before that step (SUMO's own drivers, standing at their line, were counted so in a
    generated grid); one that enters in the step it turns red did."""
    look = Lookahead(_EntrySim(now), DT)
    look._step_cache(1.0)
    assert look._entered_on_red(":J_0_0", before) is counted
    assert look._entered_on_red("out_0", before) is (before in "ru")  # no internal lane: the state seen before


class _YellowSim:
    """Just what ``Lookahead._crossing_foes`` asks of SUMO for one left turn ``:J_L_0`` (8 m to its waiting point,
    then ``:J_L2_0``), entered from ``NJ_0``, crossing the oncoming straight-on lane ``:J_S_0``, entered from
    ``SJ_0`` (100 m); every link shows ``state``; on ``SJ_0`` drives O at ``foe_speed`` m/s, ``foe_to_line`` m
    before the line."""

    def __init__(self, state: str, foe_speed: float, foe_to_line: float):
        self.state, self.foe_speed, self.foe_to_line = state, foe_speed, foe_to_line

    def lane_info(self, lane):
        return {"SJ_0": 100.0, ":J_L_0": 8.0}.get(lane, 20.0), 13.89

    def lane_next(self, lane):
        return ":J_L2_0" if lane == ":J_L_0" else "out_0"

    def lane_vehicles(self, lane):
        return ("O",) if lane == "SJ_0" else ()

    def positions_and_speeds(self, vehs):
        return [(w, 100.0 - self.foe_to_line, self.foe_speed) for w in vehs]

    def length_m(self, veh):
        return 5.0

    def via_origin(self, via):
        return ("NJ_0", 0)

    def lane_links(self, lane):
        """Each lane's links, in ``getNextLinks``' format, every one showing ``state``."""
        return [("out_0", True, True, False, "", self.state, "s", 0.0)] * 4


@pytest.mark.parametrize(
    "yielded_before, foe_speed, foe_to_line, waits",
    [(True, 12.0, 30.0, True), (True, 12.0, 50.0, False), (False, 12.0, 30.0, False)],
    ids=["oncoming_passes_on_yellow", "oncoming_can_stop", "protected_turn"],
)
def test_permissive_turn_caught_by_yellow_still_yields(yielded_before, foe_speed, foe_to_line, waits):
    """L, turning left on a permissive green (``g``), was too close to the line to stop when its light turned
    yellow and has just entered the junction, at 2.8 m/s. The oncoming O, 30 m before its line at 12 m/s, cannot
    stop for its yellow at the scenario's 2 m/s^2 either and passes: L must let it by at its waiting point (it had
    crossed in front of O: ``y`` is no yield state; a junction collision in the signalised grid). O 50 m away
    stops for its yellow; a protected turn (``G`` before the yellow) has no oncoming traffic to yield to."""
    from sumo_rlcf.sumo.lookahead import Driver

    look = Lookahead(_YellowSim("y", foe_speed, foe_to_line), DT, yellow_decel=2.0)
    look._movements[(":J_L_0", False)] = (20.0, [(":J_S_0", 12.0, 10.0, 2.0, (), False, ("SJ_0", 1))])
    d = Driver(5.0, 2.0, 1.0, 2.0, 2.0, 15.0, 1.0, ("NJ", "JE"), False)
    d.origin, d.move_via, d.move_state = "NJ_0", ":J_L_0", "y"
    d.move_yield_state = "g" if yielded_before else ""
    got = look._crossing_foes(d, ":J_L_0", "y", -0.5, 2.8, pos=0.5)
    assert got == ([(pytest.approx(8.0 - 0.5), 0.0)] if waits else [])


def test_no_lane_changes_inside_a_junction(tmp_path, monkeypatch):
    """An RL car crossing a junction on a two-lane road has SUMO's lane changes switched off from its first step on
    the junction's two-lane internal edge to its first step beyond, and its own lane-change mode back after it
    (cars changing lanes inside the signalised grid's junctions had hit left turners standing across their new
    lane); a one-lane road's junction, where no lane can be changed, costs no call."""
    _cross(tmp_path, "priority", lanes={"SJ": 2, "JN": 2})
    routes = _rl() + '<route id="straight" edges="SJ JN"/><route id="one_lane" edges="WJ JE"/>'
    routes += '<vehicle id="O" type="rl" route="one_lane" depart="0" departPos="250" departSpeed="13"/>'
    routes += '<vehicle id="E" type="rl" route="straight" depart="0" departPos="250" departSpeed="13"/>'
    calls = []
    original = Simulation.set_lane_change_mode

    def record(self, veh, mode):
        calls.append((veh, mode, self._t.vehicle.getLaneID(veh)))
        original(self, veh, mode)

    monkeypatch.setattr(Simulation, "set_lane_change_mode", record)
    cfg = _scenario(tmp_path, routes, 20.0)
    opts = RunOptions(end_s=20.0, progress=False)
    simulate(prepare(cfg, opts), "rl", cfg.parent / "out", opts)
    assert [(v, m) for v, m, _ in calls] == [("E", 0), ("E", 1621)]  # off, then SUMO's default mode again
    assert calls[0][2].startswith(":") and calls[1][2].startswith("JN_")


# -- unsignalised junctions --------------------------------------------------------------------------------------------
@RULES
def test_minor_road_waits_for_the_major_road_foe_then_goes(rules, tmp_path, monkeypatch):
    """Priority junction: R on the minor road (south to north), F (SUMO's driver) on the major road reaching the
    junction just after R would: R stops before the line, F passes first, then R goes and arrives; no collision."""
    _cross(tmp_path, "priority", major_priority=3)
    routes = _rl() + _car() + '<route id="minor" edges="SJ JN"/><route id="major" edges="WJ JE"/>'
    routes += '<vehicle id="R" type="rl" route="minor" depart="0" departPos="100" departSpeed="13.89"/>'
    routes += '<vehicle id="F" type="car" route="major" depart="0" departPos="20" departSpeed="13.89"/>'
    run = _run(_scenario(tmp_path, routes, 60.0), 60.0, rules, monkeypatch)
    lanes, v = run.lanes("R"), run.col("R", "speed")
    r_enters = run.first_time("R", lambda lane: lane.startswith(":"))
    f_leaves = run.first_time("F", lambda lane: lane == "JE_0")
    facts = {
        "foe_passes_first": f_leaves < r_enters,
        "stops_before_the_line": min(s for lane, s in zip(lanes, v) if lane == "SJ_0") < 0.3,
        "then_goes_and_arrives": run.metrics["vehicles"]["R"]["arrival"] is not None,
        "no_collision": run.metrics["collisions"] == 0,
    }
    _expect(facts, rules, ("foe_passes_first", "stops_before_the_line"))


@pytest.mark.parametrize(
    "rules, foe_depart_s",
    [(True, 4.0), (False, 4.0), (True, 12.0)],
    ids=["rules-same_time", "no_rules-same_time", "rules-later"],
)
def test_right_before_left_yields_to_the_vehicle_from_the_right(rules, foe_depart_s, tmp_path, monkeypatch):
    """Right-before-left junction: R heads north, F (SUMO's driver) comes from R's right (east, heading west).

    ``same_time``: F reaches the junction when R would (alone R enters at about 15.5 s, as F does): R lets F go
    first, without braking beyond b_comf, and goes within 3 s of F's leaving. ``later``: F arrives 8 s after R:
    R goes first, as it would alone (it does not wait for a foe still far away, nor for itself)."""
    _cross(tmp_path, "right_before_left")
    routes = _rl() + _car() + '<route id="north" edges="SJ JN"/><route id="west" edges="EJ JW"/>'
    routes += '<vehicle id="R" type="rl" route="north" depart="0" departPos="150" departSpeed="10"/>'
    routes += f'<vehicle id="F" type="car" route="west" depart="{foe_depart_s:g}" departPos="150" departSpeed="10"/>'
    run = _run(_scenario(tmp_path, routes, 60.0), 60.0, rules, monkeypatch)
    r_enters = run.first_time("R", lambda lane: lane.startswith(":"))
    f_enters = run.first_time("F", lambda lane: lane.startswith(":"))
    f_leaves = run.first_time("F", lambda lane: lane == "JW_0")
    common = {
        "decel_within_b_comf": run.peak_decel("R") <= B_COMF,
        "arrives": run.metrics["vehicles"]["R"]["arrival"] is not None,
        "no_collision": run.metrics["collisions"] == 0,
    }
    if foe_depart_s < 10.0:
        assert 14.0 < f_enters < 17.0  # F arrives when R alone would
        facts = {"right_goes_first": f_enters < r_enters, "then_goes": r_enters < f_leaves + 3.0, **common}
        _expect(facts, rules, ("right_goes_first",))
    else:
        assert f_enters > 22.0
        _expect({"goes_first_as_alone": r_enters < 16.5, **common}, rules, ())


@pytest.mark.parametrize(
    "rules, foe_pos_m, foe_depart_s",
    [(True, 120, 0.0), (False, 120, 0.0), *((True, 20, d) for d in (0.0, 1.25, 1.6, 2.2, 3.0))],
    ids=["rules-early", "no_rules-early", "rules-0.0s", "rules-1.25s", "rules-1.6s", "rules-2.2s", "rules-3.0s"],
)
def test_minor_road_gap_acceptance_is_safe_for_any_foe_timing(rules, foe_pos_m, foe_depart_s, tmp_path, monkeypatch):
    """The priority junction of the minor-road test with the major-road foe F arriving earlier or later: whether R
    waits or goes first, R never brakes beyond b_comf (SUMO's IDM in its place: 1.75 m/s^2 at most), F is never
    made to brake (alone it peaks at 1.3 m/s^2), neither stands inside the junction, and nobody collides.
    ``early``: F reaches the junction when R would at full speed, so without the rules they meet."""
    _cross(tmp_path, "priority", major_priority=3)
    routes = _rl() + _car() + '<route id="minor" edges="SJ JN"/><route id="major" edges="WJ JE"/>'
    routes += '<vehicle id="R" type="rl" route="minor" depart="0" departPos="100" departSpeed="13.89"/>'
    routes += f'<vehicle id="F" type="car" route="major" depart="{foe_depart_s:g}" departPos="{foe_pos_m}" '
    routes += 'departSpeed="13.89"/>'
    run = _run(_scenario(tmp_path, routes, 60.0), 60.0, rules, monkeypatch)

    def stands_inside(vid: str) -> bool:
        return any(lane.startswith(":") and s < 0.1 for lane, s in zip(run.lanes(vid), run.col(vid, "speed")))

    facts = {
        "minor_decel_within_b_comf": run.peak_decel("R") <= B_COMF,
        "major_not_made_to_brake": run.peak_decel("F") <= 2.0,
        "nobody_stands_inside": not stands_inside("R") and not stands_inside("F"),
        "no_collision": run.metrics["collisions"] == 0,
        "arrives": run.metrics["vehicles"]["R"]["arrival"] is not None,
    }
    _expect(facts, rules, ("major_not_made_to_brake", "no_collision"))


@pytest.mark.parametrize("rules, foe", [(True, False), (True, True), (False, False)],
                         ids=["rules-empty", "rules-major_foe", "no_rules-empty"])
def test_stop_sign_halts_the_car_then_lets_it_go_once_the_major_road_is_clear(rules, foe, tmp_path, monkeypatch):
    """Stop sign on the minor road (``priority_stop``): R (RL, 13.89 m/s, 100 m into the minor road) halts before
    the line, lets F (SUMO's driver on the major road, if any) pass, then goes at once: SUMO's own driver in R's
    place enters at 23.0 s either way. SUMO's ``isOpen`` falls back to false as soon as a car that halted moves (its
    waiting time resets), so without the permission kept after the halt R stopped again and again and entered at
    48.8 s."""
    _cross(tmp_path, "priority_stop", major_priority=3)
    routes = _rl() + _car() + '<route id="minor" edges="SJ JN"/><route id="major" edges="WJ JE"/>'
    routes += '<vehicle id="R" type="rl" route="minor" depart="0" departPos="100" departSpeed="13.89"/>'
    if foe:
        routes += '<vehicle id="F" type="car" route="major" depart="0" departPos="20" departSpeed="13.89"/>'
    run = _run(_scenario(tmp_path, routes, 60.0), 60.0, rules, monkeypatch)
    r_enters = run.first_time("R", lambda lane: lane.startswith(":"))
    facts = {
        "halts_before_the_line": min(s for lane, s in zip(run.lanes("R"), run.col("R", "speed")) if lane == "SJ_0") < 0.1,
        "goes_without_delay": r_enters < 25.0,
        "no_collision": run.metrics["collisions"] == 0,
    }
    if foe:
        facts["major_road_first"] = run.first_time("F", lambda lane: lane.startswith(":")) < r_enters
    _expect(facts, rules, ("halts_before_the_line",))


@RULES
def test_all_way_stop_serves_every_approach_in_turn(rules, tmp_path, monkeypatch):
    """All-way stop, three RL cars on each of the four approaches, the four heads arriving together: every car halts
    before its line, then they go in SUMO's order (the longest wait first; this tie: by id), opposite straight
    movements together. All twelve enter by 55 s (SUMO's own drivers: by 43.0 s), none collides or stands inside
    the junction. Before, SUMO's ``isOpen`` (which compares the waits of cars that are all waiting) never let any
    of them go, and approaching cars that were still to halt held the halted ones at their lines."""
    _cross(tmp_path, "allway_stop")
    routes = _rl() + "".join(f'<route id="{r[:2]}" edges="{r}"/>' for r in ("SJ JN", "EJ JW", "WJ JE", "NJ JS"))
    routes += "".join(f'<vehicle id="{k}{i}" type="rl" route="{k}" depart="{i}" departPos="150" departSpeed="10"/>'
                      for i in range(3) for k in ("SJ", "EJ", "WJ", "NJ"))
    run = _run(_scenario(tmp_path, routes, 60.0), 60.0, rules, monkeypatch)
    cars = sorted(run.rows)
    assert len(cars) == 12

    def halted(vid: str) -> bool:
        return min(s for lane, s in zip(run.lanes(vid), run.col(vid, "speed")) if lane == vid[:2] + "_0") < 0.1

    def stands_inside(vid: str) -> bool:
        return any(lane.startswith(":") and s < 0.1 for lane, s in zip(run.lanes(vid), run.col(vid, "speed")))

    facts = {
        "every_car_halts": all(halted(v) for v in cars),
        "all_enter_by_55_s": max(run.first_time(v, lambda lane: lane.startswith(":")) for v in cars) < 55.0,
        "no_collision": run.metrics["collisions"] == 0,
        "nobody_stands_inside": not any(stands_inside(v) for v in cars),
    }
    _expect(facts, rules, ("every_car_halts", "no_collision"))


@RULES
def test_zipper_merge_takes_turns_without_stopping(rules, tmp_path, monkeypatch):
    """Two one-lane roads merge at a zipper node into one, RL cars on both at 700 veh/h each for 60 s: SUMO's
    drivers do not stop at a zipper's line but follow whichever car reaches the merge first. Every car arrives by
    150 s, none stands before the merge, nobody collides, and no car needs the emergency brake. Before, the heads of
    both roads waited at their lines for SUMO's ``isOpen``, which each other's approach kept false."""
    _net(tmp_path, '<node id="A" x="0" y="0"/><node id="B" x="0" y="-10"/><node id="Z" x="400" y="0" type="zipper"/>'
         '<node id="C" x="900" y="0"/>',
         '<edge id="a" from="A" to="Z" speed="13.89"/><edge id="b" from="B" to="Z" speed="13.89"/>'
         '<edge id="c" from="Z" to="C" speed="13.89"/>')
    routes = _rl() + '<route id="ra" edges="a c"/><route id="rb" edges="b c"/>'
    routes += ''.join(f'<flow id="f{k}" type="rl" route="r{k}" begin="0" end="60" vehsPerHour="700" departSpeed="max"/>'
                      for k in "ab")
    run = _run(_scenario(tmp_path, routes, 150.0), 150.0, rules, monkeypatch)
    cars = sorted(run.rows)
    assert len(cars) >= 20
    before = [s for v in cars for lane, s in zip(run.lanes(v), run.col(v, "speed")) if lane in ("a_0", "b_0")]
    facts = {
        "all_arrive": all(run.metrics["vehicles"][v]["arrival"] is not None for v in cars),
        "none_stands_before_the_merge": min(before) > 1.0,
        "no_collision": run.metrics["collisions"] == 0,
        "no_emergency_brake": max(run.peak_decel(v) for v in cars) < 7.0,
    }
    _expect(facts, rules, ("no_collision", "no_emergency_brake"))


# -- speed limits ------------------------------------------------------------------------------------------------------
@RULES
def test_speed_limit_drop_is_met_by_the_zone_start_at_comfortable_deceleration(rules, tmp_path, monkeypatch):
    """Edges at 13.89 -> 8.33 -> 13.89 m/s, speedFactor 0.9 (speedDev 0): the car is at or below 0.9 x 8.33 m/s
    when it enters the zone, never decelerates harder than b_comf, and speeds up again after the zone."""
    net = _net(
        tmp_path,
        '<node id="A" x="0" y="0"/><node id="B" x="400" y="0"/><node id="C" x="600" y="0"/>'
        '<node id="D" x="1000" y="0"/>',
        '<edge id="a" from="A" to="B" speed="13.89"/><edge id="b" from="B" to="C" speed="8.33"/>'
        '<edge id="c" from="C" to="D" speed="13.89"/>',
    )
    assert _lane_length(net, "b_0") == pytest.approx(200.0)
    sf = 0.9
    routes = _rl(sf=sf) + '<route id="r" edges="a b c"/>'
    routes += '<vehicle id="E" type="rl" route="r" depart="0" departSpeed="max"/>'
    run = _run(_scenario(tmp_path, routes, 90.0), 90.0, rules, monkeypatch)
    lanes, v = run.lanes("E"), run.col("E", "speed")
    k_zone = lanes.index("b_0")
    on_c = [s for lane, s in zip(lanes, v) if lane == "c_0"]
    facts = {
        "at_the_limit_by_the_zone": v[k_zone] <= sf * 8.33 + 0.3,
        "within_the_limit_in_the_zone": max(s for lane, s in zip(lanes, v) if lane == "b_0") <= sf * 8.33 + 0.3,
        "decel_within_b_comf": run.peak_decel("E") <= B_COMF,
        "speeds_up_after": bool(on_c) and max(on_c) >= sf * 13.89 - 0.3,
    }
    _expect(facts, rules, ("at_the_limit_by_the_zone", "within_the_limit_in_the_zone"))


# -- stops -------------------------------------------------------------------------------------------------------------
@RULES
def test_bus_stop_is_served(rules, tmp_path, monkeypatch):
    """<stop busStop duration="10"/> at 300-320 m: the car comes to rest inside the stop, SUMO keeps it there 10 s
    (its stopinfo), then it drives on and arrives."""
    _net(
        tmp_path,
        '<node id="A" x="0" y="0"/><node id="B" x="500" y="0"/><node id="C" x="800" y="0"/>',
        '<edge id="a" from="A" to="B" speed="20"/><edge id="b" from="B" to="C" speed="20"/>',
    )
    routes = _rl() + '<route id="r" edges="a b"/>'
    routes += '<vehicle id="E" type="rl" route="r" depart="0" departSpeed="15">'
    routes += '<stop busStop="bs" duration="10"/></vehicle>'
    cfg = _scenario(
        tmp_path, routes, 90.0, '<busStop id="bs" lane="a_0" startPos="300" endPos="320"/>',
        '<output><stop-output value="stops.xml"/></output>',
    )  # fmt: skip
    run = _run(cfg, 90.0, rules, monkeypatch)
    stops = [s.attrib for s in ET.parse(tmp_path / "stops.xml").getroot().iter("stopinfo") if s.get("id") == "E"]
    v, pos = run.col("E", "speed"), run.col("E", "pos")
    resting = (v < 0.1) & (np.array(run.lanes("E")) == "a_0")
    facts = {
        "served_once": len(stops) == 1 and stops[0].get("busStop") == "bs",
        "at_rest_inside_the_stop": bool(stops) and 300.0 <= float(stops[0]["pos"]) <= 320.0,
        "dwells_the_duration": bool(stops) and abs(float(stops[0]["ended"]) - float(stops[0]["started"]) - 10.0) < 0.2,
        "stands_about_10_s_inside": abs(resting.sum() * DT - 10.0) <= 1.0
        and bool(np.all((pos[resting] >= 300.0) & (pos[resting] <= 320.0))),
        "decel_within_b_comf": run.peak_decel("E") <= B_COMF,
        "drives_on_and_arrives": run.metrics["vehicles"]["E"]["arrival"] is not None,
    }
    _expect(facts, rules, ("at_rest_inside_the_stop", "stands_about_10_s_inside"))


# -- lane changes ------------------------------------------------------------------------------------------------------
def _stale_leaders(monkeypatch) -> None:
    """A fault for the test to catch: every vehicle's leader and gap one step old."""
    original = Simulation.leaders
    last: dict[str, tuple[str, float]] = {}

    def stale(self, vehs, min_gaps_m, lookahead_m):
        ids, gaps = original(self, vehs, min_gaps_m, lookahead_m)
        old = [last.get(v, (i, g)) for v, i, g in zip(vehs, ids, gaps)]
        last.update({v: (i, g) for v, i, g in zip(vehs, ids, gaps)})
        return [o[0] for o in old], np.array([o[1] for o in old])

    monkeypatch.setattr(Simulation, "leaders", stale)


@pytest.mark.parametrize("variant", ["rules", "no_rules", "stale_leader"])
def test_lane_change_into_a_new_leader(variant, tmp_path, monkeypatch):
    """A lane drop: ``a`` has 2 lanes, only ``a_0`` goes on to ``b``. E on ``a_1`` must merge into a platoon at
    8 m/s on ``a_0``; SUMO's lane-change model moves it. At the very row its lane becomes ``a_0`` its leader and
    gap are the new lane's (read from the other vehicles' rows), and it does not brake beyond b_comf afterwards
    (nor before: the lane's end is seen in time). Without the rules E runs to the lane's end (SUMO's emergency
    stop); with leaders one step old the row of the change still shows the old lane's leader."""
    net = _net(
        tmp_path,
        '<node id="A" x="0" y="0"/><node id="M" x="500" y="0"/><node id="B" x="1000" y="0"/>',
        '<edge id="a" from="A" to="M" speed="20" numLanes="2"/><edge id="b" from="M" to="B" speed="20"/>',
        connections='<connection from="a" to="b" fromLane="0" toLane="0"/>',
    )
    routes = _rl(tau=0.5) + _car(' maxSpeed="8"') + '<route id="r" edges="a b"/>'
    routes += "".join(
        f'<vehicle id="P{i}" type="car" route="r" depart="0" departLane="0" departPos="{400 - 35 * i}" '
        'departSpeed="8"/>'
        for i in range(4)
    )
    routes += '<vehicle id="E" type="rl" route="r" depart="0" departLane="1" departPos="200" departSpeed="13"/>'
    if variant == "stale_leader":
        _stale_leaders(monkeypatch)
    run = _run(_scenario(tmp_path, routes, 60.0), 60.0, variant != "no_rules", monkeypatch)
    rows, lanes = run.rows["E"], run.lanes("E")
    k = next((i for i in range(1, len(rows)) if lanes[i - 1] == "a_1" and lanes[i] == "a_0"), None)
    assert k is not None, "SUMO's lane-change model did not move E"
    # distance along a_0 -> the junction -> b of every vehicle there at the row of the change
    path = ["a_0", ":M_0_0", "b_0"]
    start = dict(zip(path, np.cumsum([0.0] + [_lane_length(net, lane) for lane in path[:-1]])))
    t, pos = rows[k]["time"], float(rows[k]["pos"])
    ahead = [
        (start[r["lane"]] + float(r["pos"]), vid)
        for vid, rs in run.rows.items()
        if vid != "E"
        for r in rs
        if r["time"] == t and r["lane"] in start and start[r["lane"]] + float(r["pos"]) > pos
    ]
    lead_pos, lead = min(ahead)
    gap = float(rows[k]["gap"]) if rows[k]["gap"] else np.inf
    v = float(rows[k]["speed"])
    facts = {
        "changed_once": lanes[:k] == ["a_1"] * k and "a_1" not in lanes[k:],
        "new_leader_at_once": rows[k]["leader"] == lead and rows[k - 1]["leader"] != lead,
        "new_gap_at_once": abs(gap - (lead_pos - 5.0 - pos)) < 0.01,
        "new_gap_comfortable": gap >= 2.0 + 1.5 * v - 1.0,
        "no_braking_after": run.peak_decel("E", slice(k + 1, k + 21)) <= B_COMF,
        "decel_within_b_comf": run.peak_decel("E") <= B_COMF,
        "no_collision": run.metrics["collisions"] == 0,
    }
    if variant == "no_rules":
        _expect(facts, False, ("decel_within_b_comf",))
    elif variant == "stale_leader":
        _expect(facts, False, ("new_leader_at_once", "new_gap_at_once"))
    else:
        _expect(facts, True, ())


# -- queues beyond junctions -------------------------------------------------------------------------------------------
def _queue_beyond(folder: Path, q_pos_m: float, q_speed: float, q_end_m: float, rl_cars: dict[str, float]) -> tuple[Path, float]:
    """The priority junction of :func:`_cross` with Q (SUMO's driver, from ``q_pos_m`` on ``WJ``) stopping for 1000 s
    with its front at ``q_end_m`` on ``JE_0``, and RL cars ``{id: departPos}`` behind it: the config and the
    length of ``WJ_0``, whose end is the stop line."""
    net = _cross(folder, "priority", major_priority=3)
    routes = _rl() + _car() + '<route id="r" edges="WJ JE"/>'
    routes += f'<vehicle id="Q" type="car" route="r" depart="0" departPos="{q_pos_m:g}" departSpeed="{q_speed:g}">'
    routes += f'<stop lane="JE_0" endPos="{q_end_m:g}" duration="1000"/></vehicle>'
    for vid, at in rl_cars.items():
        routes += f'<vehicle id="{vid}" type="rl" route="r" depart="0" departPos="{at:g}" departSpeed="13.89"/>'
    return _scenario(folder, routes, 60.0), _lane_length(net, "WJ_0")


def _waits_before_the_junction(run: Run, line_m: float, vid: str = "R") -> dict[str, bool]:
    """The facts of a car kept before the junction: it never stands inside it, and ends standing at its line."""
    lanes, v, pos = run.lanes(vid), run.col(vid, "speed"), run.col(vid, "pos")
    return {
        "never_stands_inside": not any(lane.startswith(":") and s < 0.1 for lane, s in zip(lanes, v)),
        "waits_at_the_line": lanes[-1] == "WJ_0" and line_m - 5.0 < pos[-1] <= line_m and v[-1] < 0.1,
    }


@RULES
def test_standing_queue_beyond_the_junction_keeps_the_car_before_it(rules, tmp_path, monkeypatch):
    """Q (SUMO's driver) stops for 1000 s right after the junction, its back 1 m into ``JE``: no room for R beyond
    the junction. R, on the priority road, waits before the stop line and never stands inside the junction."""
    cfg, length = _queue_beyond(tmp_path, 200.0, 10.0, 6.0, {"R": 10.0})
    run = _run(cfg, 60.0, rules, monkeypatch)
    assert run.lanes("Q")[-1] == "JE_0" and float(run.rows["Q"][-1]["speed"]) == 0.0
    facts = {
        **_waits_before_the_junction(run, length),
        "no_junction_standing": run.metrics["max_junction_standing_s"] == 0.0,
        "no_collision": run.metrics["collisions"] == 0,
    }
    _expect(facts, rules, ("never_stands_inside", "waits_at_the_line"))


@pytest.mark.parametrize("counted", [True, False], ids=["room_counted", "leader_speed_only"])
def test_a_moving_leader_that_fills_the_room_beyond_the_junction_keeps_the_car_before_it(counted, tmp_path, monkeypatch):
    """Q (SUMO's driver) stands 9 m beyond the junction (its back): room for one car. L, R's leader, is still
    moving when R must decide, so the leader alone says go; counting the room as SUMO does (Q stands, L ahead
    will queue behind it) R waits before the stop line, braking comfortably, instead of standing inside the
    junction behind L."""
    if not counted:
        monkeypatch.setattr(Lookahead, "_room_beyond", lambda self, *a: None)
    cfg, length = _queue_beyond(tmp_path, 250.0, 5.0, 14.0, {"L": 60.0, "R": 25.0})
    run = _simulate(cfg, 60.0, tmp_path / "out")
    monkeypatch.undo()
    assert run.lanes("L")[-1] == "JE_0" and float(run.rows["L"][-1]["speed"]) < 0.1  # L fills the room
    facts = {
        **_waits_before_the_junction(run, length),
        "no_crossing_standing": run.metrics["max_crossing_standing_s"] == 0.0,
        "comfortable": run.peak_decel("R") <= B_COMF,
        "no_collision": run.metrics["collisions"] == 0,
    }
    _expect(facts, counted, ("never_stands_inside", "waits_at_the_line", "no_crossing_standing"))


class _BesideSim:
    """Just what ``Lookahead._crossing_foes`` asks of SUMO for a car about to enter a junction on green: its
    movement crosses ``:J_4_0`` 2.5 m in; on ``:J_4_1`` beside it, B (5 m) has just entered at 8.85 m/s."""

    def lane_vehicles(self, lane):
        return ("B",) if lane == ":J_4_1" else ()

    def positions_and_speeds(self, vehs):
        return [(w, 0.0, 8.85) for w in vehs]

    def length_m(self, veh):
        return 5.0


@pytest.mark.parametrize("b_is_rl", [True, False], ids=["rl_car_beside", "sumo_car_beside"])
def test_a_car_beside_a_crossing_lane_counts_only_if_it_may_change_onto_it(b_is_rl):
    """A car on the lane beside a crossing's foe lane inside the junction counts as on it, because SUMO's
    lane-change model may move it over (on the arterial an RL car starting on green braked at -9 m/s^2 for one):
    not an RL car, which changes no lane inside a junction."""
    from sumo_rlcf.sumo.lookahead import Driver

    look = Lookahead(_BesideSim(), DT)
    movement = (10.0, [(":J_4_0", 2.5, 2.5, 2.0, (":J_4_1",), False, ("EJ_0", 1))])
    look._movements[(":J_3_0", False)] = look._movements[(":J_3_0", True)] = movement
    d = Driver(5.0, 2.0, 1.0, 2.0, 2.0, 15.0, 1.0, ("EJ", "JN"), False)
    d.origin = "EJ_0"
    if b_is_rl:
        look.add("B", Driver(5.0, 2.0, 1.0, 2.0, 2.0, 15.0, 1.0, ("EJ", "JW"), False))
    got = look._crossing_foes(d, ":J_3_0", "G", 0.94, 2.57)
    assert got == ([] if b_is_rl else [(pytest.approx(0.94), 0.0)])



@RULES
@pytest.mark.parametrize("lag_m, yields", [(2.0, "X"), (6.0, "G")])
def test_two_crossing_greens_let_the_first_go(rules, lag_m, yields, tmp_path, monkeypatch):
    """A faulty program shows green to both crossing roads at once (SUMO's example ``fkk_in`` has one), so SUMO's
    right of way settles nothing. X (west to east) and G (south to north), both at 13.89 m/s, G ``lag_m`` behind
    X on its road, would meet in the crossing; G's crossing lies nearer its line than X's does, so with a lag of
    2 m G gets there first and X waits, with 6 m X gets there first and G waits: each comfortably, then it goes.
    Without the rules (and before the rule, with them) they collide."""
    _signalled_cross(tmp_path, ("SJ", "WJ"))
    routes = _rl() + '<route id="minor" edges="SJ JN"/><route id="major" edges="WJ JE"/>'
    routes += '<vehicle id="X" type="rl" route="major" depart="0" departPos="100" departSpeed="13.89"/>'
    routes += f'<vehicle id="G" type="rl" route="minor" depart="0" departPos="{100 - lag_m:g}" departSpeed="13.89"/>'
    run = _run(_scenario(tmp_path, routes, 40.0), 40.0, rules, monkeypatch)
    goes = "G" if yields == "X" else "X"
    facts = {
        "no_collision": run.metrics["collisions"] == 0,
        "both_cross": "JE_0" in run.lanes("X") and "JN_0" in run.lanes("G"),
        "the_first_keeps_its_speed": run.peak_decel(goes) < 0.5,
        "the_second_waits_comfortably": 0.5 < run.peak_decel(yields) <= B_COMF,
    }
    _expect(facts, rules, ("no_collision",))


class _KeepSim:
    """Just what ``Controller._keep_standing_leaders`` asks of SUMO: the speeds of vehicles still present."""

    def __init__(self, speeds: dict[str, float]):
        self.speeds = speeds

    def speed_if_present_mps(self, veh):
        return self.speeds.get(veh)


@pytest.mark.parametrize(
    "lane, leader_speed, kept",
    [(":J_0_0", 0.0, True), (":J_0_0", 3.0, False), (":J_0_0", None, False), ("in_0", 0.0, False)],
    ids=["standing_in_junction", "moving_away", "left_the_network", "not_in_a_junction"],
)
def test_a_vehicle_in_a_junction_keeps_a_standing_leader_sumo_drops(lane, leader_speed, kept):
    """E, in a junction 1.7 m behind L, sees SUMO name M, 6.8 m ahead, the next step (as ``getLeader`` did in
    SUMO's example A10KW, just before E drove into L's back): L stays E's leader, 1.7 m less E's travel, while it
    stands; not once it moves or has left, nor outside a junction."""
    speeds = {"M": 0.0} if leader_speed is None else {"L": leader_speed, "M": 0.0}
    inside = {"E"} if lane.startswith(":") else set()  # the look-ahead's vehicles on internal lanes at their last scan
    ctl = SimpleNamespace(_kept={}, dt=DT, _index={"E": 0}, look=SimpleNamespace(inside=inside), sim=_KeepSim(speeds))
    v = np.array([0.6])
    leaders, gap = ["L"], np.array([1.7])
    Controller._keep_standing_leaders(ctl, leaders, gap, v)
    leaders, gap = ["M"], np.array([6.8])
    Controller._keep_standing_leaders(ctl, leaders, gap, v)
    if kept:
        assert leaders == ["L"] and gap[0] == pytest.approx(1.7 - 0.06)
    else:
        assert leaders == ["M"] and gap[0] == 6.8



@RULES
def test_a_sumo_car_crossing_in_front_too_late_is_braked_for(rules, tmp_path, monkeypatch):
    """S, a SUMO-driven car that ignores the right of way (``jmIgnoreFoeProb`` 1), crawls from the minor road of
    a priority junction into the crossing when E, an RL car on the major road at 13.89 m/s, is too close to stop
    for it at 4.5 m/s^2 but not at 7: E brakes hard short of the crossing instead of going on into S (a SUMO car
    misjudging an RL car's arrival hit one so in the signalised grid at 50 % RL). Without the rules, and with them
    before this one, they collide."""
    _cross(tmp_path, "priority", major_priority=3)
    rude = '<vType id="rude" length="5" minGap="2.5" accel="1" speedDev="0" jmIgnoreFoeProb="1" jmIgnoreFoeSpeed="100"/>'
    routes = _rl() + rude + '<route id="minor" edges="SJ JN"/><route id="major" edges="WJ JE"/>'
    routes += '<vehicle id="S" type="rude" route="minor" depart="0" departPos="270" departSpeed="2"/>'
    routes += '<vehicle id="E" type="rl" route="major" depart="0" departPos="206" departSpeed="13.89"/>'
    run = _run(_scenario(tmp_path, routes, 40.0), 40.0, rules, monkeypatch)
    facts = {
        "no_collision": run.metrics["collisions"] == 0,
        "both_cross": "JE_0" in run.lanes("E") and "JN_0" in run.lanes("S"),
        "e_brakes_hard_not_beyond_the_brake": 4.5 < run.peak_decel("E") <= 9.0 + 1e-6,
    }
    _expect(facts, rules, ("no_collision",))


def _permissive_cross(folder: Path, red_s: float) -> None:
    """The four-arm junction of :func:`_cross` under a signal: ``red_s`` s of red everywhere, then green for the
    north-south road, its left turns permissive (``g``: they yield to the oncoming traffic), the others red."""
    net = _cross(folder, "traffic_light", major_priority=3)
    cons = [c for c in ET.parse(net).getroot().iter("connection") if c.get("tl") == "J"]
    state = ["r"] * (1 + max(int(c.get("linkIndex")) for c in cons))
    for c in cons:
        if c.get("from") in ("NJ", "SJ"):
            state[int(c.get("linkIndex"))] = "g" if c.get("dir") == "l" else "G"
    phases = f'<phase duration="{red_s:g}" state="{"r" * len(state)}"/><phase duration="200" state="{"".join(state)}"/>'
    _cross(folder, "traffic_light", 3, tll=f'<tlLogic id="J" type="static" programID="0" offset="0">{phases}</tlLogic>')


def _standing_at_red(folder: Path, cars: dict[str, str]) -> str:
    """Routes of RL cars (id -> edges) standing 30 m before the lines of :func:`_permissive_cross`, 12 s of red."""
    _permissive_cross(folder, red_s=12.0)
    length = _lane_length(folder / "net.net.xml", "NJ_0")
    routes = _rl()
    for vid, edges in cars.items():
        routes += f'<route id="r{vid}" edges="{edges}"/>'
        routes += f'<vehicle id="{vid}" type="rl" route="r{vid}" depart="0" departPos="{length - 30:g}" departSpeed="0"/>'
    return routes


@RULES
def test_a_permissive_left_turn_lets_the_released_oncoming_queue_go_first(rules, tmp_path, monkeypatch):
    """L (turning left from the north arm) and O (straight on from the south arm) stand at their lines at red; the
    green releases both, L's turn permissive. O sets off as L does, so L waits for it without starting first and
    stopping again within a step or two (in the signalised grid, 29 of the 32 emergency brakes at 100 % RL were
    such starts: the oncoming car, standing, was no foe until it moved). Without the rules L does not wait."""
    routes = _standing_at_red(tmp_path, {"L": "NJ JE", "O": "SJ JN"})
    run = _run(_scenario(tmp_path, routes, 60.0), 60.0, rules, monkeypatch)
    t_l = run.first_time("L", lambda lane: lane == "JE_0")
    t_o = run.first_time("O", lambda lane: lane == "JN_0")
    green = run.col("L", "time") >= 12.0
    facts = {
        "no_collision": run.metrics["collisions"] == 0,
        "both_cross": np.isfinite(t_l) and np.isfinite(t_o),
        "oncoming_first": t_o < t_l,
        "l_waits_comfortably": run.peak_decel("L", green) <= B_COMF,
    }
    _expect(facts, rules, ("oncoming_first",))


def test_opposing_left_turners_released_together_do_not_wait_for_each_other(tmp_path, monkeypatch):
    """L and M stand at the heads of the two opposing arms at red, both to turn left on the permissive green that
    follows. Each arm's straight-on link crosses the other's turn, but neither head takes it: they do not wait for
    each other (counting every car at a green head as setting off on every link of its lane, they did, and the
    signalised grid gridlocked: 97 teleports)."""
    routes = _standing_at_red(tmp_path, {"L": "NJ JE", "M": "SJ JW"})
    run = _run(_scenario(tmp_path, routes, 50.0), 50.0, True, monkeypatch)
    assert run.metrics["collisions"] == 0
    assert run.first_time("L", lambda lane: lane == "JE_0") < 30.0
    assert run.first_time("M", lambda lane: lane == "JW_0") < 30.0
