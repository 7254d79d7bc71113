"""``python -m sumo_rlcf.sumo.benchmark``: wall time of 1000 RL-driven vehicles against SUMO's IDM alone.

One scenario, 1000 vehicles on a 24 km one-lane ring (``networks/ring_1000``),
run four times, each in a fresh process:

* ``idm``: SUMO's IDM (the model's parameters) drives everyone; the loop only
  calls ``simulationStep`` - libsumo alone;
* ``idm_observed``: the same, with the plugin observing every vehicle as in an
  ``--compare-idm`` run (speed, acceleration, leader each step, metrics);
* ``rl``: the plugin drives everyone with the policy (``--trajectory-period 0``);
* ``calls``: SUMO's IDM drives, and each step the three per-vehicle libsumo calls
  no controller can do without are made for every vehicle, through the
  adapter: its speed, its leader, and a set speed (``-1``, handing the step
  back to SUMO's model): the floor of any plugin that drives through libsumo.

The target is ``rl`` at most 1.3x ``idm``. Prints a JSON line with the wall
times, vehicle-steps per second and the ratios. ``--scenario X.sumocfg`` runs
the same four variants on a scenario of one's own instead (e.g. the
signalised grid ``scenarios/8_signal_grid/grid.sumocfg``: more than 1000
vehicles through traffic lights and junctions), its vehicles selected as the
scenario says.
"""

from __future__ import annotations

import json
import multiprocessing
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from sumo_rlcf.sumo.adapter import Simulation, SumoError
from sumo_rlcf.sumo.batch import single_threaded_blas
from sumo_rlcf.sumo.generate import ring, sumocfg
from sumo_rlcf.sumo.runner import LOOKAHEAD_M, RunOptions, prepare, run_config, simulate, sumo_args
from sumo_rlcf.sumo.scenario import ScenarioError, load_scenario
from sumo_rlcf.util import cli

N_VEHICLES = 1000
TARGET_RING = 1.3
"""RL over SUMO-alone wall time on the 1000-vehicle ring."""
TARGET_SCENARIO = 1.5
"""The same on a city scenario (``--scenario``), whose junctions the plugin must look at every step."""
CIRCUMFERENCE_M = 24000.0


RING_END_S = 60.0
"""Simulated seconds of the ring benchmark."""


def write_scenario(folder: Path, n: int = N_VEHICLES, policy: str = "default", end_s: float = RING_END_S) -> Path:
    """The benchmark scenario: ``n`` vehicles evenly spaced at 10 m/s on the 24 km ring."""
    files = ring(
        n=n, circumference_m=CIRCUMFERENCE_M, shift_m=0.0, end_s=end_s, policy=policy, net="ring_1000", repeat=20
    )
    files["ring.rou.xml"] = files["ring.rou.xml"].replace('departSpeed="0"', 'departSpeed="10"')
    repo_net = Path(__file__).resolve().parents[2] / "networks"
    files["ring.sumocfg"] = sumocfg("ring_1000", ["ring.rou.xml"], end_s).replace("../../networks", str(repo_net))
    for name, text in files.items():
        (folder / name).write_text(text)
    return folder / "ring.sumocfg"


def _plain_sumo(cfg: str, end_s: float, calls: bool = False) -> dict:
    """SUMO alone: step until the end, touching nothing; ``calls``: each step also the adapter's speed, leader and
    set-speed (``-1``: SUMO's model drives on) calls for every vehicle."""

    sc = load_scenario(cfg)
    opts = RunOptions(end_s=end_s)
    with tempfile.TemporaryDirectory() as tmp:
        args = sumo_args(sc, opts, config=run_config(sc, opts, Path(tmp)))
        t0 = time.perf_counter()
        with Simulation(args) as sim:
            steps = round(end_s / 0.1)
            seen: set[str] = set()
            for _ in range(steps):
                sim.step()
                seen.update(sim.departed())
                if calls:
                    ids = sim.running()
                    sim.speeds_mps(ids)
                    sim.leaders(ids, np.zeros(len(ids)), LOOKAHEAD_M)
                    sim.set_speeds(ids, np.full(len(ids), -1.0))
                if sim.expected_vehicles() == 0:
                    break
        wall = time.perf_counter() - t0
    return {"wall_s": wall, "vehicles": len(seen), "steps": steps}


def _plugin(cfg: str, end_s: float, mode: str, policy: str | None) -> dict:
    opts = RunOptions(policy=policy, end_s=end_s, trajectory_period_s=0.0, progress=False)
    prep = prepare(cfg, opts)
    with tempfile.TemporaryDirectory() as out:
        res = simulate(prep, mode, Path(out), opts, capture_log=True)
    m = res["metrics"]
    return {"wall_s": m["wall_s"], "vehicles": len(m["vehicles"]), "steps": m["steps"], "collisions": m["collisions"]}


def benchmark(n: int = N_VEHICLES, end_s: float | None = None, policy: str | None = None,
              scenario: Path | None = None) -> dict:
    """Run the four variants, one fresh process each, one after the other. ``end_s``: simulated seconds
    (``None``: 60 on the ring, a scenario's own end time)."""
    ctx = multiprocessing.get_context("spawn")
    own_end = load_scenario(scenario).end_s if scenario is not None else RING_END_S  # a bad scenario fails here
    if end_s is None:
        end_s = own_end
        if end_s is None:
            raise ScenarioError(f"{scenario}: the scenario sets no end time: give --end")
    out: dict = {"vehicles": n, "sim_s": end_s, "policy": policy or "default"}
    if scenario is not None:
        out.update(scenario=str(scenario), vehicles=None)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = str(scenario) if scenario is not None else str(write_scenario(Path(tmp), n, policy or "default", end_s))
        runs = {
            "idm": (_plain_sumo, (cfg, end_s)),
            "idm_observed": (_plugin, (cfg, end_s, "idm", policy)),
            "rl": (_plugin, (cfg, end_s, "rl", policy)),
            "calls": (_plain_sumo, (cfg, end_s, True)),
        }
        for name, (fn, args) in runs.items():
            with single_threaded_blas(), ProcessPoolExecutor(1, mp_context=ctx) as pool:
                r = pool.submit(fn, *args).result()
            r["vehicle_steps_per_s"] = r["vehicles"] * r["steps"] / r["wall_s"]
            out[name] = r
    out["ratio_rl_to_idm"] = out["rl"]["wall_s"] / out["idm"]["wall_s"]
    out["ratio_rl_to_idm_observed"] = out["rl"]["wall_s"] / out["idm_observed"]["wall_s"]
    out["ratio_calls_to_idm"] = out["calls"]["wall_s"] / out["idm"]["wall_s"]
    out["target_met"] = out["ratio_rl_to_idm"] <= (TARGET_SCENARIO if scenario is not None else TARGET_RING)
    return out


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(prog="python -m sumo_rlcf.sumo.benchmark", description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=cli.integer(ge=1), default=N_VEHICLES)
    ap.add_argument("--end", type=cli.number(gt=0, what="a simulation time in seconds"), default=None,
                    help=f"simulated seconds (default {RING_END_S:.0f} on the ring, a scenario's own end time)")
    ap.add_argument("--policy", help="model (default: the shipped default)")
    ap.add_argument("--scenario", type=Path, metavar="X.sumocfg",
                    help="benchmark this scenario (its own selection and end time, --end caps it) instead of the ring")
    args = ap.parse_args(argv)
    try:
        res = benchmark(args.vehicles, args.end, args.policy, args.scenario)
    except (ScenarioError, SumoError) as exc:
        return cli.error(str(exc))
    print(json.dumps(res, indent=1))
    target = TARGET_SCENARIO if args.scenario is not None else TARGET_RING
    print(
        f"RL / IDM wall time: {res['ratio_rl_to_idm']:.2f} (target <= {target}), "
        f"RL / IDM observed: {res['ratio_rl_to_idm_observed']:.2f}, "
        f"the per-vehicle calls alone / IDM: {res['ratio_calls_to_idm']:.2f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
