"""``python -m sumo_rlcf.api_benchmark [--model NAME ...] [--sizes N,N,...] [--repeats N] [--json PATH]``.

Speed, memory and agreement of the model API, ``load_model(NAME).acceleration``, on random batches of n
vehicles (``random_inputs``: ``--states traffic``, following at 0.5-3 s, or ``uniform``; a fifth without a
leader; the styled model with a style drawn per vehicle over its trained ranges), against
``reference_acceleration``, the plain float64 implementation the chunked one replaced:

* decisions per second, the fastest of ``--repeats`` timings taken in turns, with one BLAS thread
  (``threadpoolctl``; also by the process's CPU time) and with the process's default threads, for the API and
  the reference;
* peak memory allocated during one call at the largest n (``tracemalloc``), as a multiple of the inputs' size;
* the largest absolute difference to the reference, m/s^2, and how many results differ at all.

A benchmark, not a test: timings vary with what else runs on the machine.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sumo_rlcf.eval.api_benchmark import DEFAULT_SIZES, STATES, benchmark_model, report
from sumo_rlcf.model.registry import load_model


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(float(s)) for s in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of vehicle counts") from None
    if not sizes or any(n < 1 or n > 10**8 for n in sizes):
        raise argparse.ArgumentTypeError(f"vehicle counts must lie from 1 to 1e8, got {text!r}")
    return sizes


def _repeats(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        k = 0
    if k < 1:
        raise argparse.ArgumentTypeError(f"repeats must be a whole number >= 1, got {text!r}")
    return k


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sumo_rlcf.api_benchmark", description=__doc__.split("\n\n")[1])
    ap.add_argument("--model", nargs="+", default=["default"], help="shipped names or model files (default: default)")
    ap.add_argument("--sizes", type=_sizes, default=list(DEFAULT_SIZES),
                    help="vehicle counts, comma-separated (default: 100,1000,10000,100000,1000000)")
    ap.add_argument("--repeats", type=_repeats, default=5, help="timings per figure, the fastest kept (default 5)")
    ap.add_argument("--states", choices=STATES, default="traffic",
                    help="traffic: following at 0.5-3 s time gaps (default); uniform: gaps and leader speeds drawn "
                         "independently")
    ap.add_argument("--no-reference", action="store_true", help="skip timing the reference implementation")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args(argv)

    for name in args.model:
        try:
            load_model(name)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    results = []
    for name in args.model:
        results.append(benchmark_model(name, args.sizes, args.repeats, not args.no_reference, args.states))
        print(report(results[-1]), flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
