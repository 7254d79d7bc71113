"""``python -m sumo_rlcf.run SCENARIO.sumocfg ...``: drive selected SUMO vehicles with the trained policies.

Vehicles are selected by their vType's ``<param key="rlcf.policy" value="NAME_OR_PATH"/>``
and by ``--control``; scripted leaders by ``rlcf.speed_profile`` (a CSV file or
``ou:...``, see ``sumo_rlcf.sumo.profiles``). Outputs in ``--out``:
``trajectories.csv``, ``metrics.json``, PNG plots, and with ``--compare-idm``
an ``idm/`` run plus ``comparison.json`` and side-by-side plots.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from sumo_rlcf.sumo.adapter import SumoError
from sumo_rlcf.sumo.batch import run_scenarios
from sumo_rlcf.sumo.runner import RunOptions
from sumo_rlcf.sumo.scenario import ScenarioError


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m sumo_rlcf.run", description=__doc__.split("\n")[0])
    ap.add_argument("scenarios", nargs="+", type=Path, metavar="SCENARIO.sumocfg")
    ap.add_argument("--policy", help="model of every selected vehicle: default, T1.0, T2.0 or a .safetensors path "
                    "(default: each vType's rlcf.policy; 'default' for --control)")  # fmt: skip
    ap.add_argument("--control", nargs="+", default=[], metavar="VTYPE_OR_VEHICLE",
                    help="also drive these vTypes, vTypeDistributions, vehicles or flows with the policy")  # fmt: skip
    ap.add_argument("--compare-idm", action="store_true",
                    help="run again with the selected vehicles on SUMO's IDM with the model's parameters")  # fmt: skip
    ap.add_argument("--out", type=Path, help="output folder (default runs/NAME; with several scenarios OUT/NAME each)")
    ap.add_argument("--end", type=float, metavar="SECONDS", help="simulation end time (default: the config's)")
    ap.add_argument(
        "--seed", type=int, default=42, help="SUMO's seed and the base of derived OU profile seeds (default 42)"
    )
    ap.add_argument(
        "--jobs", type=int, default=1, metavar="N", help="simulations run in parallel processes (default 1)"
    )
    ap.add_argument("--trajectory-period", type=float, default=0.1, metavar="S",
                    help="seconds between trajectories.csv rows; 0 writes none (default 0.1: every step)")  # fmt: skip
    ap.add_argument("--rl-share", type=float, metavar="PERCENT",
                    help="the policy drives only this percentage of the selected vehicles (a stable draw per vehicle "
                    "and --seed); the others keep their vType's SUMO model (default: all)")  # fmt: skip
    ap.add_argument("--scale", type=float, metavar="FACTOR",
                    help="SUMO's --scale: multiply the demand by FACTOR (default: as the route files say)")  # fmt: skip
    ap.add_argument("--no-emergency-brake", action="store_true",
                    help="drive with the two trained policies alone (the paper's model), without the emergency brake "
                         "that brakes at -9 m/s^2 once 7 m/s^2 are needed to stop 0.5 m short of the leader")
    ap.add_argument("--gui", action="store_true", help="run in sumo-gui (through traci) instead of libsumo")
    return ap


def _exit_on_sigterm(signum, frame) -> None:
    raise SystemExit(128 + signum)  # so the partial outputs are cleaned up on the way out


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _exit_on_sigterm)
    if args.trajectory_period < 0:
        print("error: --trajectory-period must be >= 0", file=sys.stderr)
        return 2
    if args.rl_share is not None and not 0.0 <= args.rl_share <= 100.0:
        print(f"error: --rl-share must be a percentage in [0, 100], got {args.rl_share:g}", file=sys.stderr)
        return 2
    if args.scale is not None and not args.scale > 0.0:
        print(f"error: --scale must be a positive factor, got {args.scale:g}", file=sys.stderr)
        return 2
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
    except (ScenarioError, SumoError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for r in reports:
        for w in r.warnings:
            print(f"warning: {r.scenario}: {w}", file=sys.stderr)
        print(r.summary())
    return 1 if any(r.error for r in reports) else 0


if __name__ == "__main__":
    sys.exit(main())
