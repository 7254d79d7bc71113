"""What a run keeps while it drives: ``trajectories.csv``, the plots' time series, collisions; and, from them and
the per-vehicle statistics, ``metrics.json``.

The control loop (:mod:`sumo_rlcf.sumo.runner`) hands each step's readings over; nothing here steers a vehicle.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from sumo_rlcf.sumo.adapter import Simulation
from sumo_rlcf.sumo.metrics import LoopCounter, VehicleStats, section_flows

SERIES_VEHICLES = 8
"""Vehicles (the first to depart) whose full time series are kept for the plots."""
TRAJECTORY_COLUMNS = [
    "time",
    "vehicle",
    "vtype",
    "controlled",
    "lane",
    "pos",
    "speed",
    "accel",
    "gap",
    "leader",
    "leader_speed",
]


@dataclass
class Vehicle:
    """One vehicle the run observes (selected or scripted), from its departure."""

    slot: int
    vtype: str
    policy: str | None
    """The RL policy selected for it (in an IDM run: the one it stands in for)."""
    profile: np.ndarray | None
    """Remaining scripted speeds, m/s every step from departure; ``None`` once done."""
    start_step: int
    min_gap_m: float
    role: str
    """``'rl'``, ``'idm'`` or ``'profile'`` (scripted by ``rlcf.speed_profile``, also after its end)."""
    depart_s: float
    arrival_s: float | None = None
    profile_end_s: float | None = None
    profile_file: str | None = None
    """The CSV a scripted vehicle replays (``None`` for OU profiles)."""
    style: dict[str, float] | None = None
    """Driver style for a style-conditioned policy (``None`` otherwise)."""


class Recorder:
    """Trajectory rows, the plotted vehicles' series, the speed spread and the collisions of one run."""

    def __init__(self, sim: Simulation, dt_s: float, lookahead_m: float, trajectory_file: TextIO | None,
                 period_s: float) -> None:
        self.sim, self.lookahead_m = sim, lookahead_m
        self.collision_events: list[dict] = []
        self._colliding: set[tuple[str, str]] = set()
        self._vtype_of: dict[str, str] = {}
        self._min_gap_of: dict[str, float] = {}
        self.samples: list[tuple] = []
        """(time s, slots, speed, accel, gap) of the plotted vehicles, every step."""
        self.spread: list[tuple[float, float, float, int]] = []
        """(time s, mean speed m/s, std of speed m/s, vehicles) over all vehicles, at the trajectory samples."""
        self._writer = csv.writer(trajectory_file) if trajectory_file else None
        if self._writer:
            self._writer.writerow(TRAJECTORY_COLUMNS)
        self._every = max(1, round(period_s / dt_s)) if period_s > 0 else 0

    def departed(self, vid: str, vtype: str) -> None:
        self._vtype_of[vid] = vtype

    def arrived(self, vid: str) -> None:
        self._vtype_of.pop(vid, None)
        self._min_gap_of.pop(vid, None)

    def due(self, k: int) -> bool:
        """Whether step ``k`` writes trajectory rows."""
        return self._writer is not None and k % self._every == 0

    def collisions(self, t: float) -> None:
        """SUMO's collisions of this step; a pair still colliding from the last step is the same event."""
        pairs = set()
        for c in self.sim.collisions():
            pair = (c.collider, c.victim)
            pairs.add(pair)
            if pair not in self._colliding:
                self.collision_events.append(
                    {
                        "time": round(t, 3),
                        "collider": c.collider,
                        "victim": c.victim,
                        "type": c.type,
                        "lane": c.lane,
                        "pos": round(c.pos_m, 3),
                    }
                )
        self._colliding = pairs

    def trajectories(self, t: float, last: tuple, ids: list[str], index: dict[str, int],
                     vehicles: dict[str, Vehicle]) -> None:
        """Rows of every running vehicle: the observed ones from the step's readings ``last`` (speed, accel,
        leaders, gap, leader speed, driven), the others read from SUMO."""
        sim = self.sim
        rows = []
        tt = f"{t:.2f}"
        speed_of: dict[str, float] = {}
        if last:
            v, a, leaders, gap, vl, driven = last
            lanes = sim.lanes(ids)
            pos = sim.lane_positions_m(ids)
            speed_of.update(zip(ids, v.tolist()))
            for i, vid in enumerate(ids):
                rows.append(
                    (tt, vid, vehicles[vid].vtype, int(driven[i]), lanes[i], pos[i], v[i], a[i], gap[i], leaders[i], vl[i])
                )
        observed = index if last else {}
        others = [x for x in sim.running() if x not in observed]
        if others:
            for vid in others:
                if vid not in self._min_gap_of:
                    self._min_gap_of[vid] = sim.min_gap_m(vid)
                    self._vtype_of.setdefault(vid, sim.vehicle_type(vid))
            ov = sim.speeds_mps(others)
            oa = sim.accelerations_mps2(others)
            ol, og = sim.leaders(others, np.array([self._min_gap_of[x] for x in others]), self.lookahead_m)
            olanes = sim.lanes(others)
            opos = sim.lane_positions_m(others)
            speed_of.update(zip(others, ov.tolist()))
            missing = [lead for lead in ol if lead and lead not in speed_of]
            if missing:
                speed_of.update(zip(missing, sim.speeds_mps(missing).tolist()))
            for i, vid in enumerate(others):
                lv = speed_of[ol[i]] if ol[i] else np.nan
                rows.append((tt, vid, self._vtype_of[vid], 0, olanes[i], opos[i], ov[i], oa[i], og[i], ol[i], lv))
        if rows:
            speeds = np.array([r[6] for r in rows])
            self.spread.append((t, float(speeds.mean()), float(speeds.std()), len(rows)))
        self._writer.writerows(
            (
                r[0],
                r[1],
                r[2],
                r[3],
                r[4],
                f"{r[5]:.3f}",
                f"{r[6]:.4f}",
                f"{r[7]:.4f}",
                f"{r[8]:.3f}" if np.isfinite(r[8]) else "",
                r[9],
                f"{r[10]:.4f}" if r[9] else "",
            )
            for r in rows
        )

    def series(self, vehicles: dict[str, Vehicle], loops: dict[str, LoopCounter], loop_edge: dict[str, str],
               begin_s: float, end_s: float) -> dict:
        """Time series for the plots: the first :data:`SERIES_VEHICLES` vehicles, the speed spread, the flows."""
        out: dict = {"order": [vid for vid, x in sorted(vehicles.items(), key=lambda kv: kv[1].slot)]}
        per: dict[int, list] = {}
        for t, slots, v, a, g in self.samples:
            for j, s in enumerate(slots.tolist()):
                per.setdefault(s, []).append((t, v[j], a[j], g[j]))
        by_slot = {x.slot: (vid, x) for vid, x in vehicles.items()}
        out["vehicles"] = {
            by_slot[s][0]: {
                "role": by_slot[s][1].role,
                **dict(zip(("time", "speed", "accel", "gap"), map(np.array, zip(*rows)))),
            }
            for s, rows in sorted(per.items())
        }
        if self.spread:
            t, mean, std, n = map(np.array, zip(*self.spread))
            out["spread"] = {"time": t, "mean": mean, "std": std, "n": n}
        out["flows"] = section_flows(loops, loop_edge, begin_s, end_s) if loops else {}
        return out


def vehicle_figures(vehicles: dict[str, Vehicle], stats: VehicleStats) -> dict[str, dict]:
    """``metrics.json``'s per-vehicle entries."""
    out = {}
    for vid, x in vehicles.items():
        out[vid] = {
            "vtype": x.vtype,
            "role": x.role,
            "policy": x.policy,
            **({"style": x.style} if x.style else {}),
            "depart": round(x.depart_s, 3),
            "arrival": None if x.arrival_s is None else round(x.arrival_s, 3),
            "profile_end": None if x.profile_end_s is None else round(x.profile_end_s, 3),
            "profile_file": x.profile_file,
            **stats.summary(x.slot),
        }
    return out


def fleet_figures(per_vehicle: dict[str, dict], spread: list[tuple[float, float, float, int]]) -> dict:
    """Safety, comfort and speed figures over the selected vehicles (RL, or their IDM stand-ins; not scripted
    leaders), and the speed spread over all vehicles (its mean over the last 60 s and its maximum)."""
    followers = {k: m for k, m in per_vehicle.items() if m["policy"] is not None and m["steps"]}
    gaps = [(m["min_gap"], k) for k, m in followers.items() if m["min_gap"] is not None]
    ttcs = [(m["min_ttc"], k) for k, m in followers.items() if m["min_ttc"] is not None]
    steps = sum(m["steps"] for m in followers.values())
    mean_speed = sum(m["mean_speed"] * m["steps"] for m in followers.values()) / steps if steps else None
    stds = [m["accel_std"] for m in followers.values()]
    spread_std = np.array([s[2] for s in spread]) if spread else np.zeros(0)
    times = np.array([s[0] for s in spread]) if spread else np.zeros(0)
    last = times >= (times[-1] - 60.0) if times.size else np.zeros(0, dtype=bool)
    return {
        "min_gap": min(gaps)[0] if gaps else None,
        "min_gap_vehicle": min(gaps)[1] if gaps else None,
        "min_ttc": min(ttcs)[0] if ttcs else None,
        "min_ttc_vehicle": min(ttcs)[1] if ttcs else None,
        "mean_speed": mean_speed,
        "mean_accel_std": float(np.mean(stds)) if stds else None,
        "max_peak_jerk": max((m["peak_jerk"] for m in followers.values()), default=None),
        "speed_spread": {
            "mean_last_60s": float(spread_std[last].mean()) if spread_std.size else None,
            "max": float(spread_std.max()) if spread_std.size else None,
        },
    }


def share_figures(per_vehicle: dict[str, dict], target_pct: float | None, candidates: int) -> dict | None:
    """``--rl-share``: the target, the selected vehicles drawn from, and the share realized."""
    if target_pct is None:
        return None
    driven = sum(1 for m in per_vehicle.values() if m["policy"] is not None)
    return {
        "target_pct": target_pct,
        "candidates": candidates,
        "realized_pct": 100.0 * driven / candidates if candidates else None,
    }
