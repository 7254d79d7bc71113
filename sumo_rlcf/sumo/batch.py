"""Running scenarios as a user asks for them: checks first, one simulation per process, outputs all or nothing.

Every scenario is checked before any simulation starts. Each simulation runs
in a fresh process (libsumo holds one simulation per process); ``jobs`` of
them at a time. A scenario's outputs are written into a hidden temporary
folder beside ``--out`` and renamed into place only when everything is
written, so a failed run leaves nothing half-written.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import shutil
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from sumo_rlcf.sumo import plots
from sumo_rlcf.sumo.adapter import SumoError
from sumo_rlcf.sumo.runner import Prepared, RunOptions, prepare, simulate
from sumo_rlcf.sumo.scenario import ScenarioError

DEFAULT_OUT = Path("runs")
MARKER = "metrics.json"
"""A folder holding this file is a previous output and may be replaced."""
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


def _check_out(path: Path) -> None:
    if path.exists() and (not path.is_dir() or (any(path.iterdir()) and not (path / MARKER).is_file())):
        raise ScenarioError(f"--out {path} exists and is not a previous sumo_rlcf output: choose another folder")


def _remove_stale_partials(final: Path) -> None:
    """Remove hidden partial folders of earlier runs that were killed (their process is gone)."""
    for tmp in final.parent.glob(f".{final.name}.partial-*"):
        try:
            os.kill(int(tmp.name.rpartition("-")[2]), 0)
        except ValueError:
            continue
        except ProcessLookupError:
            shutil.rmtree(tmp, ignore_errors=True)
        except PermissionError:  # alive, someone else's
            continue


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
    from sumo_rlcf.data import load_canonical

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


def _finish(prep: Prepared, tmp: Path, final: Path, results: dict[str, dict], report: ScenarioReport) -> None:
    name = prep.scenario.name
    rl = results["rl"]
    _write_run(tmp, rl, f"{name} (RL)")
    report.metrics = rl["metrics"]
    if "idm" in results:
        idm = results["idm"]
        _write_run(tmp / "idm", idm, f"{name} (IDM)")
        report.idm_metrics = idm["metrics"]
        keys = ["collisions", "min_gap", "min_ttc", "mean_speed", "mean_accel_std", "max_peak_jerk", "teleports"]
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
    if final.exists():
        shutil.rmtree(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    os.replace(tmp, final)


def run_scenarios(
    paths: list[str | Path], options: RunOptions, out: Path | None = None, compare_idm: bool = False, jobs: int = 1
) -> list[ScenarioReport]:
    """Check, run and write every scenario; raises :class:`ScenarioError` before running anything on bad input."""
    paths = [Path(p) for p in paths]
    if not paths:
        raise ScenarioError("no scenario given")
    if jobs < 1:
        raise ScenarioError(f"--jobs must be at least 1, got {jobs}")
    preps = [prepare(p, options) for p in paths]
    finals = output_dirs(paths, out)
    for f in finals:
        _check_out(f)
    modes = ["rl", "idm"] if compare_idm else ["rl"]
    tasks = [(i, m) for i in range(len(preps)) for m in modes]
    reports = [ScenarioReport(p.scenario.name, f, warnings=list(p.warnings)) for p, f in zip(preps, finals)]
    for f in finals:
        _remove_stale_partials(f)
    tmps = [f.parent / f".{f.name}.partial-{os.getpid()}" for f in finals]
    results: list[dict[str, dict]] = [{} for _ in preps]
    try:
        for t in tmps:
            if t.exists():
                shutil.rmtree(t)
            t.mkdir(parents=True)
        opts = options if jobs == 1 else _replace(options, progress=False)
        if options.gui:
            done = ((i, m, simulate(preps[i], m, _task_dir(tmps[i], m), options)) for i, m in tasks)
            _collect(done, preps, tmps, finals, results, reports, len(modes))
        else:
            ctx = multiprocessing.get_context("spawn")
            with single_threaded_blas(), ProcessPoolExecutor(min(jobs, len(tasks)), ctx, max_tasks_per_child=1) as pool:
                futs = {pool.submit(_worker, preps[i], m, str(_task_dir(tmps[i], m)), opts): (i, m) for i, m in tasks}
                done = ((*futs[f], f.result()) for f in _progress(as_completed(futs), len(futs), jobs > 1))
                _collect(done, preps, tmps, finals, results, reports, len(modes))
    finally:
        for t in tmps:
            if t.exists():
                shutil.rmtree(t)
    if len(paths) > 1:
        _write_summary((out if out is not None else DEFAULT_OUT) / "summary.json", reports)
    return reports


SUMMARY_KEYS = ("collisions", "min_gap", "min_ttc", "mean_speed", "mean_accel_std", "teleports", "wall_s")


def _write_summary(path: Path, reports: list[ScenarioReport]) -> None:
    """The key figures of several scenarios side by side (e.g. the bottleneck's RL shares)."""

    def key(m: dict | None) -> dict | None:
        if m is None:
            return None
        out = {k: m[k] for k in SUMMARY_KEYS}
        out["sustained_flow_vph"] = {sec: d["sustained_flow_vph"] for sec, d in m["sections"].items()}
        return out

    data = {
        r.scenario: {"out": str(r.out_dir), "error": r.error, "rl": key(r.metrics), "idm": key(r.idm_metrics)}
        for r in reports
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    _write_json(tmp, data)
    os.replace(tmp, path)


def _collect(done, preps, tmps, finals, results, reports, n_modes) -> None:
    for i, mode, res in done:
        if "error" in res:
            reports[i].error = reports[i].error or f"{mode} run: {res['error']}"
            continue
        results[i][mode] = res
        reports[i].warnings += [w for w in res["metrics"]["warnings"] if w not in reports[i].warnings]
        if len(results[i]) == n_modes and not reports[i].error:
            _finish(preps[i], tmps[i], finals[i], results[i], reports[i])


def _task_dir(tmp: Path, mode: str) -> Path:
    return tmp if mode == "rl" else tmp / "idm"


def _progress(it, total: int, show: bool):
    if not show:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, unit="run", desc="simulations", disable=None)


def _replace(options: RunOptions, **kw) -> RunOptions:
    from dataclasses import replace

    return replace(options, **kw)
