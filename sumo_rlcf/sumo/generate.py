"""Writers of the SUMO scenario files in ``scenarios/`` (one folder per scenario): route files, configs, the
section 5.1 leader profile, scenario 3's measured leader; the files are plain SUMO XML, committed.

The controlled vTypes carry ``rlcf.policy`` and, for SUMO's own use (insertion checks, lane changes,
``--compare-idm``'s defaults), an IDM with the model's Table 3 parameters; their maxSpeed is a physical cap
above v_des, since the model brings its own desired speed."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from sumo_rlcf.core.data import load_any, write_canonical
from sumo_rlcf.core.leader import external_leader_profile
from sumo_rlcf.core.reward import RewardParams

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"
DATA = REPO.parent / "shared" / "data"
DEFAULT_SOURCE = "ngsim_i80/197_202_210_213_222_234.csv"
"""A congested I-80 chain: leader 2.8-10.5 m/s for 25 s, five measured followers."""
LENGTH_M = 5.0
"""Vehicle length in every scenario (and assumed for measured vehicles), m."""
P = RewardParams()


def _rl_vtype(vid: str = "rl", policy: str = "default", color: str = "0.2,0.4,0.9", max_speed: float = 30.0) -> str:
    return (
        f'    <vType id="{vid}" length="{LENGTH_M:g}" minGap="{P.g_min:g}" maxSpeed="{max_speed:g}" carFollowModel="IDM" '
        f'accel="{P.a_max:g}" decel="{P.b_comf:g}" tau="{P.T:g}" delta="4" speedDev="0" color="{color}">\n'
        f'        <param key="rlcf.policy" value="{policy}"/>\n'
        "    </vType>\n"
    )


def _idm_vtype(vid: str = "human", color: str = "0.6,0.6,0.6") -> str:
    return (
        f'    <vType id="{vid}" length="{LENGTH_M:g}" minGap="{P.g_min:g}" maxSpeed="{P.v_des:g}" carFollowModel="IDM" '
        f'accel="{P.a_max:g}" decel="{P.b_comf:g}" tau="{P.T:g}" delta="4" speedDev="0" color="{color}"/>\n'
    )


def _leader_vtype(profile: str, vid: str = "leader") -> str:
    return (
        f'    <vType id="{vid}" length="{LENGTH_M:g}" minGap="{P.g_min:g}" maxSpeed="40" color="0.85,0.2,0.2">\n'
        f'        <param key="rlcf.speed_profile" value="{profile}"/>\n'
        "    </vType>\n"
    )


def sumocfg(net: str, routes: list[str], end_s: float, additional: list[str] = (), teleport: bool = False,
            net_path: str | None = None, processing: list[str] = ()) -> str:
    """A ``.sumocfg`` at 0.1 s ballistic steps; ``net_path``: where the network is (default the shared
    ``networks/NET``); ``teleport=False`` switches teleporting off; ``processing``: further option lines."""
    net_path = net_path or f"../../networks/{net}/{net}.net.xml"
    adds = f'        <additional-files value="{",".join(additional)}"/>\n' if additional else ""
    tele = "" if teleport else '        <time-to-teleport value="-1"/>\n'
    return (
        "<configuration>\n"
        "    <input>\n"
        f'        <net-file value="{net_path}"/>\n'
        f'        <route-files value="{",".join(routes)}"/>\n'
        f"{adds}"
        "    </input>\n"
        "    <time>\n"
        '        <begin value="0"/>\n'
        f'        <end value="{end_s:g}"/>\n'
        '        <step-length value="0.1"/>\n'
        "    </time>\n"
        "    <processing>\n"
        '        <step-method.ballistic value="true"/>\n'
        f"{tele}"
        + "".join(f"        {line}\n" for line in processing)
        + "    </processing>\n"
        "</configuration>\n"
    )


def platoon_routes(
    leader_profile: str,
    leader_speed: float,
    follower_speeds: list[float],
    gaps: list[float],
    lead_pos_m: float,
    policy: str = "default",
) -> str:
    """A leader at ``lead_pos_m`` followed by RL vehicles at bumper gaps ``gaps`` (m), inserted exactly there
    (``insertionChecks="none"``: SUMO would otherwise delay a follower its vType's model finds too close)."""
    out = [
        "<routes>\n",
        _leader_vtype(leader_profile),
        _rl_vtype(policy=policy),
        '    <route id="road" edges="road"/>\n',
    ]
    out.append(
        f'    <vehicle id="leader" type="leader" route="road" depart="0" departPos="{lead_pos_m:.3f}" departSpeed="{leader_speed:.4f}"/>\n'
    )
    pos = lead_pos_m
    for k, (v, g) in enumerate(zip(follower_speeds, gaps), start=1):
        pos -= LENGTH_M + g
        if pos < 0:
            raise ValueError(f"platoon does not fit: follower {k} would start at {pos:.1f} m")
        out.append(
            f'    <vehicle id="rl_{k}" type="rl" route="road" depart="0" departPos="{pos:.3f}" departSpeed="{v:.4f}" insertionChecks="none"/>\n'
        )
    out.append("</routes>\n")
    return "".join(out)


def equilibrium_gap(v: float, params: RewardParams = P) -> float:
    """The model's desired gap ``g_min + v T``, m."""
    return params.g_min + v * params.T


def external_leader() -> dict[str, str]:
    """Scenario 1 (section 5.1): the gate's external leader profile, one RL follower 200 m behind, both at rest."""

    v = external_leader_profile()
    rows = "".join(f"{k * P.dt:.1f},{x:.6f}\n" for k, x in enumerate(v))
    end = round((v.size - 1) * P.dt, 1)
    return {
        "leader.csv": "time,speed\n" + rows,
        "routes.rou.xml": platoon_routes("leader.csv", 0.0, [0.0], [200.0], 305.0),
        "external_leader.sumocfg": sumocfg("straight", ["routes.rou.xml"], end),
    }


def string_stability(
    n_followers: int = 5, v0: float = 7.5, seed: int | None = 3, end_s: float = 300.0, name: str | None = None
) -> dict[str, str]:
    """Scenario 2 (section 5.2): an OU leader (fixed seed) and five RL followers at the desired gap.

    ``seed=None``: the leader's OU seed derives from the run's ``--seed``, so
    that a sweep's seeds vary the leader; ``name`` names the files (default
    ``routes.rou.xml``, ``string_stability.sumocfg``).
    """
    g = equilibrium_gap(v0)
    profile = "ou" if seed is None else f"ou:seed={seed}"
    rou, cfg = (
        ("routes.rou.xml", "string_stability.sumocfg") if name is None else (f"{name}.rou.xml", f"{name}.sumocfg")
    )
    return {
        rou: platoon_routes(profile, v0, [v0] * n_followers, [g] * n_followers, 400.0),
        cfg: sumocfg("straight", [rou], end_s),
    }


def sweep_scenarios() -> dict[str, str]:
    """Scenario 6, the example sweeps' own: scenario 2's platoon behind an OU leader drawn from the run's seed."""
    return string_stability(seed=None, name="platoon_ou")


HUMAN_RING = (
    '    <vType id="human" length="5" minGap="2" maxSpeed="15" carFollowModel="IDM" accel="0.5" decel="1.5" '
    'tau="1.5" delta="4" speedDev="0" color="0.6,0.6,0.6"/>\n'
)
"""Human drivers of the mixed ring: a sluggish IDM (a = 0.5 m/s^2, b = 1.5 m/s^2), string-unstable at the
ring's density, so the 2 m perturbation grows into stop-and-go waves. (The IDM with the model's own
a_max = b_comf = 2 m/s^2 is string-stable at every ring density: waves die out.)"""


def ring(
    n: int = 22,
    circumference_m: float = 230.0,
    n_arcs: int = 4,
    shift_m: float = 2.0,
    end_s: float = 600.0,
    policy: str = "default",
    net: str = "ring",
    repeat: int = 1000,
    n_rl: int | None = None,
    name: str = "ring",
) -> dict[str, str]:
    """Scenario 4 (Sugiyama): ``n`` vehicles evenly spaced at rest on a ring, vehicle 0 ``shift_m``
    closer to the one ahead (the perturbation). ``n_rl`` of them (default all, spread evenly) are RL,
    the others :data:`HUMAN_RING` drivers; ``--compare-idm`` swaps the RL vehicles for IDM ones."""
    n_rl = n if n_rl is None else n_rl
    rl_ids = {round(i * n / n_rl) for i in range(n_rl)} if n_rl else set()
    arc = circumference_m / n_arcs
    spacing = circumference_m / n
    out = ["<routes>\n", _rl_vtype(policy=policy)]
    if n_rl < n:
        out.append(HUMAN_RING)
    for i in range(n_arcs):
        edges = " ".join(f"ring{(i + j) % n_arcs}" for j in range(n_arcs))
        out.append(f'    <route id="from{i}" edges="{edges}" repeat="{repeat}"/>\n')
    vehicles = []
    for k in range(n):
        s = k * spacing + (shift_m if k == 0 else 0.0) + LENGTH_M  # front bumper along the ring
        vehicles.append((int(s // arc), s % arc, k))
    for edge, pos, k in sorted(vehicles, key=lambda x: -(x[0] * arc + x[1])):  # front-most first
        vt = "rl" if k in rl_ids else "human"
        out.append(
            f'    <vehicle id="v{k:02d}" type="{vt}" route="from{edge}" depart="0" departPos="{pos:.3f}" departSpeed="0"/>\n'
        )
    out.append("</routes>\n")
    rou = f"{name}.rou.xml"
    return {rou: "".join(out), f"{name}.sumocfg": sumocfg(net, [rou], end_s)}


def rings() -> dict[str, str]:
    """Scenario 4: all 22 RL (``ring``), 21 humans with one RL vehicle (``ring_mixed``, as Stern et al. 2018),
    and every other vehicle RL (``ring_half``)."""
    return {**ring(), **ring(n_rl=1, name="ring_mixed"), **ring(n_rl=11, name="ring_half")}


BOTTLENECK_DEMAND = [(0, 300, 1000), (300, 600, 1500), (600, 900, 2000), (900, 1800, 2800)]
"""(begin s, end s, veh/h): demand ramping past the one-lane capacity (~1800 veh/h) and held there."""


def bottleneck(shares=(25, 50, 100), end_s: float = 1800.0) -> dict[str, str]:
    """Scenario 5: two lanes dropping to one, demand ramping past capacity, loops up- and downstream.

    One config per RL share; the rest of the traffic is SUMO's IDM with the
    same parameters (so ``--compare-idm`` of any of them is the all-IDM run).
    """
    files = {
        "detectors.add.xml": (
            "<additional>\n"
            '    <inductionLoop id="up_0" lane="up_0" pos="1000" period="60" file="NUL"/>\n'
            '    <inductionLoop id="up_1" lane="up_1" pos="1000" period="60" file="NUL"/>\n'
            '    <inductionLoop id="down" lane="down_0" pos="500" period="60" file="NUL"/>\n'
            "</additional>\n"
        )
    }
    for share in shares:
        out = ["<routes>\n", _rl_vtype(color="0.2,0.4,0.9", max_speed=P.v_des), _idm_vtype()]
        out.append(
            f'    <vTypeDistribution id="mix" vTypes="rl human" probabilities="{share / 100:g} {1 - share / 100:g}"/>\n'
        )
        out.append('    <route id="through" edges="up down"/>\n')
        for i, (b, e, q) in enumerate(BOTTLENECK_DEMAND):
            out.append(
                f'    <flow id="demand{i}" type="mix" route="through" begin="{b}" end="{e}" vehsPerHour="{q}" '
                'departLane="random" departSpeed="desired"/>\n'
            )
        out.append("</routes>\n")
        files[f"rl{share}.rou.xml"] = "".join(out)
        files[f"bottleneck_rl{share}.sumocfg"] = sumocfg(
            "bottleneck", [f"rl{share}.rou.xml"], end_s, ["detectors.add.xml"]
        )
    return files


SHIPPED = {
    "1_external_leader": external_leader,
    "2_string_stability": string_stability,
    "4_ring": rings,
    "5_bottleneck": bottleneck,
    "6_sweeps": sweep_scenarios,
}


def write(files: dict[str, str], folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, text in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)
        out.append(folder / name)
    return out


# -- scenario 3: a measured leader ---------------------------------------------------------------------------------
def real_leader(source: Path, n_followers: int = 5) -> tuple[dict[str, str], float]:
    """Scenario 3 files from a recording (any format ``sumo_rlcf.core.data`` reads), and its duration (s).

    ``measured/leader.csv`` is the canonical CSV; ``measured/platoon.rou.xml``
    starts the leader and every RL follower at the recorded speeds and gaps of
    the measured vehicles in their places; followers the recording lacks start
    behind at the last recorded follower's speed and the model's desired gap.
    """

    platoon = load_any(source)
    n_meas = platoon.speed.shape[0] - 1
    speeds, gaps = [], []
    for k in range(1, n_followers + 1):
        if k <= n_meas and np.isfinite(platoon.gap[k - 1, 0]):
            speeds.append(float(platoon.speed[k, 0]))
            gaps.append(float(platoon.gap[k - 1, 0]))
        else:
            speeds.append(speeds[-1] if speeds else float(platoon.speed[0, 0]))
            gaps.append(equilibrium_gap(speeds[-1]))
    distance = float(np.sum(platoon.speed[0]) * platoon.dt)
    if distance > 39000:
        raise ValueError(f"{source}: the leader drives {distance:.0f} m, more than the 40 km road")
    with tempfile.TemporaryDirectory() as tmp:
        write_canonical(platoon, Path(tmp) / "leader.csv")
        canonical = (Path(tmp) / "leader.csv").read_text()
    duration = float(platoon.time[-1] - platoon.time[0])
    files = {
        "measured/leader.csv": canonical,
        "measured/platoon.rou.xml": platoon_routes(
            "measured/leader.csv", float(platoon.speed[0, 0]), speeds, gaps, 400.0
        ),
        "measured/SOURCE.txt": f"Converted by 'python -m sumo_rlcf.scenarios real-leader' from {source}\n"
        f"({duration:.1f} s, {n_meas} measured followers). Measured data: never commit it.\n",
    }
    return files, duration


