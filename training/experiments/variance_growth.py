"""Where a model's acceleration variance grows along a validation platoon, split into its slow and fast parts.

    python training/experiments/variance_growth.py [--policy default] [--data ../shared/data] [--smooth-s 3]

Runs the validation's real-leader platoons (``sumo_rlcf.validate``: five followers behind every NGSIM chain and
every speed-shifted OpenACC window, after the warm-up) and, for each platoon whose variance is not strictly
decreasing, prints per position (leader first) the acceleration variance, that of its ``--smooth-s`` moving average
(the slow part) and that of the rest (the fast part), (m/s^2)^2; then how often the free policy's acceleration is
the lower one, i.e. wins the arbitration, over all steps of all platoons. ``--policy`` takes what validate's does
(``styled``, ``styled:T=1.0``, a model file).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from sumo_rlcf.core.data import default_data_dir, measured_leaders
from sumo_rlcf.eval import experiments as ex
from sumo_rlcf.model.policy import limit_blas_threads
from sumo_rlcf.model.registry import parse_model_spec
from sumo_rlcf.model.styled import FixedStyle, StyledModel


def slow_fast(a: np.ndarray, n: int) -> tuple[float, float, float]:
    """Variance of ``a``, of its ``n``-step moving average, and of ``a`` minus that average."""
    slow = np.convolve(a, np.ones(n) / n, mode="same")
    return float(a.var()), float(slow.var()), float((a - slow).var())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default="default")
    ap.add_argument("--data", help="measured data directory (default ../shared/data)")
    ap.add_argument("--smooth-s", type=float, default=3.0, help="moving-average window of the slow part, s (default 3)")
    args = ap.parse_args(argv)
    limit_blas_threads(1)
    try:
        model = parse_model_spec(args.policy)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    root = default_data_dir() if args.data is None else args.data
    platoons, _ = measured_leaders(root)
    p = model.params
    sets = [ex.ngsim_leaders(platoons), ex.openacc_leaders(platoons, p.v_des)]
    if not any(s.labels for s in sets):
        print(f"error: no NGSIM or OpenACC data under {root}", file=sys.stderr)
        return 2
    n = max(1, round(args.smooth_s / p.dt))
    runs = [(ls, ex.run_platoon(model.acceleration, ls, p)) for ls in sets if ls.labels]
    for ls, run in runs:
        ok = ex.strictly_decreasing(ex.accel_variance(run))
        print(f"{ls.name}: {int(ok.sum())}/{ok.size} platoons strictly decreasing")
        acc = run.accel()
        for j in np.flatnonzero(~ok):
            print(f"  {ls.labels[j]}")
            parts = np.array([slow_fast(acc[k, j][ls.valid[j, 1:]], n) for k in range(acc.shape[0])])
            for name, col in (("total", 0), (f"slow ({args.smooth_s:g} s mean)", 1), ("fast (rest)", 2)):
                print(f"    {name:18s} " + " ".join(f"{x:.4g}" for x in parts[:, col]))
    base = model.model if isinstance(model, FixedStyle) else model
    if not isinstance(base, StyledModel):
        wins = total = 0
        for ls, run in runs:
            lead = [ls.speed] + [tr.speed for tr in run.followers[:-1]]
            for tr, vl in zip(run.followers, lead):
                v, a, g = tr.speed[:, :-1].ravel(), tr.accel[:, :-1].ravel(), tr.gap[:, :-1].ravel()
                free, follow = base.free.drive(v, a), base.follow.drive(v, a, vl[:, :-1].ravel(), g)
                wins, total = wins + int((free < follow).sum()), total + v.size
        print(f"free policy below the car-following policy (wins the arbitration) at {wins} of {total} steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
