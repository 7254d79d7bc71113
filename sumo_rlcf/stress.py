"""``python -m sumo_rlcf.stress [--policy P] [--out DIR] [--quick]``: adversarial leaders (beyond the paper).

Families of scenarios, each a batch of leader speed profiles with the follower's initial state:

* ``emergency``: leader and follower at the same speed 0.5..v_des m/s, gap 0.25-1.5 x the equilibrium gap
  ``g_min + T v``; the leader brakes at -9 m/s^2 to a stop from step 0 (seen by the follower from step 1);
* ``cut_in``: a leader appears 1-20 m ahead of a follower driving 1..v_des m/s, at 0-100 % of its speed,
  then holds its speed or brakes at -3 m/s^2 to a stop;
* ``standing``: a standing leader 5-200 m ahead of a follower at v_des (and 1.2 v_des);
* ``ou_sigma_x``: training-like OU leader episodes with sigma 1.5, 2 and 3 times the training value.

Models: ``RL`` (the model as shipped: the two policies and the emergency brake of
``sumo_rlcf.core.safety.emergency_brake``), ``RL-policies`` (the two policies alone, the paper's model) and ``IDM``.

A collision is *physically avoidable* when an oracle follower braking at -9 m/s^2 from the first step at which
the danger is visible (step 0, or step 1 for the emergency stops) does not collide. Reported per family:
collisions (all, among avoidable scenarios, and among clearly avoidable ones where the oracle keeps
at least 1 m), minimum gap and minimum TTC, for the RL model and, for
reference, the IDM with the same parameters.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

from sumo_rlcf import load_model
from sumo_rlcf.eval.stress import COMMAND, LEGACY, run_stress
from sumo_rlcf.model.policy import limit_blas_threads
from sumo_rlcf.util import cli
from sumo_rlcf.util.outputs import OutputDir


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(prog="python -m sumo_rlcf.stress", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default="default", help="shipped model name or model file")
    ap.add_argument("--out", type=Path, help="directory for stress.json (written all at once: sumo_rlcf.util.outputs)")
    ap.add_argument("--quick", action="store_true", help="a few scenarios per family (tests)")
    args = ap.parse_args(argv)

    limit_blas_threads(1)
    try:
        folder = OutputDir(args.out, COMMAND, LEGACY) if args.out else None
        model = load_model(args.policy)
    except ValueError as exc:
        return cli.error(str(exc))
    try:
        res = run_stress(model, args.quick)
    except KeyboardInterrupt:
        return cli.interrupted(f"the stress suite of {args.policy} (python -m sumo_rlcf.stress)", cli.kept(args.out))
    print(f"{'family':14s} {'model':11s} {'n':>6s} {'coll.':>6s} {'avoid.':>7s} {'coll.avoid.':>11s} {'coll.clear':>10s} {'min gap':>8s} {'min TTC':>8s}  worst avoidable case")
    for r in res:
        print(f"{r.family:14s} {r.model:11s} {r.n:6d} {r.collisions:6d} {r.avoidable:7d} {r.collisions_avoidable:11d} {r.collisions_clear:10d} "
              f"{r.min_gap_m:8.2f} {r.min_ttc_s:8.2f}  {r.worst}")
    rl = [r for r in res if r.model == "RL"]
    total = sum(r.n for r in rl)
    bad = sum(r.collisions_avoidable for r in rl)
    print(f"RL: {bad} avoidable collisions in {total} scenarios ({sum(r.collisions for r in rl)} collisions in all)")
    alone = [r for r in res if r.model == "RL-policies"]
    if alone:
        print(f"RL-policies (no emergency brake): {sum(r.collisions_avoidable for r in alone)} avoidable collisions")
    if folder is not None:
        with folder.writing() as tmp:
            (tmp / "stress.json").write_text(json.dumps({"model": model.name, "results": [asdict(r) for r in res]}, indent=2))
        print(f"wrote {args.out}/stress.json")
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
