"""Which gap a cross-validation RL model keeps behind the measured leader, against its reward's optimum and the human.

    python training/experiments/crossval_gaps.py MODEL --data FILE.csv [--band LO HI ...]

MODEL: a model file (e.g. ``runs/crossval_p10_fast_s2/rl_calibrated.safetensors``, what ``python -m
sumo_rlcf.crossval`` trains) or a shipped name. The model follows the measured leader from the measured follower's
initial speed and gap (as crossval drives it); per speed band of the RL follower, over the steady steps (leader
speed changing by less than 0.2 m/s^2), it prints the mean RL gap, the reward's optimum gap g_min + v T at the RL
follower's mean speed (the model's parameters) and the mean measured gap over the same steps.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from sumo_rlcf.core.data import load_any
from sumo_rlcf.core.rollout import follow
from sumo_rlcf.model.registry import load_model


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model")
    ap.add_argument("--data", required=True)
    ap.add_argument("--band", nargs=2, type=float, action="append", metavar=("LO", "HI"),
                    help="RL follower speed band, m/s (repeatable; default 13-14.5 and 26.5-28.5)")
    args = ap.parse_args(argv)
    try:
        pl = load_any(args.data)
        model = load_model(args.model)
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    bands = args.band or [(13.0, 14.5), (26.5, 28.5)]
    tr = follow(model.acceleration, pl.leader_pos[None], pl.leader_speed[None], pl.speed[1, :1], pl.gap[0, :1])
    p = model.params
    steady = np.abs(np.gradient(pl.leader_speed, pl.dt)) < 0.2
    v, g = tr.speed[0], tr.gap[0]
    print(f"{model.name}: T {p.T:g} s, g_min {p.g_min:g} m behind {pl.name}")
    for lo, hi in bands:
        sel = steady & (v > lo) & (v < hi)
        if not sel.any():
            print(f"  {lo:g}-{hi:g} m/s: no steady steps")
            continue
        vm = float(v[sel].mean())
        print(f"  {lo:g}-{hi:g} m/s ({int(sel.sum())} steps, mean {vm:.1f} m/s): RL {g[sel].mean():.1f} m, "
              f"reward optimum {p.g_min + p.T * vm:.1f} m, measured {pl.gap[0][sel].mean():.1f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
