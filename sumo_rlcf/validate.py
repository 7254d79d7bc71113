"""``python -m sumo_rlcf.validate [--data DIR] [--out DIR] [--policy P] [--quick]``: the paper's section 5 on a model.

Writes the figures, ``report.md``, a self-contained ``report.html`` and
``summary.json`` into ``--out``; each item names the paper figure or table it
reproduces and states PASS/FAIL against the targets of docs/validation.md. ``--out`` is
checked before anything runs and written all at once (``sumo_rlcf.util.outputs``):
the results are staged in a hidden folder beside it and moved into place only
when the whole run succeeded; an existing folder is replaced only when it is
an earlier validation's output holding nothing else. Exit status 0 when every
evaluated target passed, 1 otherwise, 2 on bad input, 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sumo_rlcf.eval.validate import Progress, run_validation
from sumo_rlcf.util import cli


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(prog="python -m sumo_rlcf.validate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, help="measured data directory (default ../shared/data or $SUMO_RLCF_DATA)")
    ap.add_argument("--out", type=Path, default=Path("validation"), help="output directory (default ./validation)")
    ap.add_argument("--policy", default="default", help="shipped model name or model file, optionally with a style "
                    "for a style-conditioned model: NAME:KEY=VALUE[:KEY=VALUE], e.g. styled:T=1.2 (default 'default')")
    ap.add_argument("--styles", help="three models for the driver styles, as --policy (empty: --policy); default "
                    "'T1.0,,T2.0', for a style-conditioned --policy P 'P:T=1.0,,P:T=2.0'")
    ap.add_argument("--crossval", type=Path, help="crossval.json written by python -m sumo_rlcf.crossval, shown in section 5.5")
    ap.add_argument("--calibration", type=Path, help="calibration.json written by python -m sumo_rlcf.calibrate --model both (styled RL vs IDM)")
    ap.add_argument("--quick", action="store_true", help="reduced sizes (for tests): numbers not representative")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    args = ap.parse_args(argv)
    styles = None if args.styles is None else tuple(args.styles.split(","))
    try:
        if styles is not None and len(styles) != 3:
            raise ValueError(f"--styles needs three comma-separated models, got {args.styles!r}")
        s = run_validation(args.policy, args.data, args.out, args.quick, styles, args.crossval, Progress(not args.quiet),
                           args.calibration)
    except ValueError as exc:
        return cli.error(str(exc))
    except KeyboardInterrupt:
        return cli.interrupted("the validation (python -m sumo_rlcf.validate)", cli.kept(args.out))
    for name, mark in s["checks"].items():
        print(f"{mark:7s} {name}")
    print(f"wrote {args.out}/report.md, report.html, summary.json and figures")
    return 0 if all(m != "FAIL" for m in s["checks"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
