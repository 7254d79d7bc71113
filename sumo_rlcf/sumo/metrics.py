"""Streaming run statistics: per-vehicle comfort and safety figures, induction-loop flows.

Pure numpy, updated once per step with arrays, so a run of thousands of
vehicles keeps no per-step history beyond what the plots need.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from sumo_rlcf.eval.metrics import following_regime

FLOW_BIN_S = 60.0
"""Width of the flow time series bins, s."""
FLOW_AVG_S = 300.0
"""Window of the moving average behind ``max_flow_5min_vph`` and ``sustained_flow_vph``, s."""


class VehicleStats:
    """Per-vehicle running sums, indexed by a slot number given at departure."""

    def __init__(self, dt_s: float, capacity: int = 64) -> None:
        self.dt_s = dt_s
        self._n = 0
        self._alloc(capacity)

    def _alloc(self, cap: int) -> None:
        def grow(name: str, fill: float) -> None:
            new = np.full(cap, fill)
            if hasattr(self, name):
                old = getattr(self, name)
                new[: old.size] = old
            setattr(self, name, new)

        for name, fill in (
            ("steps", 0.0),
            ("sum_a", 0.0),
            ("sum_a2", 0.0),
            ("sum_v", 0.0),
            ("peak_jerk", 0.0),
            ("prev_a", np.nan),
            ("min_gap", np.inf),
            ("min_ttc", np.inf),
            ("tg_sum", 0.0),
            ("tg_n", 0.0),
            ("ref_g_min", np.nan),
            ("ref_v_des", np.nan),
        ):
            grow(name, fill)

    def new_slot(self) -> int:
        if self._n == self.steps.size:
            self._alloc(2 * self._n)
        self._n += 1
        return self._n - 1

    def set_driver(self, slot: int, g_min_m: float, v_des_mps: float) -> None:
        """The driver's minimum gap and desired speed, which the mean following time gap of ``slot`` is measured
        with (a vehicle without them has none)."""
        self.ref_g_min[slot], self.ref_v_des[slot] = g_min_m, v_des_mps

    def update(self, slots: np.ndarray, speed: np.ndarray, accel: np.ndarray, gap: np.ndarray, ttc: np.ndarray,
               leader_speed: np.ndarray | None = None) -> None:
        """One step for the vehicles in ``slots``: m/s, realized m/s^2, bumper gap m, TTC s; with ``leader_speed``
        (m/s, NaN: no leader) also the time gap ``(g - g_min) / v`` of the drivers ``set_driver`` named, in the
        following regime of the time-gap checks (``eval.metrics.following_regime``)."""
        if leader_speed is not None:
            g_min = self.ref_g_min[slots]
            sel = following_regime(speed, leader_speed, self.ref_v_des[slots]) & np.isfinite(gap) & np.isfinite(g_min)
            self.tg_sum[slots] += np.where(sel, (gap - np.nan_to_num(g_min)) / np.where(sel, speed, 1.0), 0.0)
            self.tg_n[slots] += sel
        self.steps[slots] += 1
        self.sum_a[slots] += accel
        self.sum_a2[slots] += accel * accel
        self.sum_v[slots] += speed
        prev = self.prev_a[slots]
        jerk = np.abs(accel - prev) / self.dt_s
        self.peak_jerk[slots] = np.where(np.isnan(prev), self.peak_jerk[slots], np.fmax(self.peak_jerk[slots], jerk))
        self.prev_a[slots] = accel
        self.min_gap[slots] = np.minimum(self.min_gap[slots], gap)
        self.min_ttc[slots] = np.minimum(self.min_ttc[slots], ttc)

    def break_jerk(self, slot: int) -> None:
        """Forget the previous acceleration (after a teleport), so no jerk spans the gap."""
        self.prev_a[slot] = np.nan

    def summary(self, slot: int) -> dict[str, float | int | None]:
        n = self.steps[slot]
        if n == 0:
            return {"steps": 0}
        mean_a = self.sum_a[slot] / n
        var = max(self.sum_a2[slot] / n - mean_a * mean_a, 0.0)
        return {
            "steps": int(n),
            "mean_speed": float(self.sum_v[slot] / n),
            "accel_std": float(np.sqrt(var)),
            "peak_jerk": float(self.peak_jerk[slot]),
            "min_gap": _finite(self.min_gap[slot]),
            "min_ttc": _finite(self.min_ttc[slot]),
            "mean_time_gap": float(self.tg_sum[slot] / self.tg_n[slot]) if self.tg_n[slot] else None,
            "time_gap_steps": int(self.tg_n[slot]),
        }


def _finite(x: float) -> float | None:
    """JSON has no inf: ``None`` stands for 'never' (no leader, never closing in)."""
    return float(x) if np.isfinite(x) else None


class LoopCounter:
    """Vehicles passing one induction loop, counted in :data:`FLOW_BIN_S` bins."""

    def __init__(self, begin_s: float) -> None:
        self.begin_s = begin_s
        self.bins: list[int] = []
        self._last: set[str] = set()

    def update(self, time_s: float, on_loop: tuple[str, ...]) -> None:
        """``on_loop``: vehicles on the loop in the step that ended at ``time_s``; new ones are counted."""
        now = set(on_loop)
        entered = len(now - self._last)
        self._last = now
        b = int((time_s - self.begin_s - 1e-9) // FLOW_BIN_S)
        while len(self.bins) <= b:
            self.bins.append(0)
        self.bins[b] += entered

    def summary(self, end_s: float) -> dict:
        """This loop's flows: see :func:`flow_summary`."""
        return flow_summary(self.bins, self.begin_s, end_s)


def flow_summary(bins: list[int] | np.ndarray, begin_s: float, end_s: float) -> dict:
    """Flows in veh/h from vehicle counts per :data:`FLOW_BIN_S` bin: overall, per bin, best 5 minutes, sustained.

    ``sustained_flow_vph``: the mean flow from the first time the 5-minute
    average reaches 90 % of its maximum until the end (the last, partial bin
    dropped) - in a bottleneck fed beyond capacity, the discharge flow.
    """
    counts = np.asarray(bins, dtype=float)
    duration = max(end_s - begin_s, 1e-9)
    full = counts[: int(duration // FLOW_BIN_S)]
    out = {
        "count": int(counts.sum()),
        "flow_vph": float(counts.sum() / duration * 3600.0),
        "bin_s": FLOW_BIN_S,
        "flow_series_vph": [float(c / FLOW_BIN_S * 3600.0) for c in full],
        "max_flow_5min_vph": None,
        "sustained_flow_vph": None,
    }
    w = int(FLOW_AVG_S // FLOW_BIN_S)
    if full.size >= w:
        avg = np.convolve(full, np.ones(w) / w, mode="valid") / FLOW_BIN_S * 3600.0
        out["max_flow_5min_vph"] = float(avg.max())
        start = int(np.argmax(avg >= 0.9 * avg.max()))
        out["sustained_flow_vph"] = float(full[start:].mean() / FLOW_BIN_S * 3600.0)
    return out


def section_flows(loops: dict[str, LoopCounter], edge_of: dict[str, str], begin_s: float, end_s: float) -> dict:
    """Flows per road section (edge): the counts of all its lanes' loops added up."""
    out = {}
    for edge in sorted(set(edge_of.values())):
        members = sorted(d for d in loops if edge_of[d] == edge)
        n = max(len(loops[d].bins) for d in members)
        total = np.zeros(n)
        for d in members:
            total[: len(loops[d].bins)] += loops[d].bins
        out[edge] = {"loops": members, **flow_summary(total, begin_s, end_s)}
    return out


def tripinfo_figures(path: Path, vehicles: set[str]) -> dict:
    """Mean travel time and time loss (s) of ``vehicles`` that arrived, from SUMO's ``--tripinfo-output``
    (``duration``, ``timeLoss``: the time lost against driving at the vehicle's desired speed); ``None``
    where none arrived or the file is missing."""
    durations, losses = [], []
    if path.is_file():
        for _, el in ET.iterparse(path):
            if el.tag == "tripinfo" and el.get("id") in vehicles:
                durations.append(float(el.get("duration", "nan")))
                losses.append(float(el.get("timeLoss", "nan")))
            el.clear()
    return {
        "trips": len(durations),
        "mean_travel_time": float(np.mean(durations)) if durations else None,
        "mean_time_loss": float(np.mean(losses)) if losses else None,
    }
