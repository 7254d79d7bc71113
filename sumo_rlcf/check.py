"""``python -m sumo_rlcf.check [default|T1.0|T2.0|PATH ...] [--out DIR] [--data DIR]``.

Runs the quality gate on models: 1000 fresh OU episodes, the section 5.1
external-leader scenario, the time gap behind smooth synthetic leaders and
behind the measured NGSIM lead cars (where ``--data`` holds them). Prints the
verdict, writes ``gate_NAME.json`` and ``external_leader_NAME.png`` into
``--out``, and exits non-zero if any model fails.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sumo_rlcf.check", description=__doc__)
    ap.add_argument("models", nargs="*", default=["default"], help="shipped names or model files (default: default)")
    ap.add_argument("--out", type=Path, help="write gate JSON and the external-leader plot here")
    ap.add_argument("--data", type=Path, help="measured data directory (default: ../shared/data)")
    args = ap.parse_args(argv)
    from sumo_rlcf import load_model
    from sumo_rlcf.gate import external_leader_run, full_gate
    from sumo_rlcf.plots import external_leader
    from sumo_rlcf.policy import limit_blas_threads

    limit_blas_threads(1)

    ok = True
    for name in args.models:
        try:
            model = load_model(name)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        result = full_gate(model, args.data)
        ok &= result.passed
        print(f"{name}: {result.summary()}")
        if args.out:
            args.out.mkdir(parents=True, exist_ok=True)
            label = Path(name).stem
            (args.out / f"gate_{label}.json").write_text(json.dumps(result.to_dict(), indent=1))
            t, lv, tr = external_leader_run(model.acceleration, model.params.dt)
            external_leader(t, lv, tr.speed[0], tr.gap[0], tr.accel[0], model.params,
                            args.out / f"external_leader_{label}.png", f"{label}: response to an external leader")
    if args.out:
        print(f"wrote {args.out}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
