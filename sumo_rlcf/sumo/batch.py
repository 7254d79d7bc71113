"""Running scenarios as a user asks for them: checks first, one simulation per process, outputs all or nothing.

Every scenario and every output folder is checked before any simulation
starts. Each simulation runs in a fresh process (libsumo holds one simulation
per process); ``jobs`` of them at a time. Output folders follow
``sumo_rlcf.outputs``: a scenario's outputs are written into a hidden
temporary folder beside its ``--out`` and renamed into place only when
everything is written, so a failed or interrupted run leaves nothing
half-written, and an existing folder is replaced only when it is an earlier
run's output holding nothing else.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import threading
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field, replace
from pathlib import Path

from tqdm import tqdm

from sumo_rlcf.core.data import load_canonical
from sumo_rlcf.sumo import plots
from sumo_rlcf.sumo.adapter import SumoError
from sumo_rlcf.sumo.runner import Prepared, RunOptions, prepare, simulate
from sumo_rlcf.sumo.scenario import ScenarioError
from sumo_rlcf.util.outputs import Legacy, OutputDir, OutputFile, check_parent
from sumo_rlcf.util.workers import worker_signals

DEFAULT_OUT = Path("runs")
COMMAND = "run"
"""The name in the output folders' marker (``sumo_rlcf.outputs``)."""
LEGACY = Legacy(
    "metrics.json",
    ("metrics.json", "trajectories.csv", "comparison.json", "sumo.log", "*.png", "idm", "idm/metrics.json",
     "idm/trajectories.csv", "idm/sumo.log", "idm/idm_vtypes.add.xml", "idm/*.png"),
)
"""A run's folder from before the marker: ``metrics.json`` and nothing but the files a run writes."""
SPREAD_MIN_VEHICLES = 10
"""From this many vehicles on the road, the speed spread across them is worth a plot."""
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def single_threaded_blas():
    """Child processes started inside get one BLAS thread.

    The policies multiply (n, 32) by (32, 32) matrices; OpenBLAS's threads
    make that 100x slower (8 ms instead of 0.05 ms for n = 1000 on 2 busy
    cores). The variables must be set before numpy loads, so only for
    children; the parent's environment is restored afterwards.
    """
    saved = {k: os.environ.get(k) for k in BLAS_THREAD_VARS}
    os.environ.update({k: "1" for k in BLAS_THREAD_VARS})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@dataclass
class ScenarioReport:
    """What became of one scenario."""

    scenario: str
    out_dir: Path
    metrics: dict | None = None
    idm_metrics: dict | None = None
    error: str | None = None
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> str:
        if self.error:
            return f"{self.scenario}: FAILED: {self.error}"
        parts = [f"{self.scenario}: {_one_line(self.metrics)}"]
        if self.idm_metrics:
            parts.append(f"  IDM: {_one_line(self.idm_metrics)}")
        parts.append(f"  -> {self.out_dir}")
        return "\n".join(parts)


def _one_line(m: dict) -> str:
    def num(x, unit, fmt=".2f"):
        return "n/a" if x is None else f"{x:{fmt}} {unit}"

    text = (
        f"{m['controlled_vehicles']} selected vehicles, {m['collisions']} collisions, min gap {num(m['min_gap'], 'm')}, "
        f"min TTC {num(m['min_ttc'], 's')}, mean speed {num(m['mean_speed'], 'm/s')}, wall {m['wall_s']:.1f} s"
    )
    if m.get("red_light_violations") or m.get("teleports"):
        text += f", {m['red_light_violations']} red-light entries, {m['teleports']} teleports"
    if m.get("trips"):
        text += f", {m['arrived']} arrived, mean travel time {num(m['mean_travel_time'], 's', '.1f')}"
    flows = [
        f"{e} {d['sustained_flow_vph']:.0f}" for e, d in m["sections"].items() if d["sustained_flow_vph"] is not None
    ]
    if flows:
        text += ", sustained flow (veh/h): " + ", ".join(flows)
    return text


def output_dirs(paths: list[Path], out: Path | None) -> list[Path]:
    """One scenario: ``--out`` itself (default ``runs/NAME``); several: ``--out/NAME`` each."""
    names = [p.stem for p in paths]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ScenarioError(f"several scenarios are named {dup}: run them separately or rename the .sumocfg files")
    if len(paths) == 1:
        return [out if out is not None else DEFAULT_OUT / names[0]]
    return [(out if out is not None else DEFAULT_OUT) / n for n in names]


def _is_summary(path: Path) -> bool:
    """Is ``path`` a ``summary.json`` an earlier run of several scenarios wrote?"""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and all(
        isinstance(v, dict) and {"out", "error", "rl", "idm"} <= set(v) for v in data.values()
    )


def check_outputs(paths: list[Path], out: Path | None) -> tuple[list[OutputDir], OutputFile | None]:
    """Every output of a run, checked (``sumo_rlcf.outputs``; raises its ``OutputError``): one folder per
    scenario and, with several, ``summary.json`` beside them."""
    finals = output_dirs(paths, out)
    if len(paths) > 1:
        check_parent(out if out is not None else DEFAULT_OUT)
    dirs = [OutputDir(f, COMMAND, LEGACY) for f in finals]
    summary = None
    if len(paths) > 1:
        summary = OutputFile((out if out is not None else DEFAULT_OUT) / "summary.json", COMMAND, _is_summary,
                             what="the summary.json of an earlier run of several scenarios")
    return dirs, summary


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during the simulations: ``written`` the scenarios' folders already in place, ``unfinished``
    the names of the others, ``kept`` what became of their folders, in words (nothing of theirs is written)."""

    def __init__(self, written: list[Path], unfinished: list[str], kept: list[str]) -> None:
        super().__init__(f"{len(unfinished)} scenario(s) unfinished")
        self.written, self.unfinished, self.kept = written, unfinished, kept


def _worker_init() -> None:
    """A simulation process: Ctrl-C is the parent's to handle (``workers.worker_signals``), and tqdm's lock is a
    thread lock, so a worker ended by an interrupt leaves no multiprocessing semaphore behind (the resource
    tracker would warn about each)."""
    worker_signals()
    tqdm.set_lock(threading.RLock())


def _stop_workers(pool: ProcessPoolExecutor, futures) -> None:
    """End the simulations still running (their workers ignore Ctrl-C: the parent decides); the pool's own
    shutdown then finds them gone instead of waiting for them."""
    for f in futures:
        f.cancel()
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        with suppress(Exception):
            proc.terminate()


def _worker(prep: Prepared, mode: str, out_dir: str, options: RunOptions) -> dict:
    """Runs in a child process; returns the result, or ``{'error': message}``."""
    folder = Path(out_dir)
    try:
        return simulate(prep, mode, folder, options, capture_log=True)
    except (SumoError, ScenarioError, ValueError) as exc:
        return {"error": _sumo_error(folder / "sumo.log") or str(exc).splitlines()[0]}


def _sumo_error(log: Path) -> str | None:
    """SUMO's own first error line, which says more than libsumo's exception."""
    if not log.is_file():
        return None
    for line in log.read_text(errors="replace").splitlines():
        if line.startswith("Error:"):
            return line[len("Error:") :].strip()
    return None


def _json(obj):
    """numpy scalars to Python, inf / NaN to ``None`` (JSON has neither)."""
    if isinstance(obj, dict):
        return {str(k): _json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(_json(data), indent=1, allow_nan=False) + "\n")


def measured_followers(metrics: dict) -> list[dict]:
    """The recorded followers of a scripted leader whose CSV is canonical (``speed_1, gap_1, ...``), on the run's clock.

    Follower k of the recording is drawn beside the k-th selected vehicle.
    """
    for m in metrics["vehicles"].values():
        path = m.get("profile_file")
        if m["role"] != "profile" or not path:
            continue
        header = Path(path).read_text().split("\n", 1)[0].split(",")
        if "speed_1" not in header:
            continue
        try:
            rec = load_canonical(path)
        except ValueError:
            return []
        t = m["depart"] + rec.time - rec.time[0]
        return [{"time": t, "speed": rec.speed[k], "gap": rec.gap[k - 1]} for k in range(1, rec.speed.shape[0])]
    return []


def _write_run(folder: Path, res: dict, title: str) -> None:
    _write_json(folder / "metrics.json", res["metrics"])
    s = res["series"]
    plots.platoon(s, folder / "platoon.png", title, measured_followers(res["metrics"]))
    plots.accel_variance(res["metrics"], s["order"], folder / "accel_variance.png", f"{title}: acceleration variance")
    plots.flow(s, folder / "flow.png", f"{title}: flow at the induction loops")
    if "spread" in s and s["spread"]["n"].max() >= SPREAD_MIN_VEHICLES:
        plots.speed_spread(s, folder / "speed_spread.png", f"{title}: speed across all vehicles")


def _finish(prep: Prepared, out: OutputDir, results: dict[str, dict], report: ScenarioReport) -> None:
    name = prep.scenario.name
    tmp = out.tmp
    rl = results["rl"]
    _write_run(tmp, rl, f"{name} (RL)")
    report.metrics = rl["metrics"]
    if "idm" in results:
        idm = results["idm"]
        _write_run(tmp / "idm", idm, f"{name} (IDM)")
        report.idm_metrics = idm["metrics"]
        keys = ["collisions", "red_light_violations", "teleports", "arrived", "mean_travel_time", "mean_time_loss",
                "mean_speed", "max_junction_standing_s", "max_crossing_standing_s", "min_gap", "min_ttc", "mean_accel_std", "max_peak_jerk"]
        summary = {k: {"rl": rl["metrics"][k], "idm": idm["metrics"][k]} for k in keys}
        for sec in rl["metrics"]["sections"]:
            for k in ("sustained_flow_vph", "max_flow_5min_vph", "flow_vph"):
                summary[f"{sec}.{k}"] = {
                    "rl": rl["metrics"]["sections"][sec][k],
                    "idm": idm["metrics"]["sections"][sec][k],
                }
        _write_json(
            tmp / "comparison.json",
            {
                "scenario": str(prep.scenario.path),
                "wall_s": {"rl": rl["metrics"]["wall_s"], "idm": idm["metrics"]["wall_s"]},
                "summary": summary,
                "rl": rl["metrics"],
                "idm": idm["metrics"],
            },
        )
        plots.comparison(rl, idm, tmp, name, measured_followers(rl["metrics"]))
    out.commit()


def run_scenarios(
    paths: list[str | Path], options: RunOptions, out: Path | None = None, compare_idm: bool = False, jobs: int = 1
) -> list[ScenarioReport]:
    """Check, run and write every scenario; raises :class:`ScenarioError` before running anything on bad input."""
    paths = [Path(p) for p in paths]
    if not paths:
        raise ScenarioError("no scenario given")
    if jobs < 1:
        raise ScenarioError(f"--jobs must be at least 1, got {jobs}")
    outs, summary = check_outputs(paths, out)
    preps = [prepare(p, options) for p in paths]
    for p in preps:
        if options.end_s is not None and options.end_s <= p.scenario.begin_s:
            raise ScenarioError(f"--end {options.end_s:g} s is not after {p.scenario.path.name}'s begin, "
                                f"{p.scenario.begin_s:g} s")
    modes = ["rl", "idm"] if compare_idm else ["rl"]
    tasks = [(i, m) for i in range(len(preps)) for m in modes]
    reports = [ScenarioReport(p.scenario.name, o.path, warnings=list(p.warnings)) for p, o in zip(preps, outs)]
    results: list[dict[str, dict]] = [{} for _ in preps]
    try:
        tmps = [o.stage() for o in outs]
        opts = options if jobs == 1 else _replace(options, progress=False)
        if options.gui:
            done = ((i, m, simulate(preps[i], m, _task_dir(tmps[i], m), options)) for i, m in tasks)
            _collect(done, preps, outs, results, reports, len(modes))
        else:
            ctx = multiprocessing.get_context("spawn")
            with single_threaded_blas(), ProcessPoolExecutor(min(jobs, len(tasks)), ctx, max_tasks_per_child=1,
                                                             initializer=_worker_init) as pool:
                futs = {pool.submit(_worker, preps[i], m, str(_task_dir(tmps[i], m)), opts): (i, m) for i, m in tasks}
                try:
                    done = ((*futs[f], f.result()) for f in _progress(as_completed(futs), len(futs), jobs > 1))
                    _collect(done, preps, outs, results, reports, len(modes))
                except (KeyboardInterrupt, SystemExit):  # Ctrl-C, or SIGTERM (run's handler exits)
                    _stop_workers(pool, futs)
                    raise
    except KeyboardInterrupt:
        written = [o.path for o in outs if o.committed]
        left = [(r.scenario, o.kept()) for r, o in zip(reports, outs) if not o.committed]
        raise RunInterrupted(written, [n for n, _ in left], [k for _, k in left]) from None
    finally:
        for o in outs:
            o.discard()  # what did not finish; those in place are untouched
    if summary is not None:
        with summary.writing() as tmp:
            _write_json(tmp, _summary(reports))
    return reports


SUMMARY_KEYS = ("collisions", "red_light_violations", "teleports", "arrived", "mean_travel_time", "mean_time_loss",
                "min_gap", "min_ttc", "mean_speed", "mean_accel_std", "wall_s")


def _summary(reports: list[ScenarioReport]) -> dict:
    """The key figures of several scenarios side by side (e.g. the bottleneck's RL shares)."""

    def key(m: dict | None) -> dict | None:
        if m is None:
            return None
        out = {k: m[k] for k in SUMMARY_KEYS}
        out["sustained_flow_vph"] = {sec: d["sustained_flow_vph"] for sec, d in m["sections"].items()}
        return out

    return {
        r.scenario: {"out": str(r.out_dir), "error": r.error, "rl": key(r.metrics), "idm": key(r.idm_metrics)}
        for r in reports
    }


def _collect(done, preps, outs, results, reports, n_modes) -> None:
    for i, mode, res in done:
        if "error" in res:
            reports[i].error = reports[i].error or f"{mode} run: {res['error']}"
            continue
        results[i][mode] = res
        reports[i].warnings += [w for w in res["metrics"]["warnings"] if w not in reports[i].warnings]
        if len(results[i]) == n_modes and not reports[i].error:
            _finish(preps[i], outs[i], results[i], reports[i])


def _task_dir(tmp: Path, mode: str) -> Path:
    return tmp if mode == "rl" else tmp / "idm"


def _progress(it, total: int, show: bool):
    if not show:
        return it
    return tqdm(it, total=total, unit="run", desc="simulations", disable=None)


def _replace(options: RunOptions, **kw) -> RunOptions:
    return replace(options, **kw)
