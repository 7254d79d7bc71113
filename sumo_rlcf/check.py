"""``python -m sumo_rlcf.check [default|T1.0|T2.0|PATH ...] [--out DIR] [--data DIR]``.

Runs the quality gate on models: 1000 fresh OU episodes, the section 5.1
external-leader scenario, the time gap behind smooth synthetic leaders and
behind the measured NGSIM lead cars (where ``--data`` holds them). Prints the
verdict, writes ``gate_NAME.json`` and ``external_leader_NAME.png`` into
``--out`` (checked before any model runs, written all at once:
``sumo_rlcf.util.outputs``), and exits non-zero if any model fails.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from sumo_rlcf import load_model
from sumo_rlcf.eval.figures import external_leader
from sumo_rlcf.eval.gate import driver_limits, full_gate, gate_external_run
from sumo_rlcf.model.policy import limit_blas_threads
from sumo_rlcf.util import cli
from sumo_rlcf.util.outputs import Legacy, OutputDir

COMMAND = "check"
LEGACY = Legacy("gate_*.json", ("gate_*.json", "external_leader_*.png"))
"""An output folder from before the marker: gate verdicts and their plots, nothing else."""


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(prog="python -m sumo_rlcf.check", description=__doc__)
    ap.add_argument("models", nargs="*", default=["default"], help="shipped names or model files (default: default)")
    ap.add_argument("--out", type=Path, help="write gate JSON and the external-leader plot here")
    ap.add_argument("--data", type=Path, help="measured data directory (default: ../shared/data)")
    args = ap.parse_args(argv)

    limit_blas_threads(1)
    try:
        folder = OutputDir(args.out, COMMAND, LEGACY) if args.out else None
        models = [(name, load_model(name)) for name in args.models]  # every name checked before any gate runs
    except ValueError as exc:
        return cli.error(str(exc))
    ok = True
    try:
        results = []
        for name, model in models:
            result = full_gate(model, args.data)
            ok &= result.passed
            print(f"{name}: {result.summary()}")
            results.append((name, model, result))
        if folder is not None:
            with folder.writing() as tmp:
                for name, model, result in results:
                    label = Path(name).stem
                    (tmp / f"gate_{label}.json").write_text(json.dumps(result.to_dict(), indent=1))
                    t, lv, tr, _ = gate_external_run(model.acceleration, model.params, driver_limits(model.params))
                    external_leader(t, lv, tr.speed[0], tr.gap[0], tr.accel[0], model.params,
                                    tmp / f"external_leader_{label}.png", f"{label}: response to an external leader")
            print(f"wrote {args.out}")
    except KeyboardInterrupt:
        return cli.interrupted("the quality gate (python -m sumo_rlcf.check)", cli.kept(args.out))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
