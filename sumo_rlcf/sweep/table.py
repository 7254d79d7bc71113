"""The tidy results table: one row per cell (and mode), the cell's options, every metric, status; CSV and Parquet.

Metrics are the run's ``metrics.json`` flattened with dots
(``sections.down.sustained_flow_vph``, ``speed_spread.max``); left out are
the per-vehicle records, collision events, warnings and time series, which
stay in the cell's own ``metrics.json``. Training cells give the gate's
verdict, checks and figures (``gate.passed``, ``gate.check.NAME``,
``gate.NAME``) and the run's totals from ``train_log.json``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path

SWEEP_COLUMNS = ("cell", "mode", "status", "attempts", "cell_wall_s", "error", "out")
"""Columns the sweep adds; ``cell_wall_s`` is the wall time of the whole cell (every process of the command)."""
WALL_COLUMNS = ("cell_wall_s", "wall_s", "first_pass_wall_s", "env_steps_per_s")
"""Columns that measure this machine's speed: equal seeds give equal tables except these."""
SKIP_TOP = {"vehicles", "collision_events", "warnings", "scenario", "seed", "mode", "evals", "episode_returns"}
RETURN_WINDOW = 30
"""Episodes of the trailing mean return (as in ``learning_curve.png``)."""


def flatten(data: dict, prefix: str = "") -> dict:
    """Scalars of a nested dict under dotted names; lists of names joined by ';', numeric series left out."""
    out = {}
    for k, v in data.items():
        if not prefix and k in SKIP_TOP:
            continue
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, name + "."))
        elif isinstance(v, list):
            if all(isinstance(x, str) for x in v):
                out[name] = ";".join(v)
        else:
            out[name] = v
    return out


def string_stability_ratio(metrics: dict) -> float | None:
    """Acceleration variance of the last selected vehicle over the first's, in departure order.

    In a platoon (one lane, departing in order) that is the last follower over
    the first: above 1, disturbances grow along the platoon (string unstable).
    ``None`` with fewer than two selected vehicles or a first one that never accelerated.
    """
    stds = [m["accel_std"] for m in metrics.get("vehicles", {}).values() if m.get("policy") and m.get("steps")]
    if len(stds) < 2 or not stds[0] > 0:
        return None
    return stds[-1] ** 2 / stds[0] ** 2


def sumo_rows(files: dict[str, bytes]) -> list[dict]:
    """One row of metrics per mode of a SUMO cell (``rl``, and ``idm`` with ``compare_idm``)."""
    rows = []
    for name in ("metrics.json", "idm/metrics.json"):
        if name in files:
            m = json.loads(files[name])
            rows.append({"mode": m["mode"], **flatten(m), "string_stability_ratio": string_stability_ratio(m)})
    return rows


def train_rows(files: dict[str, bytes]) -> list[dict]:
    """The row of a training cell: the best checkpoint's gate and the run's totals."""
    log = json.loads(files["train_log.json"])
    row = {k: v for k, v in log.items() if k not in ("best_gate", "evals", "episode_returns")}
    g = log.get("best_gate")
    row["gate.passed"] = None if g is None else g["passed"]
    if g is not None:
        row.update({f"gate.check.{k}": v for k, v in g["checks"].items()})
        row.update({f"gate.advisory.{k}": v for k, v in g.get("advisories", {}).items()})
        row.update({f"gate.{k}": v for k, v in g["figures"].items()})
    ret = log.get("episode_returns") or []
    row["return_last30"] = sum(ret[-RETURN_WINDOW:]) / len(ret[-RETURN_WINDOW:]) if ret else None
    row["evaluations"] = len(log.get("evals") or [])
    return [row]


def columns(rows: list[dict], option_names: list[str]) -> list[str]:
    """Sweep columns and options first, then metrics in the order they first appear."""
    head = ["cell", *option_names, *SWEEP_COLUMNS[1:]]
    seen = dict.fromkeys(head)
    for r in rows:
        for k in r:
            seen.setdefault(k)
    return list(seen)


def _cell_text(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    if isinstance(v, list):
        return ";".join(map(str, v))
    return str(v)


def write_csv(path: Path, rows: list[dict], cols: list[str]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell_text(r.get(c)) for c in cols])
    atomic_write(path, buf.getvalue().encode())


def write_parquet(path: Path, rows: list[dict], cols: list[str]) -> bool:
    """Parquet beside the CSV where pyarrow is installed; ``False`` where it is not."""
    try:
        import pyarrow as pa  # an optional extra (cluster): Parquet where it is installed
        import pyarrow.parquet as pq  # the same extra
    except ImportError:
        return False
    arrays = {c: _column(c, [r.get(c) for r in rows]) for c in cols}
    table = pa.table({c: pa.array(v) for c, v in arrays.items()})
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return True


def _column(name: str, values: list) -> list:
    """One type per column: numbers with a float among them all float, anything mixed with text as text."""
    present = [v for v in values if v is not None]
    if not present:
        return [None] * len(values)
    if all(isinstance(v, bool) for v in present):
        return values
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        if any(isinstance(v, float) for v in present):
            return [None if v is None else float(v) for v in values]
        return values
    return [None if v is None else _cell_text(v) for v in values]


def read_csv(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def atomic_write(path: Path, data: bytes) -> None:
    """Write beside the target and rename: a reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_bytes(data)
    os.replace(tmp, path)
