"""``python -m sumo_rlcf.styled_check [--model styled] [--out DIR]``: the targets of a styled model.

1. On a grid of styles (T x g_min x v_des; b_comf and a_max at Table 3): collisions in ``--episodes``
   fresh OU episodes per style (the paper's unlagged process, mean and clip scaled by v_des / 15, as in
   styled training; follower from U[0, v_des] 120 m behind), and the mean time gap ``(g - g_min) / v``
   in the following regime (v > 5 m/s, leader slower than 0.9 v_des) behind the measured lead cars
   (the NGSIM I-80 chains, as ``eval.gate.full_gate``, pooled over steps; each follower starts at its own
   equilibrium ``(v_l(0), g_min + T v_l(0))``, as ``eval.gate.measured_time_gap``), against T +- 15 %.
   Beyond the targets, per grid style: the string stability ``max |G(f)|`` of one follower behind a leader
   speed ``v0 + 1 m/s sin(2 pi f t)``, v0 = 0.35 and 0.7 v_des, f as the gate's ``GateLimits.gain_freqs_hz``.
2. At T = 1.0, 1.5, 2.0 (Table 3 otherwise): accumulated reward (eq. rt2 summed) of the styled model
   and of the dedicated per-style model on the same 1000 paper OU episodes (``core.episodes.ou_episodes``).

Writes ``styled_check.json``, ``styled_check.md`` and ``styled_time_gap.png`` into ``--out`` (checked before
the check starts, written all at once: ``sumo_rlcf.util.outputs``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sumo_rlcf.eval.styled_check import REWARD_RATIO_TARGET, report_md, run_check
from sumo_rlcf.util import cli


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(
        prog="python -m sumo_rlcf.styled_check",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--model", default="styled", help="styled model (shipped name or path)")
    ap.add_argument("--out", type=Path, default=Path("runs/styled_check"))
    ap.add_argument("--episodes", type=cli.integer(ge=1), default=1000, help="OU episodes per style (default 1000)")
    ap.add_argument("--data", type=Path, help="measured data folder (default ../shared/data or SUMO_RLCF_DATA)")
    ap.add_argument("--seed", type=cli.integer(ge=0, le=2**32 - 1, what="a seed"), default=12345, help="seed of the OU episodes (default 12345)")
    ap.add_argument("--policies-only", action="store_true",
                    help="check the paper's arbitration of the two policies alone, without the emergency brake")
    args = ap.parse_args(argv)
    try:
        res = run_check(
            args.model, args.out, args.episodes, args.data, lambda m: print(m, file=sys.stderr, flush=True), args.seed,
            args.policies_only,
        )
    except ValueError as exc:
        return cli.error(str(exc))
    except KeyboardInterrupt:
        return cli.interrupted(f"the check of {args.model} (python -m sumo_rlcf.styled_check)", cli.kept(args.out))
    print(report_md(res))
    s = res["summary"]
    ok = (
        s["total_collisions"] == 0
        and s["time_gap_within_15pct"] == s["styles"]
        and s["min_reward_ratio"] >= REWARD_RATIO_TARGET
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
