"""The sweep file: what is fixed, which axes are crossed, and the cells that makes, all checked before anything runs.

A sweep file is TOML::

    name = "bottleneck_rl_share"     # optional (default: the file's stem)
    kind = "sumo"                    # "sumo": cells are `python -m sumo_rlcf.run` runs; "train": trainings
    retries = 1                      # reruns of a cell that fails or times out (default 1)
    timeout_s = 900                  # per attempt, seconds (default: none)

    [run]                            # options every cell gets
    scenario = "../5_bottleneck/bottleneck_rl100.sumocfg"
    end = 1800

    [axes]                           # crossed: one cell per combination, in this order
    rl_share = [0, 25, 50, 75, 100]
    seed = [1, 2, 3]

    [[plot]]                         # summary plots (optional)
    x = "rl_share"
    y = "sections.down.sustained_flow_vph"

Every option may be fixed in ``[run]`` or crossed in ``[axes]`` (a list of
values), not both. Paths are relative to the sweep file. Errors are
:class:`SweepError` with one line naming the file and the problem.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from sumo_rlcf import __version__
from sumo_rlcf.model.registry import load_free_policy
from sumo_rlcf.sumo.control import resolve_policy
from sumo_rlcf.sumo.runner import RunOptions, prepare
from sumo_rlcf.sumo.scenario import PROFILE_KEY, ScenarioError
from sumo_rlcf.training.config import load_config

KINDS = ("sumo", "train")
TOP_KEYS = {"name", "kind", "retries", "timeout_s", "run", "axes", "plot"}
PLOT_KEYS = {"x", "y", "lines", "title", "xlabel", "ylabel", "name"}
DEFAULT_RETRIES = 1


class SweepError(ValueError):
    """A bad sweep file or command line: one line, raised before anything runs."""


@dataclass(frozen=True)
class Option:
    """One option a cell can take: its type check and what it means."""

    check: callable
    """``check(value) -> value`` (normalised) or raises ``ValueError`` with the reason."""
    help: str


def _number(lo: float | None = None, hi: float | None = None, positive: bool = False, integer: bool = False):
    def check(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (isinstance(v, float) and not math.isfinite(v)):
            raise ValueError(f"{v!r} is not a number")
        if integer and not isinstance(v, int):
            raise ValueError(f"{v!r} is not an integer")
        if positive and not v > 0:
            raise ValueError(f"{v!r} is not positive")
        if lo is not None and v < lo or hi is not None and v > hi:
            raise ValueError(f"{v!r} is not in [{lo}, {hi}]")
        return v

    return check


def _string(v):
    if not isinstance(v, str) or not v.strip():
        raise ValueError(f"{v!r} is not a non-empty string")
    return v


def _bool(v):
    if not isinstance(v, bool):
        raise ValueError(f"{v!r} is not true or false")  # noqa: TRY004 - every check raises ValueError
    return v


def _strings(v):
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v or not all(isinstance(x, str) and x.strip() for x in v):
        raise ValueError(f"{v!r} is not a list of names")
    return v


def _choice(*values):
    def check(v):
        if v not in values:
            raise ValueError(f"{v!r} is not one of {', '.join(values)}")
        return v

    return check


SUMO_OPTIONS = {
    "scenario": Option(_string, "the .sumocfg to run (python -m sumo_rlcf.run SCENARIO)"),
    "policy": Option(_string, "--policy: the model (style) of every selected vehicle: default, T2.0 or a path"),
    "control": Option(_strings, "--control: further vTypes, distributions, vehicles or flows to drive"),
    "seed": Option(_number(integer=True, lo=0), "--seed: SUMO's seed and the base of derived OU profile seeds"),
    "rl_share": Option(_number(lo=0, hi=100), "--rl-share: percent of the selected vehicles the policy drives"),
    "demand": Option(_number(positive=True), "--scale: demand factor (SUMO's own scaling)"),
    "end": Option(_number(positive=True), "--end: simulation end, s"),
    "compare_idm": Option(_bool, "--compare-idm: also run the selected vehicles on SUMO's IDM (rows with mode idm)"),
    "trajectory_period": Option(_number(lo=0), "--trajectory-period: s between trajectories.csv rows, 0: none"),
}
SUMO_DEFAULTS = {"seed": 42, "trajectory_period": 0, "compare_idm": False}
"""Sweeps write no trajectories unless asked: a study of hundreds of runs needs the metrics, not 0.1 s rows."""

TRAIN_OPTIONS = {
    "train": Option(_choice("free", "follow"), "which policy to train (python -m sumo_rlcf.train {free,follow})"),
    "config": Option(_string, "--config: the training TOML"),
    "seed": Option(_number(integer=True, lo=0), "--seed: overrides the config's seed"),
    "steps": Option(_number(integer=True, positive=True), "--steps: overrides the config's total_steps"),
    "free_policy": Option(_string, "--free-policy: free policy of the follow gate (a shipped model name or a file)"),
}
TRAIN_DEFAULTS: dict = {}
PATH_OPTIONS = {"scenario", "config"}
"""Options whose values are files, relative to the sweep file."""


@dataclass(frozen=True)
class Cell:
    """One run of the sweep: its options, as written in the sweep file, and where it stands in the grid."""

    index: int
    options: dict
    """Every option of the run (fixed and crossed), values as written."""
    axes: tuple[str, ...]
    """The crossed options' names."""
    key: str
    """Stable identity of the run (a hash of kind and options): what ``--resume`` recognises."""
    slug: str
    """Folder name under ``cells/``: the crossed values, readable, and the key."""

    @property
    def group(self) -> str:
        """The crossed values except the seed (cells that differ only in their seed share a group)."""
        parts = [_slug_part(k, self.options[k]) for k in self.axes if k != "seed"]
        return "-".join(parts) or "all"


@dataclass
class PlotSpec:
    x: str
    y: str
    lines: list[str] | None = None
    title: str | None = None
    xlabel: str | None = None
    ylabel: str | None = None
    name: str | None = None


@dataclass
class Sweep:
    path: Path
    name: str
    kind: str
    retries: int
    timeout_s: float | None
    fixed: dict
    axes: dict[str, list]
    plots: list[PlotSpec] = field(default_factory=list)
    text: str = ""
    """The sweep file as read (copied beside the results)."""

    @property
    def folder(self) -> Path:
        return self.path.parent

    @property
    def option_names(self) -> list[str]:
        """Every option the cells have: the crossed ones, then the fixed ones, then defaults (the table's order)."""
        defaults = SUMO_DEFAULTS if self.kind == "sumo" else TRAIN_DEFAULTS
        return list(dict.fromkeys([*self.axes, *self.fixed, *defaults]))

    @property
    def options(self) -> dict[str, Option]:
        return SUMO_OPTIONS if self.kind == "sumo" else TRAIN_OPTIONS

    def cells(self) -> list[Cell]:
        defaults = SUMO_DEFAULTS if self.kind == "sumo" else TRAIN_DEFAULTS
        names = list(self.axes)
        out = []
        for i, values in enumerate(itertools.product(*self.axes.values())):
            opts = {**defaults, **self.fixed, **dict(zip(names, values))}
            key = hashlib.sha256(json.dumps([self.kind, opts], sort_keys=True).encode()).hexdigest()[:16]
            label = "-".join(_slug_part(k, opts[k]) for k in names) or "cell"
            out.append(Cell(i, opts, tuple(names), key, f"{label[:80]}-{key[:8]}"))
        return out

    def resolve(self, value: str) -> Path:
        """A file option's value as a path (relative to the sweep file)."""
        p = Path(value).expanduser()
        return p if p.is_absolute() else (self.folder / p).resolve()


def _slug_part(name: str, value) -> str:
    if isinstance(value, str) and (name in PATH_OPTIONS or "/" in value):
        value = Path(value).stem
    if isinstance(value, list):
        value = "+".join(map(str, value))
    if isinstance(value, bool):
        value = "yes" if value else "no"
    return re.sub(r"[^A-Za-z0-9._+]+", "+", f"{name}{value}").strip("+")


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file's structure and values (not yet the scenarios: :func:`check_runs`)."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file {path} does not exist")
    text = path.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{path}: not valid TOML ({exc})") from None
    where = path.name
    unknown = set(data) - TOP_KEYS
    if unknown:
        raise SweepError(f"{where}: unknown keys {sorted(unknown)}; known: {sorted(TOP_KEYS)}")
    kind = data.get("kind", "sumo")
    if kind not in KINDS:
        raise SweepError(f"{where}: kind {kind!r} is not one of {', '.join(KINDS)}")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9._-]+", name):
        raise SweepError(f"{where}: name {name!r} must be letters, digits, '.', '_' or '-'")
    retries = data.get("retries", DEFAULT_RETRIES)
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise SweepError(f"{where}: retries must be a whole number >= 0, got {retries!r}")
    timeout = data.get("timeout_s")
    if timeout is not None and (isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or timeout <= 0):
        raise SweepError(f"{where}: timeout_s must be a positive number of seconds, got {timeout!r}")
    for table in ("run", "axes"):
        if not isinstance(data.get(table, {}), dict):
            raise SweepError(f"{where}: [{table}] must be a table")
    options = SUMO_OPTIONS if kind == "sumo" else TRAIN_OPTIONS
    fixed, axes = dict(data.get("run", {})), dict(data.get("axes", {}))
    for table, keys in (("run", fixed), ("axes", axes)):
        bad = set(keys) - set(options)
        if bad:
            raise SweepError(
                f"{where}: [{table}] has unknown option(s) {sorted(bad)} for a {kind} sweep; known: {sorted(options)}"
            )
    both = set(fixed) & set(axes)
    if both:
        raise SweepError(f"{where}: {sorted(both)} both fixed in [run] and crossed in [axes]: choose one")
    for k, v in fixed.items():
        try:
            fixed[k] = options[k].check(v)
        except ValueError as exc:
            raise SweepError(f"{where}: [run] {k}: {exc}") from None
    for k, values in axes.items():
        if not isinstance(values, list) or not values:
            raise SweepError(f"{where}: [axes] {k} must be a non-empty list of values, got {values!r}")
        checked = []
        for v in values:
            try:
                checked.append(options[k].check(v))
            except ValueError as exc:
                raise SweepError(f"{where}: [axes] {k}: {exc}") from None
        canon = [json.dumps(v, sort_keys=True) for v in checked]
        if len(set(canon)) < len(canon):
            dup = sorted({c for c in canon if canon.count(c) > 1})
            raise SweepError(f"{where}: [axes] {k} repeats the value(s) {', '.join(dup)}")
        axes[k] = checked
    required = ["scenario"] if kind == "sumo" else ["train", "config"]
    for k in required:
        if k not in fixed and k not in axes:
            raise SweepError(f"{where}: a {kind} sweep needs {k!r}, in [run] or in [axes]")
    plots = _plots(data.get("plot", []), where, set(options))
    return Sweep(path, name, kind, retries, None if timeout is None else float(timeout), fixed, axes, plots, text)


def _plots(raw, where: str, options: set[str]) -> list[PlotSpec]:
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list) or not all(isinstance(p, dict) for p in raw):
        raise SweepError(f"{where}: [[plot]] entries must be tables")
    out = []
    for i, p in enumerate(raw, 1):
        bad = set(p) - PLOT_KEYS
        if bad:
            raise SweepError(f"{where}: plot {i} has unknown key(s) {sorted(bad)}; known: {sorted(PLOT_KEYS)}")
        for k in ("x", "y"):
            if not isinstance(p.get(k), str) or not p[k]:
                raise SweepError(f'{where}: plot {i} needs {k} = "COLUMN"')
        if p["x"] not in options:
            raise SweepError(f"{where}: plot {i}: x {p['x']!r} is not an option of the sweep ({sorted(options)})")
        lines = p.get("lines")
        if lines is not None:
            lines = [lines] if isinstance(lines, str) else lines
            if not isinstance(lines, list) or not all(isinstance(x, str) for x in lines):
                raise SweepError(f"{where}: plot {i}: lines must be a column name or a list of them")
        out.append(PlotSpec(p["x"], p["y"], lines, p.get("title"), p.get("xlabel"), p.get("ylabel"), p.get("name")))
    return out


def check_runs(sweep: Sweep) -> dict[str, str]:
    """Check what the cells will run, with the commands' own checks: every scenario and policy (SUMO sweeps),
    every training config and free policy (training sweeps). Raises :class:`SweepError`.

    Returns each cell's input fingerprint (cell key -> hash of the files it reads: the scenario's config,
    network, routes, additional files and profiles, the models; the training config and free policy; and
    the package version), so that ``--resume`` reruns a cell whose inputs changed since it ran.
    """
    out: dict[str, str] = {}
    seen: dict[tuple, str] = {}
    for c in sweep.cells():
        o = c.options
        if sweep.kind == "sumo":
            probe = (o["scenario"], o.get("policy"), tuple(o.get("control", ())))
            if probe not in seen:
                seen[probe] = _fingerprint(_check_scenario(sweep, o))
        else:
            probe = (o["config"], o["train"], o.get("free_policy"))
            if probe not in seen:
                seen[probe] = _fingerprint(_check_training(sweep, o))
        out[c.key] = seen[probe]
    return out


def _fingerprint(files: list[Path]) -> str:
    h = hashlib.sha256(__version__.encode())
    for f in sorted({Path(f).resolve() for f in files}):
        h.update(str(f).encode())
        with f.open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()[:16]


def _model_file(name: str) -> Path:
    """The file behind a policy name (a shipped model) or path."""
    p = Path(name)
    if p.is_file():
        return p
    return Path(str(resources.files("sumo_rlcf") / "models" / f"{name}.safetensors"))


def _check_scenario(sweep: Sweep, o: dict) -> list[Path]:
    path = sweep.resolve(o["scenario"])
    if not path.is_file():
        raise SweepError(f"{sweep.path.name}: scenario {o['scenario']} ({path}) does not exist")
    policy = policy_argument(sweep, o.get("policy"))
    try:
        prep = prepare(path, RunOptions(policy=policy, control=tuple(o.get("control", ()))))
    except ScenarioError as exc:
        raise SweepError(f"{sweep.path.name}: scenario {o['scenario']}: {exc}") from None
    sc = prep.scenario
    files = [sc.path, sc.net_file, *sc.route_files, *sc.additional_files]
    params = [*(t.params for t in sc.vtypes.values()), *sc.vehicle_params.values()]
    files += [sc.folder / p[PROFILE_KEY] for p in params if PROFILE_KEY in p and (sc.folder / p[PROFILE_KEY]).is_file()]
    return files + [f for f in map(_model_file, prep.selection.policies()) if f.is_file()]


def _check_training(sweep: Sweep, o: dict) -> list[Path]:
    path = sweep.resolve(o["config"])
    free = policy_argument(sweep, o.get("free_policy"))
    try:
        cfg = load_config(path, seed=o.get("seed"), total_steps=o.get("steps"), free_policy=free)
        if cfg.kind != o["train"]:
            raise ValueError(f"{path.name} configures a {cfg.kind!r} policy, but train = {o['train']!r}")
        if cfg.kind == "follow" and cfg.free_policy:
            load_free_policy(cfg.free_policy)
    except (ValueError, OSError) as exc:
        raise SweepError(f"{sweep.path.name}: config {o['config']}: {str(exc).splitlines()[0]}") from None
    files = [path]
    if cfg.kind == "follow" and cfg.free_policy and _model_file(cfg.free_policy).is_file():
        files.append(_model_file(cfg.free_policy))
    return files


def policy_argument(sweep: Sweep, value: str | None) -> str | None:
    """A policy option for the command line: a shipped name stays a name, a file becomes an absolute path."""
    if value is None:
        return None

    return resolve_policy(value, sweep.folder)
