"""Measured leader-follower trajectories: loaders for the canonical CSV, OpenACC and NGSIM chains.

Every loader returns a :class:`Platoon` (SI units, uniform 0.1 s steps,
vehicle 0 in front). Bad rows, NaNs or non-uniform time steps raise a
``ValueError`` naming file and row; nothing is silently used.

The repository ships no measured data; ``default_data_dir()`` is
``../shared/data`` next to the checkout (or ``$SUMO_RLCF_DATA``).
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

NGSIM_VEHICLE_LENGTH_M = 4.5
"""Assumed length of every NGSIM I-80 vehicle (not in the chain files), m: bumper gap = Y_{i-1} - Y_i - length."""
MIN_PLAUSIBLE_GAP_M = 1.0
"""Chains whose derived bumper gap ever falls below this are rejected as implausible, m."""


@dataclass
class Platoon:
    """A measured platoon: ``speed[k]`` of vehicle k (0 = leader), ``gap[k-1]`` between k-1 and k."""

    name: str
    time: np.ndarray
    """(T,) s, uniform steps."""
    speed: np.ndarray
    """(n_vehicles, T) m/s."""
    gap: np.ndarray
    """(n_vehicles - 1, T) m bumper-to-bumper; NaN rows where unknown."""
    meta: dict = field(default_factory=dict)

    @property
    def dt(self) -> float:
        return float(self.time[1] - self.time[0])

    @property
    def leader_speed(self) -> np.ndarray:
        return self.speed[0]

    @property
    def leader_pos(self) -> np.ndarray:
        """Leader position from its speed (trapezoidal, consistent with the simulation), m, starting at 0."""
        v = self.speed[0]
        return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * self.dt)])

    @property
    def follower_speed0(self) -> np.ndarray:
        return np.array([self.speed[1, 0]]) if self.speed.shape[0] > 1 else np.array([self.speed[0, 0]])

    @property
    def gap0(self) -> np.ndarray:
        return np.array([self.gap[0, 0]]) if self.gap.shape[0] and np.isfinite(self.gap[0, 0]) else np.array([np.nan])

    def window(self, start_s: float, end_s: float) -> "Platoon":
        sel = (self.time >= start_s) & (self.time <= end_s)
        return Platoon(self.name, self.time[sel], self.speed[:, sel], self.gap[:, sel], dict(self.meta))


def default_data_dir() -> Path:
    env = os.environ.get("SUMO_RLCF_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2].parent / "shared" / "data"


def _check(name: str, time: np.ndarray, arrays: dict[str, np.ndarray], dt_tol: float = 1e-3) -> None:
    if time.size < 2:
        raise ValueError(f"{name}: fewer than 2 rows")
    for col, arr in arrays.items():
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise ValueError(f"{name}: column {col} has NaN/empty values at data rows {(bad[:5] + 1).tolist()}")
    dts = np.diff(time)
    dt = np.median(dts)
    off = np.flatnonzero(np.abs(dts - dt) > dt_tol)
    if off.size:
        raise ValueError(f"{name}: non-uniform time steps (median {dt:.3f} s) after data rows {(off[:5] + 1).tolist()}")
    for col, arr in arrays.items():
        if col.startswith("speed") and (arr < -0.5).any():
            raise ValueError(f"{name}: negative speeds in {col}")


def _read_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    if not path.is_file():
        raise ValueError(f"data file {path} does not exist")
    with path.open(newline="") as f:
        rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)]
    if not rows:
        raise ValueError(f"{path}: empty file")
    return [c.strip() for c in rows[0]], rows[1:]


def _columns(path: Path, header: list[str], rows: list[list[str]], wanted: list[str]) -> dict[str, np.ndarray]:
    missing = [w for w in wanted if w not in header]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}; header is {header}")
    idx = {w: header.index(w) for w in wanted}
    out = {}
    for w, i in idx.items():
        vals = np.empty(len(rows))
        for r, row in enumerate(rows):
            try:
                vals[r] = float(row[i]) if i < len(row) and row[i].strip() != "" else np.nan
            except ValueError:
                raise ValueError(f"{path}: row {r + 2}, column {w}: {row[i]!r} is not a number") from None
        out[w] = vals
    return out


def load_canonical(path: str | Path) -> Platoon:
    """``time,speed_0[,speed_1,gap_1,speed_2,gap_2,...]`` (s, m/s, m bumper-to-bumper to the vehicle ahead)."""
    path = Path(path)
    header, rows = _read_rows(path)
    if "time" not in header or "speed_0" not in header:
        raise ValueError(f"{path}: canonical CSV needs columns 'time' and 'speed_0', header is {header}")
    k = 1
    while f"speed_{k}" in header:
        k += 1
    wanted = ["time", "speed_0"] + [c for i in range(1, k) for c in (f"speed_{i}", f"gap_{i}")]
    cols = _columns(path, header, rows, wanted)
    speed = np.stack([cols[f"speed_{i}"] for i in range(k)])
    gap = np.stack([cols[f"gap_{i}"] for i in range(1, k)]) if k > 1 else np.zeros((0, len(rows)))
    _check(str(path), cols["time"], {"time": cols["time"], **{f"speed_{i}": speed[i] for i in range(k)}, **{f"gap_{i}": gap[i - 1] for i in range(1, k)}})
    return Platoon(path.stem, cols["time"], np.maximum(speed, 0.0), gap, {"source": str(path), "format": "canonical"})


def load_openacc(path: str | Path) -> Platoon:
    """An OpenACC file: the original layout (5 metadata rows, per-vehicle columns) or the trimmed one.

    Uses ``Speed1..n`` and ``IVS1..n-1`` (bumper-to-bumper spacing).
    """
    path = Path(path)
    header, rows = _read_rows(path)
    meta: dict = {"source": str(path), "format": "openacc"}
    if "Time" not in header:
        # original layout: metadata rows first, then the header
        all_rows = [header] + rows
        for i, r in enumerate(all_rows):
            if r and r[0].strip() == "Time":
                for m in all_rows[:i]:
                    if m and m[0].strip():
                        meta[m[0].strip()] = [c.strip() for c in m[1:] if c.strip()]
                header, rows = [c.strip() for c in r], all_rows[i + 1 :]
                break
        else:
            raise ValueError(f"{path}: no 'Time' header row found: not an OpenACC file")
    n = 1
    while f"Speed{n + 1}" in header:
        n += 1
    if n < 2:
        raise ValueError(f"{path}: need at least Speed1 and Speed2 columns, header is {header}")
    wanted = ["Time"] + [f"Speed{i}" for i in range(1, n + 1)] + [f"IVS{i}" for i in range(1, n)]
    cols = _columns(path, header, rows, wanted)
    _check(str(path), cols["Time"], {k.replace("Speed", "speed"): v for k, v in cols.items()})
    speed = np.stack([cols[f"Speed{i}"] for i in range(1, n + 1)])
    gap = np.stack([cols[f"IVS{i}"] for i in range(1, n)])
    if "Driver2" in header:
        meta["driver"] = rows[0][header.index("Driver2")].strip()
    return Platoon(path.stem, cols["Time"], np.maximum(speed, 0.0), gap, meta)


def load_ngsim_chain(path: str | Path, vehicle_length_m: float = NGSIM_VEHICLE_LENGTH_M) -> Platoon:
    """An NGSIM I-80 six-car chain (``t1``, ``IDi, Yi, vi, ai``); gaps from positions minus an assumed length."""
    path = Path(path)
    header, rows = _read_rows(path)
    n = 1
    while f"Y{n + 1}" in header:
        n += 1
    wanted = ["t1"] + [c for i in range(1, n + 1) for c in (f"Y{i}", f"v{i}")]
    cols = _columns(path, header, rows, wanted)
    _check(str(path), cols["t1"], {**{f"speed_{i}": cols[f"v{i}"] for i in range(1, n + 1)}, **{f"Y{i}": cols[f"Y{i}"] for i in range(1, n + 1)}})
    speed = np.stack([cols[f"v{i}"] for i in range(1, n + 1)])
    gap = np.stack([cols[f"Y{i - 1}"] - cols[f"Y{i}"] - vehicle_length_m for i in range(2, n + 1)])
    if (gap < MIN_PLAUSIBLE_GAP_M).any():
        k, t = np.unravel_index(np.argmin(gap), gap.shape)
        raise ValueError(
            f"{path}: implausible gap {gap[k, t]:.2f} m between vehicles {k + 1} and {k + 2} at t={cols['t1'][t]:.1f} s "
            f"(assumed vehicle length {vehicle_length_m} m): implausible chain"
        )
    return Platoon(path.stem, cols["t1"], np.maximum(speed, 0.0), gap, {"source": str(path), "format": "ngsim", "vehicle_length_m": vehicle_length_m})


def load_any(path: str | Path) -> Platoon:
    """Pick the loader from the header."""
    path = Path(path)
    header, _ = _read_rows(path)
    if "speed_0" in header:
        return load_canonical(path)
    if "t1" in header and "Y1" in header:
        return load_ngsim_chain(path)
    return load_openacc(path)


def measured_leaders(data_dir: str | Path | None = None) -> tuple[list[Platoon], list[str]]:
    """All usable platoons under ``data_dir`` (OpenACC and NGSIM); returns ``(platoons, skipped reasons)``."""
    root = Path(data_dir) if data_dir is not None else default_data_dir()
    out, skipped = [], []
    for p in sorted((root / "openacc_astazero").glob("*.csv")) + sorted((root / "ngsim_i80").glob("*.csv")):
        if "specification" in p.name:
            continue
        try:
            out.append(load_any(p))
        except ValueError as exc:
            skipped.append(str(exc))
    return out, skipped


def ngsim_leaders(data_dir: str | Path | None = None) -> list[Platoon]:
    """The NGSIM I-80 chains among ``measured_leaders(data_dir)`` (the measured lead cars of the styled time-gap
    checks)."""
    return [p for p in measured_leaders(data_dir)[0] if p.meta.get("format") == "ngsim"]


def write_canonical(platoon: Platoon, path: str | Path) -> None:
    """Write a platoon as canonical CSV (atomically)."""
    path = Path(path)
    k = platoon.speed.shape[0]
    header = ["time", "speed_0"] + [c for i in range(1, k) for c in (f"speed_{i}", f"gap_{i}")]
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for t in range(platoon.time.size):
            row = [f"{platoon.time[t]:.3f}", f"{platoon.speed[0, t]:.4f}"]
            for i in range(1, k):
                row += [f"{platoon.speed[i, t]:.4f}", f"{platoon.gap[i - 1, t]:.4f}"]
            w.writerow(row)
    tmp.replace(path)
