"""Running a sweep's cells on a local pool or on Ray, with retries, a journal and ``--resume``.

The driver keeps at most ``workers`` attempts in flight. An attempt that
fails or times out is queued again until the sweep's ``retries`` are used
up; then the cell is recorded with its error, and the others go on. Every
finished cell is appended to ``cells.jsonl`` (flushed and synced) and the
table is rewritten (atomically) as cells finish, so an interrupted sweep
loses only the cells that were running; ``--resume`` reads the journal and
runs only the cells without a successful record (cells are recognised by a
hash of their options, so a sweep file extended by more values reruns
nothing it already has).

Backends: :class:`LocalPool` (threads, each waiting on one command process)
and :class:`RayPool` (each attempt a Ray task with one CPU, on any node of a
cluster). Both execute :func:`sumo_rlcf.sweep.cell.attempt` on the same
command line, so the same seeds give the same table.
"""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path

from tqdm import tqdm

from sumo_rlcf.eval.gate import GateResult
from sumo_rlcf.sweep import table
from sumo_rlcf.sweep.cell import Job, Outcome, Stopped, attempt
from sumo_rlcf.sweep.spec import Cell, Sweep, SweepError, check_runs, policy_argument
from sumo_rlcf.util.outputs import OutputError, check_parent

JOURNAL = "cells.jsonl"
RESULTS = "results"
LOCK = ".sweep.lock"
TABLE_EVERY_S = 2.0
"""Shortest interval between two table rewrites while cells finish (the journal is written at once)."""


@dataclass
class Record:
    """What became of one cell (a line of the journal)."""

    key: str
    cell: str
    status: str
    """``ok`` or ``failed``."""
    attempts: int
    error: str | None
    cell_wall_s: float
    rows: list[dict] = field(default_factory=list)
    node: str = ""
    inputs: str = ""
    """Fingerprint of the input files the cell ran with (:func:`sumo_rlcf.sweep.spec.check_runs`)."""


class Interrupted(Exception):
    def __init__(self, done: int, total: int) -> None:
        super().__init__(f"interrupted: {done} of {total} cells recorded")
        self.done, self.total = done, total


# -- backends ------------------------------------------------------------------------------------------------------
class LocalPool:
    """``workers`` threads on this machine, each running one command process at a time."""

    name = "local"

    def __init__(self, workers: int) -> None:
        self.capacity = workers
        self._stop = threading.Event()
        self._pool = ThreadPoolExecutor(workers, thread_name_prefix="sweep-cell")

    def submit(self, job: Job) -> Future:
        return self._pool.submit(attempt, job, self._stop)

    def close(self, cancel: bool = False) -> None:
        if cancel:
            self._stop.set()
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayPool:
    """Each attempt a Ray task of one CPU. ``address``: ``local`` (start Ray here), ``auto`` or a cluster address."""

    name = "ray"

    def __init__(self, address: str, workers: int | None) -> None:
        try:
            import ray  # an optional extra (cluster), only for --ray
        except ImportError:
            raise SweepError("--ray needs Ray, an optional extra: pip install 'sumo_rlcf[cluster]'") from None
        self._ray = ray
        self._owned = False
        if not ray.is_initialized():
            kw = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
            try:
                if address == "local":
                    ray.init(num_cpus=workers or os.cpu_count(), **kw)
                else:
                    ray.init(address=address, **kw)
            except (ConnectionError, ValueError, RuntimeError) as exc:
                raise SweepError(f"--ray {address}: cannot connect to Ray ({str(exc).splitlines()[0]})") from None
            self._owned = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.capacity = workers or max(cpus, 1)
        self._remote = ray.remote(num_cpus=1, max_retries=0)(attempt)
        self._refs: dict[Future, object] = {}

    def submit(self, job: Job) -> Future:
        ref = self._remote.remote(job)
        fut = ref.future()
        self._refs[fut] = ref
        fut.add_done_callback(lambda f: self._refs.pop(f, None))
        return fut

    def close(self, cancel: bool = False) -> None:
        if cancel:
            for ref in list(self._refs.values()):
                self._ray.cancel(ref)  # KeyboardInterrupt in the task: it ends its command
            deadline = time.monotonic() + 10.0
            while self._refs and time.monotonic() < deadline:
                time.sleep(0.1)
        if self._owned:
            self._ray.shutdown()


def make_pool(workers: int | None, ray: str | None):
    if workers is not None and workers < 1:
        raise SweepError(f"--workers must be at least 1, got {workers}")
    if ray is None:
        return LocalPool(workers or os.cpu_count() or 1)
    return RayPool(ray, workers)


# -- the output folder ---------------------------------------------------------------------------------------------
def check_out(out: Path, resume: bool) -> None:
    """Refuse an output folder that is not ours, or an earlier sweep's without ``--resume``, and the places no
    command writes (``util.outputs.check_parent``: ``.``, ``..``, the home folder, a file, ...). A sweep's folder is
    written as it goes (``--resume`` continues it), so its journal, not ``util.outputs.MARKER``, marks it."""
    try:
        check_parent(out)
    except OutputError as exc:
        raise SweepError(str(exc)) from None
    if not out.exists():
        return
    journal = (out / JOURNAL).is_file()
    if journal and not resume:
        raise SweepError(f"--out {out} holds a sweep already: continue it with --resume, or choose another folder")
    if not journal and any(p.name != LOCK for p in out.iterdir()):
        raise SweepError(f"--out {out} exists and is not a sweep's output: choose another folder")


class Lock:
    """One sweep at a time writes a folder."""

    def __init__(self, out: Path) -> None:
        self.path = out / LOCK

    def __enter__(self):
        try:
            pid = int(self.path.read_text())
            os.kill(pid, 0)
            raise SweepError(
                f"another sweep (pid {pid}) is writing {self.path.parent} (if it is not one, remove {self.path})"
            )
        except (FileNotFoundError, ValueError, ProcessLookupError):
            pass
        except PermissionError:
            raise SweepError(f"another sweep is writing {self.path.parent}") from None
        self.path.write_text(str(os.getpid()))
        return self

    def __exit__(self, *exc) -> None:
        self.path.unlink(missing_ok=True)


def load_journal(out: Path) -> tuple[dict[str, Record], int]:
    """Last record of every cell in the journal, and how many lines were unreadable (a line cut by a kill)."""
    path = out / JOURNAL
    records, bad = {}, 0
    if not path.is_file():
        return records, bad
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        try:
            r = Record(**json.loads(line))
        except (json.JSONDecodeError, TypeError):
            bad += 1
            continue
        records[r.key] = r
    return records, bad


def _journalled(out: Path, rec: Record) -> bool:
    """Is ``rec`` the journal's (readable) last record of its cell?"""
    last = load_journal(out)[0].get(rec.key)
    return last is not None and asdict(last) == json.loads(json.dumps(asdict(rec), sort_keys=True))


def _append(out: Path, rec: Record) -> None:
    with (out / JOURNAL).open("a") as f:
        f.write(json.dumps(asdict(rec), sort_keys=True) + "\n")
        f.flush()
        os.fsync(f.fileno())


# -- jobs ----------------------------------------------------------------------------------------------------------
def command(sweep: Sweep, cell: Cell, cell_dir: Path) -> list[str]:
    """The project command a cell runs (argv after ``python``)."""
    o = cell.options
    if sweep.kind == "train":
        cmd = ["-m", "sumo_rlcf.train", o["train"], "--config", str(sweep.resolve(o["config"]))]
        cmd += ["--out", str(cell_dir), "--no-progress"]
        if "seed" in o:
            cmd += ["--seed", str(o["seed"])]
        if "steps" in o:
            cmd += ["--steps", str(o["steps"])]
        if "free_policy" in o:
            cmd += ["--free-policy", policy_argument(sweep, o["free_policy"])]
        return cmd
    cmd = ["-m", "sumo_rlcf.run", str(sweep.resolve(o["scenario"])), "--out", str(cell_dir)]
    cmd += ["--seed", str(o["seed"]), "--trajectory-period", repr(o["trajectory_period"])]
    if "policy" in o:
        cmd += ["--policy", policy_argument(sweep, o["policy"])]
    if "control" in o:
        cmd += ["--control", *o["control"]]
    if "end" in o:
        cmd += ["--end", repr(o["end"])]
    if "rl_share" in o:
        cmd += ["--rl-share", repr(o["rl_share"])]
    if "demand" in o:
        cmd += ["--scale", repr(o["demand"])]
    if o.get("compare_idm"):
        cmd.append("--compare-idm")
    return cmd


def _job(sweep: Sweep, cell: Cell, out: Path, n: int, timeout_s: float | None) -> Job:
    cell_dir = out / "cells" / cell.slug
    return Job(
        sweep.kind,
        command(sweep, cell, cell_dir),
        str(cell_dir),
        str(out / "logs" / f"{cell.slug}.attempt{n}.log"),
        str(Path.cwd()),
        timeout_s,
        n,
    )


# -- the run -------------------------------------------------------------------------------------------------------
@dataclass
class Result:
    cells: list[Cell]
    records: dict[str, Record]
    rows: list[dict]
    reused: int
    """Cells taken from the journal (``--resume``)."""
    ran: int
    wall_s: float
    warnings: list[str] = field(default_factory=list)

    @property
    def failed(self) -> list[Record]:
        return [self.records[c.key] for c in self.cells if c.key in self.records and self.records[c.key].status != "ok"]


def run_sweep(
    sweep: Sweep,
    out: Path,
    pool,
    resume: bool = False,
    retries: int | None = None,
    timeout_s: float | None = None,
    progress: bool | None = None,
    inputs: dict[str, str] | None = None,
) -> Result:
    """Run every cell not yet recorded as ok; write the journal, the table and the cells' files into ``out``.

    ``inputs``: the cells' input fingerprints (default: :func:`check_runs`, which also checks the sweep); a
    recorded cell whose inputs changed is run again. ``progress``: ``None`` shows the bar on a terminal only.
    Raises :class:`Interrupted` (after recording what finished) on Ctrl-C.
    """
    inputs = check_runs(sweep) if inputs is None else inputs
    retries = sweep.retries if retries is None else retries
    timeout_s = sweep.timeout_s if timeout_s is None else timeout_s
    cells = sweep.cells()
    out.mkdir(parents=True, exist_ok=True)
    with Lock(out):
        table.atomic_write(out / "sweep.toml", sweep.text.encode())
        warnings = []
        known, bad = load_journal(out) if resume else ({}, 0)
        if bad:
            warnings.append(f"{bad} unreadable line(s) in {out / JOURNAL} (a cell cut off by the interruption): rerun")
        records = {c.key: known[c.key] for c in cells if c.key in known and known[c.key].status == "ok"}
        stale = [k for k, r in records.items() if r.inputs != inputs[k]]
        if stale:
            warnings.append(
                f"{len(stale)} finished cell(s) run again: their input files (scenario, model or config) changed"
            )
            for k in stale:
                del records[k]
        reused = len(records)
        todo = deque(c for c in cells if c.key not in records)
        tries: dict[str, int] = {}
        in_flight: dict[Future, Cell] = {}
        t0 = time.perf_counter()
        last_table = 0.0
        appending: Record | None = None  # a record on its way into the journal (an interruption may fall in between)
        show = None if progress is None else not progress  # tqdm: disable=None shows only on a terminal
        bar = tqdm(total=len(cells), initial=reused, unit="cell", desc=sweep.name, disable=show)
        try:
            while todo or in_flight:
                while todo and len(in_flight) < pool.capacity:
                    c = todo.popleft()
                    tries[c.key] = tries.get(c.key, 0) + 1
                    in_flight[pool.submit(_job(sweep, c, out, tries[c.key], timeout_s))] = c
                done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for fut in done:
                    c = in_flight.pop(fut)
                    res = _outcome(fut)
                    if not res.ok and tries[c.key] <= retries:
                        todo.append(c)
                        continue
                    rec = _record(sweep, c, res, tries[c.key], out, inputs[c.key])
                    appending = rec
                    _append(out, rec)
                    records[c.key] = rec
                    appending = None
                    bar.update(1)
                    n_failed = sum(1 for r in records.values() if r.status != "ok")
                    if n_failed:
                        bar.set_postfix(failed=n_failed)
                if time.perf_counter() - last_table > TABLE_EVERY_S:
                    write_table(sweep, cells, records, out)
                    last_table = time.perf_counter()
        except BaseException as exc:
            pool.close(cancel=True)
            bar.close()
            if appending is not None and _journalled(out, appending):
                records[appending.key] = appending  # in the journal just before the interruption: in the table too
            write_table(sweep, cells, records, out)
            if isinstance(exc, KeyboardInterrupt):
                raise Interrupted(len(records), len(cells)) from None
            raise
        pool.close()
        bar.close()
        rows = write_table(sweep, cells, records, out, final=True)
        return Result(cells, records, rows, reused, len(cells) - reused, time.perf_counter() - t0, warnings)


def _outcome(fut: Future) -> Outcome:
    try:
        return fut.result()
    except Stopped:
        raise KeyboardInterrupt from None
    except Exception as exc:  # noqa: BLE001 - a Ray task that died (node lost, worker killed): a failed attempt like any other
        return Outcome(
            False, f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1] if str(exc).strip() else ''}", 0.0
        )


def _record(sweep: Sweep, cell: Cell, res: Outcome, tries: int, out: Path, inputs: str) -> Record:
    rows = []
    if res.ok:
        folder = out / "cells" / cell.slug
        for name, data in res.files.items():  # from another node: keep the results here too
            if not (folder / name).is_file():
                table.atomic_write(folder / name, data)
        try:
            rows = table.sumo_rows(res.files) if sweep.kind == "sumo" else table.train_rows(res.files)
        except (ValueError, KeyError) as exc:
            res = Outcome(False, f"unreadable results: {exc}", res.wall_s, node=res.node)
    return Record(
        cell.key,
        cell.slug,
        "ok" if res.ok else "failed",
        tries,
        res.error,
        round(res.wall_s, 3),
        rows,
        res.node,
        inputs,
    )


def _option_text(v):
    return ";".join(v) if isinstance(v, list) else v


def table_rows(sweep: Sweep, cells: list[Cell], records: dict[str, Record]) -> list[dict]:
    """The table in cell order (then mode): options, sweep columns, metrics; cells not recorded left out."""
    rows = []
    for c in cells:
        rec = records.get(c.key)
        if rec is None:
            continue
        base = {"cell": rec.cell, **{k: _option_text(v) for k, v in c.options.items()}}
        status = {"status": rec.status, "attempts": rec.attempts, "cell_wall_s": rec.cell_wall_s}
        status.update({"error": rec.error or "", "out": f"cells/{rec.cell}"})
        for r in rec.rows or [{}]:
            row = {**base, **({"mode": r.get("mode", "")} if sweep.kind == "sumo" else {}), **status}
            row.update({k: v for k, v in r.items() if k not in row})
            rows.append(row)
    return rows


def write_table(
    sweep: Sweep, cells: list[Cell], records: dict[str, Record], out: Path, final: bool = False
) -> list[dict]:
    rows = table_rows(sweep, cells, records)
    if sweep.kind == "train":
        mark_best(sweep, cells, records, rows, out if final else None)
    cols = table.columns(rows, sweep.option_names)
    if sweep.kind == "train":
        cols = [c for c in cols if c != "mode"]
    table.write_csv(out / f"{RESULTS}.csv", rows, cols)
    if final:
        table.write_parquet(out / f"{RESULTS}.parquet", rows, cols)
    return rows


def mark_best(sweep: Sweep, cells: list[Cell], records: dict[str, Record], rows: list[dict], out: Path | None) -> None:
    """Per group of cells differing only in their seed: the run whose best checkpoint ranks first by the gate
    (:meth:`sumo_rlcf.eval.gate.GateResult.key`), among those that passed it; ``out``: copy its policy to ``best/``."""

    by_cell = {c.slug: c for c in cells}
    best: dict[str, tuple] = {}
    for r in rows:
        r["best"] = False
        if r["status"] != "ok" or r.get("gate.passed") is not True:
            continue
        g = GateResult(
            True,
            {k[len("gate.check.") :]: v for k, v in r.items() if k.startswith("gate.check.")},
            {
                k[len("gate.") :]: v
                for k, v in r.items()
                if k.startswith("gate.") and k.count(".") == 1 and k != "gate.passed"
            },
            advisories={k[len("gate.advisory.") :]: v for k, v in r.items() if k.startswith("gate.advisory.")},
        )
        group = by_cell[r["cell"]].group
        if group not in best or g.key() > best[group][0]:
            best[group] = (g.key(), r)
    for _, r in best.values():
        r["best"] = True
    if out is None:
        return
    groups = {c.group for c in cells}
    target_root = out / "best"
    if target_root.exists():
        shutil.rmtree(target_root)
    for group, (_, r) in best.items():
        src = out / r["out"] / "policy.safetensors"
        if not src.is_file():
            continue
        dest = target_root if len(groups) == 1 else target_root / group
        table.atomic_write(dest / "policy.safetensors", src.read_bytes())
        info = {k: v for k, v in r.items() if not k.startswith("gate.check.")}
        table.atomic_write(dest / "best.json", (json.dumps(info, indent=1, default=str) + "\n").encode())
