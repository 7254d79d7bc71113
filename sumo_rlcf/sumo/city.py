"""Generators of the city scenarios 8-11: networks with junctions, lights, speed limits, bus stops and ramps.

``python -m sumo_rlcf.scenarios city [NAME ...]`` (and the default
``python -m sumo_rlcf.scenarios``) writes each into ``scenarios/NAME/``:

==================  ==========================================================================
``8_signal_grid``    4x4 signalised grid, 200 m blocks, 2 lanes, 50 km/h; fixed-time lights on
                     one checkerboard colour, actuated on the other; ~1150 trips between the 16
                     fringe roads (turning traffic), 15 min
``9_unsignalised``   a major road (300 veh/h each way) with three priority junctions where the
                     minor roads yield, and a 30 km/h residential quarter of five
                     right-before-left junctions and an all-way stop, 10 min
``10_arterial``      2.2 km two-lane arterial, 50 -> 30 -> 50 km/h, one signalised crossing,
                     a bus line with six bus stops (``stops.add.xml``) and passenger cars, 10 min
``11_motorway``      3.3 km of 3-lane 120 km/h motorway, two on-ramps with 250 m acceleration
                     lanes and an off-ramp, 3600 veh/h downstream, 10 min
==================  ==========================================================================

Each network is written as plain XML (``NAME.nod.xml``, ``NAME.edg.xml``,
``NAME.con.xml``) and built by SUMO's netconvert (from the ``eclipse-sumo``
pip package) into ``NAME.net.xml`` in the scenario's folder, with
junction-internal lanes (vehicles cross junctions on real lanes, so
junction collisions can be checked). netconvert's header comment loses its
date, so the same generator and SUMO version write the same bytes.

Demand is drawn here, with a fixed seed: Poisson arrivals per
origin-destination pair, written as ``<trip from= to=>`` elements that
SUMO routes at departure (shortest travel time), sorted by departure. The
same trips therefore depart in an RL run and its ``--compare-idm`` run.
Demand stops three minutes before the end (``9_unsignalised``, with short
routes: two), so that most vehicles arrive and travel times compare over the
same vehicles.

The passenger vType ``car`` is RL-driven (``rlcf.policy="default"``); its own
SUMO model is the IDM with the model's Table 3 parameters and maxSpeed =
v_des, the same driver as the ``--compare-idm`` stand-in, so that
``--rl-share`` from 0 to 100 % varies only the share of RL drivers. The city
limits (50 and 30 km/h) are below that v_des of 15 m/s and cap everyone's
speed; on the motorway the shipped model's 15 m/s (54 km/h), not the 120 km/h
limit, is the desired speed, for the RL drivers and their IDM stand-ins alike. Buses (vClass bus) keep SUMO's
own driver. Configs keep SUMO's default time-to-teleport (300 s, written
out) so that a gridlock shows as teleports instead of a frozen run, and set
``collision.check-junctions``.
"""

from __future__ import annotations

import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from sumo_rlcf.sumo.adapter import SumoError, sumo_binary
from sumo_rlcf.sumo.generate import P, _rl_vtype, sumocfg

KMH = 1 / 3.6
V50 = round(50 * KMH, 2)
V30 = round(30 * KMH, 2)
NETCONVERT_OPTIONS = [
    "--no-turnarounds",
    "true",
    "--offset.disable-normalization",
    "true",
    # 4 s yellow at 50 km/h: a car that cannot stop with the model's b_comf = 2 m/s^2 (48 m from 13.9 m/s)
    # is past the line before red (55 m in 4 s); netconvert's own 3 s assumes 3 m/s^2
    "--tls.yellow.time",
    "4",
]
CAR = "car"
BUS_VTYPE = (
    '    <vType id="bus" vClass="bus" length="12" minGap="2.5" maxSpeed="20" accel="1.2" decel="2" '
    'carFollowModel="IDM" tau="1.5" delta="4" speedDev="0" color="0.9,0.7,0.1"/>\n'
)
"""Buses: SUMO's IDM with bus-like parameters, never RL-driven (no ``rlcf.policy``)."""


def _doc(root: str, items: list[str]) -> str:
    return f"<{root}>\n" + "".join(f"    {x}\n" for x in items) + f"</{root}>\n"


def _node(nid: str, x: float, y: float, kind: str = "priority", tl_type: str | None = None) -> str:
    tl = f' tlType="{tl_type}"' if tl_type else ""
    return f'<node id="{nid}" x="{x:g}" y="{y:g}" type="{kind}"{tl}/>'


def _edge(frm: str, to: str, lanes: int, speed: float, priority: int = 1, eid: str | None = None) -> str:
    return (
        f'<edge id="{eid or frm + to}" from="{frm}" to="{to}" numLanes="{lanes}" speed="{speed:g}" '
        f'priority="{priority}"/>'
    )


def build_network(name: str, nodes: list[str], edges: list[str], connections: list[str] = ()) -> dict[str, str]:
    """The plain-XML sources and the netconvert-built ``NAME.net.xml`` (header without its date)."""
    files = {f"{name}.nod.xml": _doc("nodes", nodes), f"{name}.edg.xml": _doc("edges", edges)}
    if connections:
        files[f"{name}.con.xml"] = _doc("connections", list(connections))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for fname, text in files.items():
            (folder / fname).write_text(text)
        cmd = [sumo_binary("netconvert"), "--node-files", f"{name}.nod.xml", "--edge-files", f"{name}.edg.xml"]
        if connections:
            cmd += ["--connection-files", f"{name}.con.xml"]
        cmd += [*NETCONVERT_OPTIONS, "--output-file", f"{name}.net.xml"]
        res = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, check=False)
        if res.returncode != 0:
            raise SumoError(f"netconvert failed for {name}: {res.stderr.strip() or res.stdout.strip()}")
        net = (folder / f"{name}.net.xml").read_text()
    files[f"{name}.net.xml"] = re.sub(r"<!-- generated on \S+ by", "<!-- generated by", net, count=1)
    return files


def poisson_trips(
    od: list[tuple[str, str, float]], end_s: float, seed: int, prefix: str = "", vtype: str = CAR
) -> list[str]:
    """``<trip>`` lines: Poisson arrivals at ``veh/h`` for each ``(from edge, to edge, veh/h)``, sorted by departure."""
    rng = np.random.default_rng(seed)
    trips = []
    for k, (frm, to, q) in enumerate(od):
        n = rng.poisson(q * end_s / 3600.0)
        for t in np.sort(rng.uniform(0.0, end_s, n)):
            trips.append((round(float(t), 1), k, frm, to))
    trips.sort()
    return [
        f'    <trip id="{prefix}{i:04d}" type="{vtype}" depart="{t:.1f}" from="{frm}" to="{to}" '
        'departLane="best" departSpeed="max"/>\n'
        for i, (t, _, frm, to) in enumerate(trips)
    ]


def routes(trips: list[str], extra_vtypes: str = "", extra: str = "") -> str:
    return "<routes>\n" + _rl_vtype(CAR, max_speed=P.v_des) + extra_vtypes + extra + "".join(trips) + "</routes>\n"


def loops(items: list[tuple[str, float]]) -> str:
    """Induction loops ``(lane, pos)`` (negative pos: from the lane's end), named after their lane."""
    return _doc(
        "additional",
        [f'<inductionLoop id="{lane}" lane="{lane}" pos="{pos:g}" period="60" file="NUL"/>' for lane, pos in items],
    )


def city_sumocfg(net: str, route_files: list[str], additional: list[str], end_s: float, signals: bool = False) -> str:
    """The config; ``signals``: SUMO's drivers stop at yellow only where they can with 2 m/s^2 (the model's b_comf;
    SUMO's own threshold is 3 m/s^2, which made the IDM brake at 9 m/s^2 for a yellow light 28 m ahead at 50 km/h)."""
    options = ['<time-to-teleport value="300"/>', '<collision.check-junctions value="true"/>']
    if signals:
        options.append(f'<tls.yellow.min-decel value="{P.b_comf:g}"/>')
    return sumocfg(net, route_files, end_s, additional, teleport=True, net_path=f"{net}.net.xml", processing=options)


# -- (a) signalised grid -------------------------------------------------------------------------------------------
GRID_N = 4
GRID_BLOCK_M = 200.0
GRID_DEMAND_VEH_H = 5750.0
"""All 240 origin-destination pairs together: ~1150 trips in the 12 minutes of demand."""


def signal_grid(
    n: int = GRID_N, block_m: float = GRID_BLOCK_M, demand_veh_h: float = GRID_DEMAND_VEH_H, end_s: float = 900.0
) -> dict[str, str]:
    """Scenario 8: an ``n`` x ``n`` grid of signalised junctions (columns A.., rows 0..), 2 lanes each way, 50 km/h,
    a 200 m road to a fringe node beyond every boundary junction (``W0``, ``E0``, ``SA``, ``NA``, ...).
    Junctions with an even column + row index run netconvert's fixed-time program, the others an actuated one
    (SUMO places the actuated programs' detectors itself). Trips from every fringe road to every other one; a
    destination on the opposite side weighs 1, on an adjacent side 0.7 (one turn at least), on the same side 0.3."""
    cols = [chr(ord("A") + i) for i in range(n)]
    nodes, edges = [], []
    for i, c in enumerate(cols):
        for j in range(n):
            tl = "static" if (i + j) % 2 == 0 else "actuated"
            nodes.append(_node(f"{c}{j}", i * block_m, j * block_m, "traffic_light", tl))
    fringe = []  # (fringe node, junction, side)
    for j in range(n):
        fringe += [(f"W{j}", f"A{j}", "W", -block_m, j * block_m)]
        fringe += [(f"E{j}", f"{cols[-1]}{j}", "E", n * block_m, j * block_m)]
    for i, c in enumerate(cols):
        fringe += [(f"S{c}", f"{c}0", "S", i * block_m, -block_m)]
        fringe += [(f"N{c}", f"{c}{n - 1}", "N", i * block_m, n * block_m)]
    for f, _, _, x, y in fringe:
        nodes.append(_node(f, x, y))
    for i, c in enumerate(cols):
        for j in range(n):
            if i + 1 < n:
                edges += [_edge(f"{c}{j}", f"{cols[i + 1]}{j}", 2, V50), _edge(f"{cols[i + 1]}{j}", f"{c}{j}", 2, V50)]
            if j + 1 < n:
                edges += [_edge(f"{c}{j}", f"{c}{j + 1}", 2, V50), _edge(f"{c}{j + 1}", f"{c}{j}", 2, V50)]
    for f, jn, _, _, _ in fringe:
        edges += [_edge(f, jn, 2, V50), _edge(jn, f, 2, V50)]
    opposite = {"W": "E", "E": "W", "S": "N", "N": "S"}
    od = []
    for f, jn, side, _, _ in fringe:
        for g, jn2, side2, _, _ in fringe:
            if g == f:
                continue
            w = 1.0 if side2 == opposite[side] else 0.3 if side2 == side else 0.7
            od.append((f + jn, jn2 + g, w))
    total = sum(w for *_, w in od)
    od = [(a, b, demand_veh_h * w / total) for a, b, w in od]
    files = build_network("grid", nodes, edges)
    files["grid.rou.xml"] = routes(poisson_trips(od, end_s - 180.0, seed=8))
    # both lanes of every approach to B1 (fixed-time) and C1 (actuated), 30 m before the stop line
    approaches = ["A1B1", "C1B1", "B0B1", "B2B1", "B1C1", "D1C1", "C0C1", "C2C1"]
    files["detectors.add.xml"] = loops([(f"{e}_{k}", -30.0) for e in approaches for k in range(2)])
    files["grid.sumocfg"] = city_sumocfg("grid", ["grid.rou.xml"], ["detectors.add.xml"], end_s, signals=True)
    return files


# -- (b) unsignalised: priority and right-before-left ---------------------------------------------------------------
def unsignalised(end_s: float = 600.0, major_veh_h: float = 300.0, minor_scale: float = 1.0) -> dict[str, str]:
    """Scenario 9: a major road ``W``-``E`` (1 lane each way, 50 km/h, priority 3) through three priority junctions
    ``P0``-``P2``; minor roads (30 km/h, priority 1) cross it from the south fringe ``S0``-``S2`` into a residential
    quarter of right-before-left junctions (``Q01``-``Q21`` at y = 200 m, T-junctions at its sides, and
    ``Q02``-``Q22`` at y = 400 m, with fringe roads ``W2``, ``E2``; ``Q12`` in its middle an all-way stop) and on to
    the north fringe ``N0``-``N2``.
    300 veh/h each way on the major road; crossing and turning minor-road traffic must find gaps in both of its
    directions (SUMO's drivers wait 10-15 s on average there, up to ~3 minutes behind a left turner in a burst
    of major-road traffic: at 350 veh/h and more some waited past the 300 s time-to-teleport), and the
    residential traffic yields to the right, or halts and goes in turn at ``Q12``."""
    xs = [0.0, 250.0, 500.0]
    nodes = [_node("W", -300, 0), _node("E", 800, 0), _node("W2", -250, 400), _node("E2", 750, 400)]
    edges = []
    for a, b, v, prio in [("W", "P0", V50, 3), ("P2", "E", V50, 3), ("W2", "Q02", V30, 1), ("Q22", "E2", V30, 1)]:
        edges += [_edge(a, b, 1, v, prio), _edge(b, a, 1, v, prio)]
    for c, x in enumerate(xs):
        nodes += [_node(f"P{c}", x, 0), _node(f"S{c}", x, -250), _node(f"N{c}", x, 600)]
        nodes += [_node(f"Q{c}1", x, 200, "right_before_left"),
                  _node(f"Q{c}2", x, 400, "allway_stop" if c == 1 else "right_before_left")]
        chain = [f"S{c}", f"P{c}", f"Q{c}1", f"Q{c}2", f"N{c}"]
        for a, b in zip(chain, chain[1:]):
            edges += [_edge(a, b, 1, V30), _edge(b, a, 1, V30)]
        if c + 1 < len(xs):
            edges += [_edge(f"P{c}", f"P{c + 1}", 1, V50, 3), _edge(f"P{c + 1}", f"P{c}", 1, V50, 3)]
            for r in (1, 2):
                edges += [_edge(f"Q{c}{r}", f"Q{c + 1}{r}", 1, V30), _edge(f"Q{c + 1}{r}", f"Q{c}{r}", 1, V30)]
    od = [("WP0", "P2E", major_veh_h), ("EP2", "P0W", major_veh_h)]
    for c in range(3):  # straight across the major road
        od += [(f"S{c}P{c}", f"Q{c}2N{c}", 50.0), (f"N{c}Q{c}2", f"P{c}S{c}", 50.0)]
    od += [("S0P0", "P2E", 40.0), ("N2Q22", "P0W", 40.0)]  # onto the major road: right turns
    od += [("S2P2", "P0W", 25.0), ("N0Q02", "P2E", 25.0)]  # left turns, yielding to both directions
    od += [("WP0", "P1S1", 30.0), ("EP2", "Q12N1", 30.0)]  # off it: right turns only (a left one would block it)
    od += [("W2Q02", "Q22E2", 60.0), ("E2Q22", "Q02W2", 60.0), ("W2Q02", "Q12N1", 30.0), ("E2Q22", "Q12N1", 30.0)]
    od = od[:2] + [(a, b, q * minor_scale) for a, b, q in od[2:]]
    files = build_network("unsignalised", nodes, edges)
    files["unsignalised.rou.xml"] = routes(poisson_trips(od, end_s - 120.0, seed=9))
    # the minor approaches to the priority junctions (where they wait), the major road, a residential road
    items = [(f"S{c}P{c}_0", -20.0) for c in range(3)] + [(f"Q{c}1P{c}_0", -20.0) for c in range(3)]
    items += [("P0P1_0", -50.0), ("P2P1_0", -50.0), ("Q02Q12_0", -20.0), ("Q22Q12_0", -20.0)]
    files["detectors.add.xml"] = loops(items)
    files["unsignalised.sumocfg"] = city_sumocfg(
        "unsignalised", ["unsignalised.rou.xml"], ["detectors.add.xml"], end_s
    )
    return files


# -- (c) arterial with speed-limit changes and a bus line -----------------------------------------------------------
BUS_STOPS = {
    # id: (lane, start, end) on the right lane; eastbound first, in route order
    "stop_WA": ("WA_0", 300.0, 330.0),
    "stop_AB": ("AB_0", 180.0, 210.0),
    "stop_JE": ("JE_0", 250.0, 280.0),
    "stop_EJ": ("EJ_0", 250.0, 280.0),
    "stop_BA": ("BA_0", 180.0, 210.0),
    "stop_AW": ("AW_0", 250.0, 280.0),
}


def arterial(end_s: float = 600.0, bus_period_s: float = 150.0, dwell_s: float = 20.0) -> dict[str, str]:
    """Scenario 10: a two-lane-each-way arterial ``W``-``A``-``B``-``J``-``E`` (2.2 km): 50 km/h for 600 m, a 30 km/h
    zone ``A``-``B`` of 400 m, 50 km/h again through the signalised crossing ``J`` (fixed-time) with a one-lane
    cross street ``N``-``S``. Bus line 1 both ways every 150 s, 20 s at each of its three stops per direction
    (on the right lane: cars behind change lanes or wait); cars 600 veh/h each way along the arterial,
    150 veh/h each way on the cross street and turning flows between them."""
    nodes = [_node("W", 0, 0), _node("A", 600, 0), _node("B", 1000, 0), _node("E", 2200, 0)]
    nodes += [_node("J", 1500, 0, "traffic_light", "static"), _node("N", 1500, 300), _node("S", 1500, -300)]
    edges = []
    for a, b, v in [("W", "A", V50), ("A", "B", V30), ("B", "J", V50), ("J", "E", V50)]:
        edges += [_edge(a, b, 2, v, 3), _edge(b, a, 2, v, 3)]
    for a in ("N", "S"):
        edges += [_edge(a, "J", 1, V50), _edge("J", a, 1, V50)]
    od = [("WA", "JE", 600.0), ("EJ", "AW", 600.0), ("NJ", "JS", 150.0), ("SJ", "JN", 150.0)]
    od += [("WA", "JN", 60.0), ("WA", "JS", 60.0), ("EJ", "JN", 60.0), ("EJ", "JS", 60.0)]
    od += [("NJ", "AW", 50.0), ("NJ", "JE", 50.0), ("SJ", "AW", 50.0), ("SJ", "JE", 50.0)]
    files = build_network("arterial", nodes, edges)
    east = ["stop_WA", "stop_AB", "stop_JE"]
    west = ["stop_EJ", "stop_BA", "stop_AW"]
    bus = [
        '    <route id="line1_east" edges="WA AB BJ JE"/>\n',
        '    <route id="line1_west" edges="EJ JB BA AW"/>\n',
    ]
    for direction, stops, begin in (("east", east, 0.0), ("west", west, bus_period_s / 2)):
        bus.append(
            f'    <flow id="bus_{direction}" type="bus" route="line1_{direction}" line="1" begin="{begin:g}" '
            f'end="{end_s - 180:g}" period="{bus_period_s:g}" departLane="0" departSpeed="max">\n'
        )
        bus += [f'        <stop busStop="{s}" duration="{dwell_s:g}"/>\n' for s in stops]
        bus.append("    </flow>\n")
    files["arterial.rou.xml"] = routes(poisson_trips(od, end_s - 180.0, seed=10), BUS_VTYPE, "".join(bus))
    files["stops.add.xml"] = _doc(
        "additional",
        [
            f'<busStop id="{s}" lane="{lane}" startPos="{a:g}" endPos="{b:g}" lines="1"/>'
            for s, (lane, a, b) in BUS_STOPS.items()
        ],
    )
    # both lanes: before the 30 zone, in it, approaching the light, after it (eastbound and westbound)
    items = []
    for e, pos in [("WA", 450.0), ("AB", 300.0), ("BJ", -30.0), ("JE", 100.0), ("EJ", -30.0), ("BA", 300.0)]:
        items += [(f"{e}_0", pos), (f"{e}_1", pos)]
    files["detectors.add.xml"] = loops(items)
    files["arterial.sumocfg"] = city_sumocfg(
        "arterial", ["arterial.rou.xml"], ["stops.add.xml", "detectors.add.xml"], end_s, signals=True
    )
    return files


# -- (d) motorway with ramps ----------------------------------------------------------------------------------------
def motorway(end_s: float = 600.0, demand_s: float = 420.0) -> dict[str, str]:
    """Scenario 11: 3.3 km of 3-lane motorway at 120 km/h. On-ramp ``on1`` (80 km/h) joins a 250 m acceleration
    lane (``acc1`` lane 0, which ends: ramp vehicles must merge), the off-ramp ``off`` leaves from the right lane
    at the end of ``mid``, 700 m later; on-ramp ``on2`` joins ``acc2`` 600 m after it, likewise. 3000 veh/h
    upstream (400 of them leave at the off-ramp), 600 and 500 veh/h on the ramps: 3600 veh/h downstream."""
    v120, v80 = round(120 * KMH, 2), round(80 * KMH, 2)
    nodes = [_node("in", 0, 0), _node("m1", 800, 0), _node("m1e", 1050, 0), _node("dv", 1750, 0)]
    nodes += [_node("m2", 2350, 0), _node("m2e", 2600, 0), _node("out", 3300, 0)]
    nodes += [_node("r1", 500, -200), _node("x", 2000, -200), _node("r2", 2100, -200)]
    edges = [
        _edge("in", "m1", 3, v120, 3, "up"),
        _edge("m1", "m1e", 4, v120, 3, "acc1"),
        _edge("m1e", "dv", 3, v120, 3, "mid"),
        _edge("dv", "m2", 3, v120, 3, "mid2"),
        _edge("m2", "m2e", 4, v120, 3, "acc2"),
        _edge("m2e", "out", 3, v120, 3, "down"),
        _edge("r1", "m1", 1, v80, 1, "on1"),
        _edge("dv", "x", 1, v80, 1, "off"),
        _edge("r2", "m2", 1, v80, 1, "on2"),
    ]

    def con(a: str, b: str, la: int, lb: int) -> str:
        return f'<connection from="{a}" to="{b}" fromLane="{la}" toLane="{lb}"/>'

    cons = [con("on1", "acc1", 0, 0), con("on2", "acc2", 0, 0), con("mid", "off", 0, 0)]
    for k in range(3):
        cons += [con("up", "acc1", k, k + 1), con("acc1", "mid", k + 1, k), con("mid", "mid2", k, k)]
        cons += [con("mid2", "acc2", k, k + 1), con("acc2", "down", k + 1, k)]
    od = [("up", "down", 2600.0), ("up", "off", 400.0), ("on1", "down", 500.0), ("on1", "off", 100.0)]
    od += [("on2", "down", 500.0)]
    files = build_network("motorway", nodes, edges, cons)
    files["motorway.rou.xml"] = routes(poisson_trips(od, demand_s, seed=11))
    items = [(f"{e}_{k}", pos) for e, pos in [("up", 500.0), ("mid", 400.0), ("down", 400.0)] for k in range(3)]
    items += [("acc1_0", 200.0), ("acc2_0", 200.0), ("on1_0", -50.0), ("off_0", 100.0), ("on2_0", -50.0)]
    files["detectors.add.xml"] = loops(items)
    files["motorway.sumocfg"] = city_sumocfg("motorway", ["motorway.rou.xml"], ["detectors.add.xml"], end_s)
    return files


CITY = {
    "8_signal_grid": signal_grid,
    "9_unsignalised": unsignalised,
    "10_arterial": arterial,
    "11_motorway": motorway,
}
"""Scenario folder -> generator of its files."""

__all__ = ["CITY", "arterial", "build_network", "motorway", "poisson_trips", "signal_grid", "unsignalised"]
