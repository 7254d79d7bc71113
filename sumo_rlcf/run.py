"""``python -m sumo_rlcf.run SCENARIO.sumocfg ...``: drive selected SUMO vehicles with the trained policies.

Vehicles are selected by their vType's ``<param key="rlcf.policy" value="NAME_OR_PATH"/>``
and by ``--control``; scripted leaders by ``rlcf.speed_profile`` (a CSV file or
``ou:...``, see ``sumo_rlcf.sumo.profiles``). Outputs in ``--out``:
``trajectories.csv``, ``metrics.json``, PNG plots, and with ``--compare-idm``
an ``idm/`` run plus ``comparison.json`` and side-by-side plots. ``--out`` follows
``sumo_rlcf.util.outputs``: a folder is replaced only when it is an earlier run's
output holding nothing else, and written all at once.

Bad arguments, a scenario SUMO refuses and an output folder that may not be
written are one ``error:`` line on stderr and exit status 2, before anything
runs; Ctrl-C is one line saying what was kept, exit status 130.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
from pathlib import Path

from sumo_rlcf.sumo.adapter import SumoError
from sumo_rlcf.sumo.batch import RunInterrupted, run_scenarios
from sumo_rlcf.sumo.runner import DT_S, RunOptions
from sumo_rlcf.sumo.scenario import ScenarioError
from sumo_rlcf.util import cli
from sumo_rlcf.util.outputs import OutputError

SUMO_SEED_MAX = 2**31 - 1
"""SUMO's ``--seed`` is a C int; the derived OU profile seeds must not be negative."""


def parser() -> argparse.ArgumentParser:
    ap = cli.Parser(prog="python -m sumo_rlcf.run", description=__doc__.split("\n")[0])
    ap.add_argument("scenarios", nargs="+", type=Path, metavar="SCENARIO.sumocfg")
    ap.add_argument("--policy", help="model of every selected vehicle: default, T1.0, T2.0 or a .safetensors path "
                    "(default: each vType's rlcf.policy; 'default' for --control)")
    ap.add_argument("--control", nargs="+", default=[], metavar="VTYPE_OR_VEHICLE",
                    help="also drive these vTypes, vTypeDistributions, vehicles or flows with the policy")
    ap.add_argument("--compare-idm", action="store_true",
                    help="run again with the selected vehicles on SUMO's IDM with the model's parameters")
    ap.add_argument("--out", type=Path, help="output folder (default runs/NAME; with several scenarios OUT/NAME each)")
    ap.add_argument("--end", type=cli.number(gt=0, what="a simulation time in seconds"), metavar="SECONDS",
                    help="simulation end time (default: the config's)")
    ap.add_argument("--seed", type=cli.integer(ge=0, le=SUMO_SEED_MAX, what="a seed"), default=42,
                    help="SUMO's seed and the base of derived OU profile seeds, 0 to 2^31-1 (default 42)")
    ap.add_argument("--jobs", type=cli.integer(ge=1), default=1, metavar="N",
                    help="simulations run in parallel processes (default 1)")
    ap.add_argument("--trajectory-period", type=cli.number(ge=0, what="a period in seconds"), default=0.1, metavar="S",
                    help="seconds between trajectories.csv rows, a multiple of the 0.1 s step; 0 writes none "
                    "(default 0.1: every step)")
    ap.add_argument("--rl-share", type=cli.number(ge=0, le=100, what="a percentage"), metavar="PERCENT",
                    help="the policy drives only this percentage of the selected vehicles (a stable draw per vehicle "
                    "and --seed); the others keep their vType's SUMO model (default: all)")
    ap.add_argument("--scale", type=cli.number(gt=0, what="a factor"), metavar="FACTOR",
                    help="SUMO's --scale: multiply the demand by FACTOR (default: as the route files say)")
    ap.add_argument("--no-emergency-brake", action="store_true",
                    help="drive with the two trained policies alone (the paper's model), without the emergency brake "
                         "that brakes at -9 m/s^2 once 7 m/s^2 are needed to stop 0.5 m short of the leader")
    ap.add_argument("--gui", action="store_true", help="run in sumo-gui (through traci) instead of libsumo")
    return ap


def _exit_on_sigterm(signum, frame) -> None:
    raise SystemExit(128 + signum)  # so the partial outputs are cleaned up on the way out


def check_arguments(args: argparse.Namespace) -> str | None:
    """What argparse's types cannot see alone; the message of the first bad argument, else ``None``."""
    steps = args.trajectory_period / DT_S
    if abs(steps - round(steps)) > 1e-6:
        lo, hi = math.floor(steps) * DT_S, math.ceil(steps) * DT_S
        alt = f"{hi:g}" if lo == 0 else f"{lo:g} or {hi:g}"
        return (f"--trajectory-period {args.trajectory_period:g} s is not a multiple of the simulation's {DT_S:g} s "
                f"step: use {alt}")
    if args.gui and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "--gui needs a display; DISPLAY is not set"
    return None


@cli.entry
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _exit_on_sigterm)
    bad = check_arguments(args)
    if bad:
        return cli.error(bad)
    options = RunOptions(
        policy=args.policy,
        control=tuple(args.control),
        end_s=args.end,
        seed=args.seed,
        trajectory_period_s=args.trajectory_period,
        gui=args.gui,
        rl_share_pct=args.rl_share,
        scale=args.scale,
        emergency_brake=not args.no_emergency_brake,
    )
    try:
        reports = run_scenarios(args.scenarios, options, args.out, args.compare_idm, 1 if args.gui else args.jobs)
    except (ScenarioError, SumoError, OutputError) as exc:
        return cli.error(str(exc))
    except RunInterrupted as exc:
        kept = [f"written: {', '.join(map(str, exc.written))}"] if exc.written else []
        what = f"the simulation{'s' if len(exc.unfinished) > 1 else ''} of {', '.join(exc.unfinished)}"
        return cli.interrupted(f"{what} (python -m sumo_rlcf.run)", "; ".join(kept + exc.kept))
    for r in reports:
        for w in r.warnings:
            print(f"warning: {r.scenario}: {w}", file=sys.stderr)
        if r.error:  # SUMO refused the scenario (its own message): bad input, like every other
            cli.error(f"{r.scenario}: {r.error}")
        else:
            print(r.summary())
    return cli.EXIT_BAD_INPUT if any(r.error for r in reports) else 0


if __name__ == "__main__":
    sys.exit(main())
