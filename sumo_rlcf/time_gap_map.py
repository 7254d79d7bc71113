"""``python -m sumo_rlcf.time_gap_map [--model styled]``: the equilibrium table behind the follow v_des band of a
styled model (``sumo_rlcf.eval.time_gap_fit``)."""

from __future__ import annotations

import argparse
import sys

from sumo_rlcf import load_model
from sumo_rlcf.eval.time_gap_fit import EQ_G_MIN, EQ_SPEED_FRACTIONS, EQ_T, equilibrium_errors


def main(argv: list[str] | None = None) -> int:
    """``python -m sumo_rlcf.time_gap_map [--model styled]``: the equilibrium table behind ``FOLLOW_V_DES_BAND``."""
    ap = argparse.ArgumentParser(prog="python -m sumo_rlcf.time_gap_map", description=main.__doc__)
    ap.add_argument("--model", default="styled", help="styled model (shipped name or path)")
    ap.add_argument("--v-des", type=float, nargs="+", default=[10.0, 15.0, 20.0, 25.0, 30.0, 35.0],
                    help="driver v_des values (rows), m/s")
    ap.add_argument("--inputs", type=float, nargs="+", default=[10.0, 15.0, 20.0, 22.5, 25.0, 30.0, 35.0],
                    help="v_des values fed to the car-following policy (columns), m/s")
    args = ap.parse_args(argv)

    try:
        model = load_model(args.model)
        if not getattr(model, "style", None):
            raise ValueError(f"{args.model} is not a style-conditioned model")
        table = {vd: equilibrium_errors(model, vd, args.inputs) for vd in args.v_des}  # before printing anything
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("mean relative error of the equilibrium time gap behind constant-speed leaders "
          f"(T {EQ_T} x g_min {EQ_G_MIN} x leader {EQ_SPEED_FRACTIONS} v_des); rows: driver v_des, columns: v_des fed "
          "to the car-following policy")
    print("driver v_des | " + " | ".join(f"{x:g}" for x in args.inputs))
    for vd, rows in table.items():
        print(f"{vd:g} | " + " | ".join(f"{r['mean']:.3f}" + (f" ({r['collisions']} coll.)" if r["collisions"] else "") for r in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
