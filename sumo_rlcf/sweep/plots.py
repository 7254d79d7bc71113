"""Summary plots of a sweep: a metric against an option, one line per combination of other options,
the spread over seeds as a band (numeric x) or whiskers (names, e.g. styles); training curves of all seeds."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from sumo_rlcf.eval.figures import trailing_mean
from sumo_rlcf.sweep.spec import PlotSpec, Sweep
from sumo_rlcf.util.plotting import pyplot

DEFAULT_Y = ("mean_speed", "min_gap")
"""Plotted against every crossed option when a SUMO sweep declares no ``[[plot]]``."""


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None and np.isfinite(v)


def default_specs(sweep: Sweep) -> list[PlotSpec]:
    return [PlotSpec(x, y) for x in sweep.axes if x != "seed" for y in DEFAULT_Y]


def _label_value(v) -> str:
    if isinstance(v, str) and ("/" in v or v.endswith((".sumocfg", ".toml", ".safetensors"))):
        return Path(v).stem
    return f"{v:g}" if isinstance(v, float) else str(v)


def save_figure(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110)
    tmp.replace(path)
    return path


def metric_plot(sweep: Sweep, rows: list[dict], spec: PlotSpec, folder: Path) -> tuple[Path | None, str | None]:
    """One figure; returns (path, None) or (None, why nothing was drawn)."""
    ok = [r for r in rows if r.get("status") == "ok" and _is_num(r.get(spec.y))]
    if not ok:
        have = sorted({k for r in rows for k, v in r.items() if _is_num(v)})
        hint = [c for c in have if spec.y.split(".")[-1] in c][:5]
        return None, f"plot {spec.y} against {spec.x}: no cell has a number in column {spec.y!r}" + (
            f" (similar: {', '.join(hint)})" if hint else ""
        )
    lines = spec.lines
    if lines is None:
        lines = [a for a in sweep.axes if a not in (spec.x, "seed")]
        if len({r.get("mode") for r in ok}) > 1:
            lines.append("mode")
    groups: dict[tuple, dict] = {}
    for r in ok:
        groups.setdefault(tuple(r.get(k) for k in lines), {}).setdefault(r[spec.x], []).append(float(r[spec.y]))
    xs_all = list(dict.fromkeys(r[spec.x] for r in sorted(ok, key=lambda r: _order(sweep, spec.x, r[spec.x]))))
    numeric = all(_is_num(x) for x in xs_all)
    n_seeds = max(len(v) for g in groups.values() for v in g.values())
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    width = 0.4 / max(len(groups), 1)
    for j, (gkey, by_x) in enumerate(groups.items()):
        xs = [x for x in xs_all if x in by_x]
        vals = [np.array(by_x[x]) for x in xs]
        mean = np.array([v.mean() for v in vals])
        lo, hi = np.array([v.min() for v in vals]), np.array([v.max() for v in vals])
        label = ", ".join(f"{k}={_label_value(v)}" for k, v in zip(lines, gkey)) or None
        color = f"C{j % 10}"
        if numeric:
            pos = np.array(xs, dtype=float)
            ax.plot(pos, mean, "o-", color=color, label=label, lw=1.6, ms=4)
            if n_seeds > 1:
                ax.fill_between(pos, lo, hi, color=color, alpha=0.2, lw=0)
        else:
            pos = np.array([xs_all.index(x) for x in xs], dtype=float) + (j - (len(groups) - 1) / 2) * width
            ax.errorbar(pos, mean, yerr=[mean - lo, hi - mean], fmt="o", color=color, label=label, capsize=4, ms=6)
        for p, v in zip(pos, vals):
            ax.plot(np.full(v.size, p), v, ".", color=color, alpha=0.45, ms=4)
    if not numeric:
        ax.set_xticks(range(len(xs_all)), [_label_value(x) for x in xs_all])
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.set_xlabel(spec.xlabel or spec.x)
    ax.set_ylabel(spec.ylabel or spec.y)
    spread = "band" if numeric else "whiskers"
    note = f"line/marker: mean; {spread}: min to max over {n_seeds} runs; dots: single runs" if n_seeds > 1 else ""
    ax.set_title((spec.title or f"{spec.y} against {spec.x}") + (f"\n{note}" if note else ""), fontsize=10)
    ax.grid(alpha=0.3)
    if len(groups) > 1:
        ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    name = spec.name or f"{spec.y}_vs_{spec.x}"
    path = save_figure(fig, folder / (re.sub(r"[^A-Za-z0-9._-]+", "_", name) + ".png"))
    plt.close(fig)
    return path, None


def _order(sweep: Sweep, option: str, value):
    """Values in the order the sweep file lists them (an axis), else as they come."""
    values = sweep.axes.get(option)
    if values is None:
        return 0
    try:
        return values.index(value)
    except ValueError:
        return len(values)


def training_plot(rows: list[dict], out: Path, folder: Path) -> Path | None:
    """Learning curves (trailing 30-episode mean) of every training cell, and each run's best gate score."""
    curves = []
    for r in rows:
        log = out / r["out"] / "train_log.json"
        if r.get("status") == "ok" and log.is_file():
            curves.append((r, json.loads(log.read_text()).get("episode_returns") or []))
    if not curves:
        return None
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [2, 1]})
    for j, (r, ret) in enumerate(curves):
        if ret:
            lw = 2.4 if r.get("best") else 1.1
            a1.plot(
                np.arange(1, len(ret) + 1), trailing_mean(np.array(ret)), color=f"C{j % 10}", lw=lw, label=_run_label(r)
            )
    a1.set_xlabel("training episode")
    a1.set_ylabel("mean return of the last 30 episodes")
    a1.set_title("learning curves (thick: the run kept)", fontsize=10)
    a1.grid(alpha=0.3)
    if any(ret for _, ret in curves):
        a1.legend(fontsize=8)
    else:
        a1.text(0.5, 0.5, "no training episode finished", ha="center", va="center", transform=a1.transAxes)
    names = [_run_label(r) for r, _ in curves]
    scores = [r.get("gate.score") if _is_num(r.get("gate.score")) else 0.0 for r, _ in curves]
    colors = ["C2" if r.get("gate.passed") else "C3" for r, _ in curves]
    bars = a2.bar(range(len(curves)), scores, color=colors)
    for b, (r, _) in zip(bars, curves):
        if r.get("best"):
            b.set_edgecolor("k")
            b.set_linewidth(2.0)
    a2.set_xticks(range(len(curves)), names, rotation=30 if len(curves) > 4 else 0, fontsize=8)
    a2.set_ylabel("gate score of the best checkpoint")
    a2.set_title("green: gate passed, red: failed; outlined: kept", fontsize=10)
    a2.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    path = save_figure(fig, folder / "training.png")
    plt.close(fig)
    return path


def _run_label(r: dict) -> str:
    parts = [f"seed {r['seed']}"] if r.get("seed") not in (None, "") else []
    if r.get("config"):
        parts.insert(0, Path(str(r["config"])).stem)
    return ", ".join(parts) or r["cell"]


def draw(sweep: Sweep, rows: list[dict], out: Path) -> tuple[list[Path], list[str]]:
    """Every plot of the sweep into ``out/plots``; returns the files and the reasons for plots left out."""
    folder = out / "plots"
    paths, notes = [], []
    if sweep.kind == "train":
        p = training_plot(rows, out, folder)
        paths += [p] if p else []
    specs = sweep.plots or (default_specs(sweep) if sweep.kind == "sumo" else [])
    for spec in specs:
        p, why = metric_plot(sweep, rows, spec, folder)
        if p:
            paths.append(p)
        elif sweep.plots:  # a default plot that does not apply is no news
            notes.append(why)
    return paths, notes
