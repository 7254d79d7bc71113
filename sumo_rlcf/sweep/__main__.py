"""``python -m sumo_rlcf.sweep SWEEP.toml [--out DIR] [--workers N] [--ray auto|local|ADDRESS] [--resume]``.

Crosses the sweep file's axes into cells, runs each cell (one
``python -m sumo_rlcf.run`` or ``python -m sumo_rlcf.train``) in its own
process on a local pool of ``--workers`` or as Ray tasks, and writes into
``--out``: ``results.csv`` (and ``results.parquet`` with pyarrow), one row
per cell and mode; ``plots/``; ``cells/CELL/`` (each run's own outputs);
``logs/``; ``cells.jsonl`` (the journal ``--resume`` continues from); for
training sweeps ``best/`` (the best passing run per group of seeds).
``--benchmark`` runs the sweep on 1 and on ``--workers`` workers (``--repeat`` times) and reports
the speed-up.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import sys
import threading
import time
from pathlib import Path

from sumo_rlcf.sweep import plots
from sumo_rlcf.sweep.engine import Interrupted, check_out, make_pool, run_sweep
from sumo_rlcf.sweep.spec import Sweep, SweepError, check_runs, load_sweep
from sumo_rlcf.sweep.table import WALL_COLUMNS, atomic_write
from sumo_rlcf.util import cli
from sumo_rlcf.util.outputs import Legacy, OutputDir, OutputError

DEFAULT_OUT = Path("runs/sweeps")
BENCHMARK_TARGET = 1.8
"""Speed-up of 2 workers over 1 that ``--benchmark`` checks for."""
BENCHMARK_COMMAND = "sweep --benchmark"
BENCHMARK_LEGACY = Legacy("benchmark.json", ("benchmark.json", "[0-9]*"))
"""A benchmark folder from before the marker: ``benchmark.json`` beside the numbered passes, nothing else."""


def parser() -> argparse.ArgumentParser:
    ap = cli.Parser(prog="python -m sumo_rlcf.sweep", description=__doc__.split("\n")[0])
    ap.add_argument("sweep", type=Path, metavar="SWEEP.toml", help="the sweep file (see scenarios/6_sweeps/)")
    ap.add_argument("--out", type=Path, help=f"output folder (default {DEFAULT_OUT}/NAME)")
    ap.add_argument("--workers", type=cli.integer(ge=1), metavar="N",
                    help="cells run at once (default: this machine's CPUs; with --ray: the cluster's)")
    ap.add_argument("--ray", metavar="auto|local|ADDRESS",
                    help="run the cells as Ray tasks: 'auto' joins the running cluster, 'local' starts Ray here, "
                    "or a cluster address (needs pip install 'sumo_rlcf[cluster]')")
    ap.add_argument("--resume", action="store_true", help="continue the sweep in --out: run only the cells not done")
    ap.add_argument("--retries", type=cli.integer(ge=0), metavar="N", help="reruns of a failed cell (default: the file's, else 1)")
    ap.add_argument("--timeout", type=cli.number(gt=0, what="a number of seconds"), metavar="S", help="limit per attempt, s (default: the file's timeout_s)")
    ap.add_argument("--dry-run", action="store_true", help="check the sweep and list its cells; run nothing")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--benchmark", action="store_true",
                    help="run the whole sweep on 1 worker, then on --workers (default 2), and report the speed-up")
    ap.add_argument("--repeat", type=cli.integer(ge=1), default=1, metavar="N",
                    help="with --benchmark: alternate the two passes N times and report the median speed-up")
    return ap


def _sigterm(signum, frame) -> None:
    raise KeyboardInterrupt  # like Ctrl-C: end the running cells, keep what finished


@cli.entry
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _sigterm)
    out = args.out
    try:
        sweep = load_sweep(args.sweep)
        inputs = check_runs(sweep)
        out = (
            args.out if args.out is not None else DEFAULT_OUT / (sweep.name + ("-benchmark" if args.benchmark else ""))
        )
        if args.dry_run:
            _list(sweep)
            return 0
        if args.benchmark:
            return _benchmark(sweep, out, args, inputs)
        check_out(out, args.resume)
        pool = make_pool(args.workers, args.ray)
        res = _run(sweep, out, pool, args, inputs)
    except (SweepError, OutputError) as exc:
        return cli.error(str(exc))
    except Interrupted as exc:
        if args.benchmark:
            return cli.interrupted(f"the sweep benchmark ({exc.done} of {exc.total} cells of a pass recorded)",
                                   cli.kept(out))
        print(f"{exc}; the table has them. Continue with: --resume", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        return cli.interrupted("the sweep (python -m sumo_rlcf.sweep)", cli.kept(out))
    return _report(sweep, out, res, pool.name)


def _run(sweep: Sweep, out: Path, pool, args, inputs: dict[str, str]):
    return run_sweep(
        sweep,
        out,
        pool,
        resume=args.resume,
        retries=args.retries,
        timeout_s=args.timeout,
        progress=False if args.no_progress else None,
        inputs=inputs,
    )


def _list(sweep: Sweep) -> None:
    cells = sweep.cells()
    print(
        f"{sweep.name}: {len(cells)} {sweep.kind} cells, retries {sweep.retries}, timeout {sweep.timeout_s or 'none'}"
    )
    for c in cells:
        print(f"  {c.index:4d}  {c.slug}")


def _report(sweep: Sweep, out: Path, res, backend: str) -> int:
    paths, notes = plots.draw(sweep, res.rows, out)
    for w in res.warnings + notes:
        print(f"warning: {w}", file=sys.stderr)
    n = len(res.cells)
    failed = res.failed
    print(
        f"{sweep.name}: {n} cells, {n - len(failed)} ok, {len(failed)} failed; "
        f"{res.ran} run now ({backend}), {res.reused} from an earlier run; {res.wall_s:.1f} s"
    )
    for r in failed:
        print(f"  FAILED {r.cell} after {r.attempts} attempt(s): {r.error}")
    parquet = out / "results.parquet"
    print(f"table: {out / 'results.csv'}" + (f", {parquet}" if parquet.is_file() else " (no pyarrow: no Parquet)"))
    for p in paths:
        print(f"plot: {p}")
    if sweep.kind == "train":
        best = [r for r in res.rows if r.get("best")]
        for r in best:
            print(f"best: {r['cell']} (seed {r.get('seed', '?')}, gate score {r.get('gate.score')}) -> {out / 'best'}")
        if not best:
            print("best: no run passed the gate; nothing kept")
    return 1 if failed else 0


def _busy_cpu_s() -> float | None:
    """Non-idle CPU time of the whole machine so far, s (Linux ``/proc/stat``; ``None`` elsewhere)."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return None
    return (sum(v) - v[3] - v[4]) / os.sysconf("SC_CLK_TCK")


def _own_cpu_s() -> float:
    """CPU time of this process and of the commands it ran (the cells and their simulations), s."""
    import resource  # POSIX only, and only the benchmark counts CPU time

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _benchmark(sweep: Sweep, out: Path, args, inputs: dict[str, str]) -> int:
    """The same cells on 1 worker and on N (default 2), ``--repeat`` times in turn; wall times, the speed-up of
    each repetition and their median, how busy other processes kept the machine, whether the tables agree."""
    n_workers = args.workers or 2
    folder = OutputDir(out, BENCHMARK_COMMAND, BENCHMARK_LEGACY)
    args.resume = False
    with folder.writing() as tmp:
        return _benchmark_into(tmp, out, sweep, args, inputs, n_workers)


def _benchmark_into(tmp: Path, out: Path, sweep: Sweep, args, inputs: dict[str, str], n_workers: int) -> int:
    """The benchmark's passes and ``benchmark.json`` into ``tmp``, which becomes ``out``."""
    passes, tables = [], []
    for rep in range(1, args.repeat + 1):
        for w in (1, n_workers):
            pool = make_pool(w, args.ray)
            load = os.getloadavg()
            busy0, ours0 = _busy_cpu_s(), _own_cpu_s()
            t0 = time.perf_counter()
            res = _run(sweep, tmp / f"{rep}" / f"{w}-worker{'s' if w > 1 else ''}", pool, args, inputs)
            wall = time.perf_counter() - t0
            others = None
            if busy0 is not None and not args.ray:  # Ray's workers are not our children: their CPU is not ours
                others = max(0.0, (_busy_cpu_s() - busy0 - (_own_cpu_s() - ours0)) / wall)
            passes.append({"repeat": rep, "workers": w, "wall_s": round(wall, 2), "load_before": round(load[0], 2),
                           "other_processes_cpus": None if others is None else round(others, 2),
                           "failed": len(res.failed)})
            tables.append([{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in res.rows])
            busy = "" if others is None else f", other processes used {others:.2f} of {os.cpu_count()} CPUs meanwhile"
            print(
                f"[{rep}] {len(res.cells)} cells on {w} worker(s): {wall:.1f} s (load average before {load[0]:.2f}{busy})"
            )
    ratios = [a["wall_s"] / b["wall_s"] for a, b in zip(passes[0::2], passes[1::2])]
    ratio = statistics.median(ratios)
    same = all(t == tables[0] for t in tables)
    result = {
        "sweep": str(sweep.path),
        "cells": len(sweep.cells()),
        "backend": "ray" if args.ray else "local",
        "cpus": os.cpu_count(),
        "passes": passes,
        "speedups": [round(r, 3) for r in ratios],
        "speedup": round(ratio, 3),
        "target": BENCHMARK_TARGET,
        "target_met": ratio >= BENCHMARK_TARGET,
        "tables_equal_except_wall_times": same,
        "when": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    atomic_write(tmp / "benchmark.json", (json.dumps(result, indent=1) + "\n").encode())
    verdict = "met" if result["target_met"] else "MISSED"
    each = f" (each: {', '.join(f'{r:.2f}x' for r in ratios)})" if len(ratios) > 1 else ""
    print(
        f"speed-up {n_workers} workers over 1: {'median ' if len(ratios) > 1 else ''}{ratio:.2f}x{each} "
        f"(target >= {BENCHMARK_TARGET}x: {verdict}); tables equal except wall times: {'yes' if same else 'NO'}; "
        f"{os.cpu_count()} CPUs -> {out / 'benchmark.json'}"
    )
    return 0 if same and not any(p["failed"] for p in passes) else 1


if __name__ == "__main__":
    sys.exit(main())
