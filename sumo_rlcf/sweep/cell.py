"""One attempt at one cell: the project's own command in a fresh process, with a time limit.

A SUMO cell is ``python -m sumo_rlcf.run SCENARIO --out CELL ...`` (libsumo:
one simulation per process; the command runs its simulations in child
processes of its own), a training cell ``python -m sumo_rlcf.train KIND
--config ... --out CELL``. The attempt runs in its own process group, so a
time-out or an interrupt ends the command and every process it started.

:func:`attempt` is what a local worker thread or a Ray task executes: plain
data in (:class:`Job`), plain data out, so it runs the same on any node. It
returns the small files the table and the best-run choice need (metrics,
training log, policy), so the driver has them even when the cell ran on
another machine.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""One CPU per cell: BLAS and torch threads limited to one, so N cells use N cores."""
KILL_GRACE_S = 5.0
POLL_S = 0.1
RESULT_FILES = {
    "sumo": ("metrics.json", "idm/metrics.json"),
    "train": ("train_log.json", "policy.safetensors"),
}


@dataclass
class Job:
    """Everything an attempt needs, picklable."""

    kind: str
    command: list[str]
    """argv after ``python``."""
    cell_dir: str
    log_path: str
    cwd: str
    timeout_s: float | None = None
    attempt: int = 1


@dataclass
class Outcome:
    ok: bool
    error: str | None
    wall_s: float
    files: dict[str, bytes] = field(default_factory=dict)
    """Result files of the cell (paths relative to its folder) and their bytes."""
    node: str = ""


class Stopped(Exception):
    """The sweep is being interrupted: the attempt was ended, not failed."""


def attempt(job: Job, stop=None) -> Outcome:
    """Run the command once; ``stop`` (a ``threading.Event``) ends it early (:class:`Stopped`)."""
    if not Path(job.cwd).is_dir():
        return Outcome(
            False,
            f"folder {job.cwd} does not exist on {socket.gethostname()}: every node needs the repository at the same path",
            0.0,
            node=socket.gethostname(),
        )
    cell = Path(job.cell_dir)
    if cell.exists():
        shutil.rmtree(cell)  # a former attempt's leftovers: the command writes a fresh folder
    cell.parent.mkdir(parents=True, exist_ok=True)
    log = Path(job.log_path)
    log.parent.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    for var in THREAD_VARS:
        env[var] = "1"
    env["PYTHONUNBUFFERED"] = "1"
    t0 = time.perf_counter()
    with log.open("w") as out:
        out.write(f"# attempt {job.attempt}: {sys.executable} {' '.join(job.command)}\n")
        out.flush()
        proc = subprocess.Popen(
            [sys.executable, *job.command],
            cwd=job.cwd,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        deadline = None if job.timeout_s is None else t0 + job.timeout_s
        try:
            while True:
                try:
                    rc = proc.wait(timeout=POLL_S)
                    break
                except subprocess.TimeoutExpired:
                    pass
                if stop is not None and stop.is_set():
                    _end(proc)
                    raise Stopped()
                if deadline is not None and time.perf_counter() > deadline:
                    _end(proc)
                    wall = time.perf_counter() - t0
                    return Outcome(False, f"timed out after {job.timeout_s:g} s", wall, node=socket.gethostname())
        except BaseException:  # an interrupt, a Ray cancel: end the command with us
            _end(proc)
            raise
    wall = time.perf_counter() - t0
    ok = rc == 0 or (job.kind == "train" and rc == 1 and (cell / "train_log.json").is_file())  # 1: gate not passed
    files = {}
    if ok:
        for name in RESULT_FILES[job.kind]:
            if (cell / name).is_file():
                files[name] = (cell / name).read_bytes()
        if job.kind == "sumo" and "metrics.json" not in files:
            ok, error = False, "the run wrote no metrics.json"
    error = None if ok else _error_line(log, rc)
    return Outcome(ok, error, wall, files, socket.gethostname())


def _end(proc: subprocess.Popen) -> None:
    """SIGTERM to the command's process group (the run cleans up its partial output), SIGKILL if it lingers."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        proc.wait()
        return
    deadline = time.monotonic() + KILL_GRACE_S
    while time.monotonic() < deadline:
        if proc.poll() is not None and not _group_alive(proc.pid):
            return
        time.sleep(0.05)
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _error_line(log: Path, rc: int) -> str:
    """The command's own one-line error (``error: ...``, ``NAME: FAILED: ...``), else its last line."""
    lines = [
        ln.strip() for ln in log.read_text(errors="replace").splitlines() if ln.strip() and not ln.startswith("# ")
    ]
    for ln in reversed(lines):
        if ln.startswith("error: "):
            return ln[len("error: ") :]
        if ": FAILED: " in ln:
            return ln.split(": FAILED: ", 1)[1]
    tail = lines[-1] if lines else "no output"
    if rc < 0:
        return f"killed by signal {-rc} ({tail})"
    return f"exit status {rc}: {tail}"
