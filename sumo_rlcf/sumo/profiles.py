"""Scripted speed profiles for SUMO vehicles: the ``rlcf.speed_profile`` parameter.

A vehicle whose vehicle or vType ``<param key="rlcf.speed_profile" value="..."/>``
is set drives through the profile, one speed per 0.1 s step counted from its
departure, with speed mode 32. When the profile ends the vehicle goes back to
its own model (the RL policy if it is selected, SUMO's otherwise). Values:

``FILE.csv``
    Path relative to the ``.sumocfg``'s folder (or absolute). Columns
    ``time,speed`` or the canonical ``time,speed_0[,speed_1,gap_1,...]`` (only
    ``speed_0`` is used), s and m/s, time strictly increasing; the first row
    is the vehicle's departure (time is counted from it); linearly
    interpolated to the 0.1 s steps.

``ou`` or ``ou:KEY=VALUE,...``
    The paper's Ornstein-Uhlenbeck leader (``sumo_rlcf.core.leader``), generated at
    departure. Keys, all optional: ``seed`` (int; default: derived from the
    run's ``--seed`` and the vehicle id, so every vehicle differs and runs
    repeat), ``theta`` (1/s), ``mu`` (m/s), ``sigma`` (m/s^1.5), ``v_min``,
    ``v_max`` (m/s, the clip), ``v0`` (m/s, default: the departure speed),
    ``duration`` (s, default: until the simulation's end, or 3600 s).
    Example: ``ou:seed=3,duration=120``.

Everything here is pure numpy: no SUMO.
"""

from __future__ import annotations

import csv
import dataclasses
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sumo_rlcf.core.dynamics import DT_S
from sumo_rlcf.core.leader import OUParams, ou_speed_profile

PARAM_KEY = "rlcf.speed_profile"
DEFAULT_OU_DURATION_S = 3600.0


class ProfileError(ValueError):
    """A speed profile that cannot be used; the message names the file or value."""


@dataclass(frozen=True)
class CsvProfile:
    """A speed profile read from a CSV file, sampled every ``dt_s``."""

    path: Path
    speeds_mps: np.ndarray
    """Speed at 0, dt, 2 dt, ... s after departure, m/s."""

    def speeds(self, v0_mps: float, seed_base: int, vehicle: str, horizon_s: float) -> np.ndarray:
        return self.speeds_mps


@dataclass(frozen=True)
class OUProfile:
    """An Ornstein-Uhlenbeck profile to be generated at the vehicle's departure."""

    ou: OUParams
    seed: int | None
    """Fixed seed, or ``None``: derived from the run seed and the vehicle id."""
    v0_mps: float | None
    """Initial speed, or ``None``: the departure speed."""
    duration_s: float | None
    """Profile length, or ``None``: until the simulation's end."""
    dt_s: float = DT_S

    def speeds(self, v0_mps: float, seed_base: int, vehicle: str, horizon_s: float) -> np.ndarray:
        """The profile for one vehicle: speed every ``dt_s`` from departure, m/s."""
        seed = self.seed if self.seed is not None else [seed_base, zlib.crc32(vehicle.encode())]
        duration = self.duration_s if self.duration_s is not None else horizon_s
        n_steps = max(1, round(duration / self.dt_s))
        v0 = self.v0_mps if self.v0_mps is not None else v0_mps
        return ou_speed_profile(np.random.default_rng(seed), np.array([v0]), n_steps, self.ou, self.dt_s)[0]


Profile = CsvProfile | OUProfile


def parse_profile(value: str, base_dir: Path, dt_s: float = DT_S) -> Profile:
    """Parse a ``rlcf.speed_profile`` value (see the module docstring); CSV files are read now."""
    text = value.strip()
    if text == "ou" or text.startswith("ou:"):
        return _parse_ou(text, dt_s)
    if not text:
        raise ProfileError(f"empty {PARAM_KEY} value")
    path = Path(text)
    if not path.is_absolute():
        path = base_dir / path
    return CsvProfile(path, read_profile_csv(path, dt_s))


def _parse_ou(text: str, dt_s: float) -> OUProfile:
    fields = {f.name for f in dataclasses.fields(OUParams)}
    ou_kw: dict[str, float] = {}
    seed = v0 = duration = None
    body = text[3:] if text.startswith("ou:") else ""
    for item in filter(None, (s.strip() for s in body.split(","))):
        key, sep, val = item.partition("=")
        key = key.strip()
        if not sep:
            raise ProfileError(f"{PARAM_KEY} {text!r}: expected KEY=VALUE, got {item!r}")
        try:
            if key == "seed":
                seed = int(val)
            elif key in ("v0", "duration", *fields):
                num = float(val)
                if not np.isfinite(num):
                    raise ValueError
                if key == "v0":
                    v0 = num
                elif key == "duration":
                    duration = num
                else:
                    ou_kw[key] = num
            else:
                known = ", ".join(["seed", "v0", "duration", *sorted(fields)])
                raise ProfileError(f"{PARAM_KEY} {text!r}: unknown key {key!r} (known: {known})")
        except ValueError as exc:
            if isinstance(exc, ProfileError):
                raise
            raise ProfileError(f"{PARAM_KEY} {text!r}: {key}={val!r} is not a number") from None
    if duration is not None and duration <= 0:
        raise ProfileError(f"{PARAM_KEY} {text!r}: duration must be positive")
    if v0 is not None and v0 < 0:
        raise ProfileError(f"{PARAM_KEY} {text!r}: v0 must be non-negative")
    try:
        ou = OUParams(**ou_kw)
    except ValueError as exc:
        raise ProfileError(f"{PARAM_KEY} {text!r}: {exc}") from None
    return OUProfile(ou, seed, v0, duration, dt_s)


def read_profile_csv(path: Path, dt_s: float = DT_S) -> np.ndarray:
    """Speeds every ``dt_s`` from a ``time,speed`` or canonical ``time,speed_0,...`` CSV, m/s."""
    if not path.is_file():
        raise ProfileError(f"speed profile {path} does not exist")
    try:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as exc:
        raise ProfileError(f"speed profile {path}: cannot read ({exc})") from None
    if len(rows) < 2:
        raise ProfileError(f"speed profile {path}: needs a header and at least one row")
    header = [h.strip() for h in rows[0]]
    col = "speed" if "speed" in header else "speed_0"
    if "time" not in header or col not in header:
        raise ProfileError(f"speed profile {path}: header {header} needs 'time' and 'speed' (or canonical 'speed_0')")
    it, iv = header.index("time"), header.index(col)
    times, speeds = [], []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            times.append(float(row[it]))
            speeds.append(float(row[iv]))
        except (ValueError, IndexError):
            raise ProfileError(
                f"speed profile {path}: line {lineno} is not numeric in columns time and {col}"
            ) from None
    t, v = np.array(times), np.array(speeds)
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise ProfileError(f"speed profile {path}: NaN or inf values")
    if np.any(np.diff(t) <= 0):
        raise ProfileError(f"speed profile {path}: time must be strictly increasing")
    if np.any(v < 0):
        raise ProfileError(f"speed profile {path}: negative speeds")
    t = t - t[0]
    grid = np.arange(0.0, t[-1] + 0.5 * dt_s, dt_s)
    return np.interp(grid, t, v)


def write_profile_csv(path: Path, speeds_mps: np.ndarray, dt_s: float = DT_S) -> None:
    """Write a ``time,speed`` profile (s, m/s), one row per step."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", "speed"])
        for k, v in enumerate(np.asarray(speeds_mps, dtype=float)):
            w.writerow([f"{k * dt_s:.6g}", f"{v:.6f}"])
