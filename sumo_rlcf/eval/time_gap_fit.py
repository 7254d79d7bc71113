"""The measurement side of a styled model's time-gap map (``sumo_rlcf.model.time_gap_map`` explains the map):
the model driven without its map behind smooth synthetic leaders at every node of a grid, and the equilibrium
table behind ``FOLLOW_V_DES_BAND``."""

from __future__ import annotations

import itertools
from dataclasses import fields, replace

import numpy as np

from sumo_rlcf.core.leader import smooth_leaders
from sumo_rlcf.core.reward import RewardParams, params_rows
from sumo_rlcf.core.rollout import follow_speed_profile
from sumo_rlcf.eval.metrics import FOLLOWING_LEADER_FRAC, following_time_gap_rows
from sumo_rlcf.model.time_gap_map import TimeGapMap, t_input_axis

FOLLOW_V_DES_BAND = (20.0, 25.0)
"""The v_des fed to the car-following policy, m/s: each driver's own, clipped into this band (the free policy
keeps the driver's own). The follow reward has no v_des, so the policy's v_des input only tells it which leaders
to expect; but behind constant-speed leaders the shipped policy keeps its equilibrium time gap best when fed
20-25 m/s, whatever the driver's v_des (``python -m sumo_rlcf.time_gap_map``: mean relative error of the
equilibrium time gap 0.09-0.10 fed 20-25 m/s for drivers of v_des 10-35 m/s, against 0.27 for v_des 10 and 0.14
for v_des 35 fed their own)."""


MAP_SEED = 20261214
"""Seed of the smooth leaders the map is measured behind (neither the training gate's 12346 nor measured data)."""


MAP_LEADERS = "shifted"
"""How the map's smooth leaders (``core.leader.smooth_leaders``: about 9 m/s, at most 13.5 m/s, |a| <= 2.1 m/s^2) meet a
driver of desired speed v_des. ``"shifted"`` (the shipped map): slowed, where v_des is low, until the fastest stays
at or below the following regime's 0.9 v_des (speeds times min(1, 0.9 v_des / max)), and repeated shifted up by
each of ``MAP_LEADER_SHIFTS_MPS`` that keeps it there: never faster accelerations than measured-like leaders, speeds
up to the regime's limit, and no leader the driver cannot keep up with (whose catch-up gaps would count as
following). ``"scaled"`` (the first styled model's map): speeds times v_des / 15, which also
multiplies the accelerations, 2.3 times at v_des 35, leaders harsher than measured ones at any speed. Per
follower-speed band the policies keep the same time gap behind the shifted leaders as behind the NGSIM leaders
(``training/experiments/map_leaders_by_speed.py``), and not behind the scaled ones at high v_des
(docs/research-log.md)."""


MAP_LEADER_SHIFTS_MPS = (0.0, 5.0, 10.0)
"""Speed shifts of the ``"shifted"`` map leaders, m/s."""


LEADER_SCHEMES = ("shifted", "scaled")


MAP_GRID = {"T": 12, "g_min": 5, "v_des": 6}
"""Nodes per axis of the fitted map, evenly spaced over each trained range (T: plus ``MAP_T_ABOVE``)."""


MAP_T_ABOVE = 3
"""T-input nodes continuing the trained range's node spacing above it (12 nodes over 0.6-2.5 s, then 2.67, 2.85
and 3.02 s; ``pack --map-t-above N``, 0: the trained range only)."""


def fit_time_gap_map(model, grid: dict[str, int] | None = None, n_leaders: int = 40, duration_s: float = 120.0,
                     seed: int = MAP_SEED, t_above: int = MAP_T_ABOVE, t_below: int = 0,
                     leaders: str = MAP_LEADERS, t_floor: float | None = None) -> TimeGapMap:
    """Measure the time gap ``model`` (a ``StyledModel``; any map it has is ignored) keeps behind smooth synthetic
    leaders (``leaders``: ``MAP_LEADERS``) at every node of ``grid`` (nodes per axis evenly over the trained ranges,
    default ``MAP_GRID``; T inputs continued by ``t_above`` nodes above the trained range and ``t_below`` below it,
    down to ``t_floor`` if given;
    b_comf and a_max at the model's defaults). The driver's requested T (the reward's, for the regime and the free
    policy) is the input clipped into the trained range."""
    grid = MAP_GRID if grid is None else grid
    raw = model.without_time_gap_map()
    axes = {k: np.linspace(*raw.style.bounds(k), int(grid[k])) for k in ("g_min", "v_des")}
    axes = {"T": t_input_axis(raw.style, grid["T"], t_above, t_below, t_floor), **axes}
    T, G, V = (a.ravel() for a in np.meshgrid(axes["T"], axes["g_min"], axes["v_des"], indexing="ij"))
    req = raw.style_params(None, T=np.clip(T, *raw.style.bounds("T")), g_min=G, v_des=V)
    kept = smooth_leader_time_gaps(raw, req, replace(raw.policy_inputs(req), T=T), seed, n_leaders, duration_s, leaders)
    if np.any(np.isnan(kept)):
        raise ValueError("time-gap map: a grid node has no following-regime steps behind the smooth leaders")
    kept = kept.reshape(axes["T"].size, axes["g_min"].size, axes["v_des"].size)
    desc = f"gate.smooth_leaders(seed={seed}, n={n_leaders}, {duration_s:g} s) {leader_description(leaders)}"
    return TimeGapMap(axes["T"], axes["g_min"], axes["v_des"], np.moveaxis(kept, 0, -1), desc)


def leader_description(leaders: str) -> str:
    """How the map's leaders meet the drivers, in words (recorded in the map); ``ValueError`` for an unknown
    scheme."""

    if leaders == "shifted":
        shifts = ", ".join(f"{x:g}" for x in MAP_LEADER_SHIFTS_MPS)
        return f"x min(1, 0.9 v_des / max) + each of {shifts} m/s keeping max <= 0.9 v_des"
    if leaders == "scaled":
        return f"x v_des / {RewardParams().v_des:g}"
    raise ValueError(f"time-gap map leaders must be one of {LEADER_SCHEMES}, got {leaders!r}")


def map_leader_rows(v_des: np.ndarray, base_max: float, leaders: str = MAP_LEADERS):
    """``(driver index, speed factor, speed shift m/s)`` per leader set a driver of ``v_des`` (``(n,)``) meets under
    the scheme ``leaders`` (``MAP_LEADERS``), for smooth leaders no faster than ``base_max``."""

    idx = np.arange(v_des.size)
    if leaders == "scaled":
        return idx, v_des / RewardParams().v_des, np.zeros(v_des.size)
    top = FOLLOWING_LEADER_FRAC * v_des
    scale = np.minimum(1.0, top / base_max)
    rows = [(i, c, s) for s in MAP_LEADER_SHIFTS_MPS for i, c, t in zip(idx, scale, top) if base_max * c + s <= t + 1e-9]
    i, c, s = (np.array(x) for x in zip(*rows))
    order = np.argsort(i, kind="stable")
    return i[order], c[order], s[order].astype(float)


def map_leader_runs(model, drivers, fed, seed: int = MAP_SEED, n_leaders: int = 40, duration_s: float = 120.0,
                    leaders: str = MAP_LEADERS):
    """The drivers ``drivers`` (``RewardParams``, fields scalars or ``(n,)``), their car-following policy fed ``fed``
    (``StyledModel.accel_fn_fed``), each behind every map leader it meets (``core.leader.smooth_leaders`` of ``seed``, met
    as ``leaders`` says: ``MAP_LEADERS``), started at ``g_min + (fed T) v_l(0)``, in one batched rollout:
    ``(row, n, leader_speed, trajectory, rows)``, ``row`` the driver of each rollout row, ``n`` the number of drivers
    and ``rows`` the drivers' parameters repeated per rollout row."""

    leader_description(leaders)  # the scheme's check
    base = smooth_leaders(model.params.dt, seed, n_leaders, duration_s)
    n = np.broadcast(*(np.asarray(getattr(p, k)) for p in (drivers, fed) for k in ("T", "g_min", "v_des"))).size
    row, scale, shift = map_leader_rows(np.broadcast_to(np.asarray(drivers.v_des, dtype=float), (n,)), base.max(), leaders)
    L = base.shape[0]
    row, scale, shift = np.repeat(row, L), np.repeat(scale, L), np.repeat(shift, L)  # every driver x shift, per leader
    lv = np.tile(base, (row.size // L, 1)) * scale[:, None] + shift[:, None]

    def rep(p):  # each driver's row once per leader it meets
        return replace(p, **{f.name: np.asarray(getattr(p, f.name))[row] for f in fields(p) if np.ndim(getattr(p, f.name)) == 1})

    d, f = rep(drivers), rep(fed)
    tr = follow_speed_profile(model.accel_fn_fed(d, f), lv, lv[:, 0], d.g_min + f.T * lv[:, 0], 0.0, model.params.dt)
    return row, n, lv, tr, d


def smooth_leader_time_gaps(model, drivers, fed, seed: int = MAP_SEED, n_leaders: int = 40,
                            duration_s: float = 120.0, leaders: str = MAP_LEADERS) -> np.ndarray:
    """Mean following time gap ``(g - g_min) / v``, s, per row of the drivers ``drivers`` (``RewardParams``, fields
    scalars or ``(n,)``) whose car-following policy is fed ``fed``, behind the map's leaders (``map_leader_runs``);
    pooled over the leaders' following-regime steps (as ``eval.metrics.following_time_gap``), NaN for a row without any.
    ``(n,)``."""

    row, n, lv, tr, d = map_leader_runs(model, drivers, fed, seed, n_leaders, duration_s, leaders)
    tg, cnt = following_time_gap_rows(tr, lv, params_rows(d))
    num = np.bincount(row, np.nan_to_num(tg) * cnt, minlength=n)
    cnt = np.bincount(row, cnt, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, num / cnt, np.nan)


EQ_T = (0.6, 1.0, 1.5, 2.0, 2.5)


EQ_G_MIN = (1.0, 2.5, 5.0)


EQ_SPEED_FRACTIONS = (0.5, 0.7, 0.9)


def equilibrium_errors(model, driver_v_des: float, v_des_inputs, duration_s: float = 120.0) -> list[dict]:
    """Per v_des fed to the car-following policy: the relative error ``|tg - T| / T`` of the time gap
    ``(g - g_min) / v`` the model (no time-gap map) ends at behind constant-speed leaders, over T ``EQ_T`` x
    g_min ``EQ_G_MIN`` x leader speed ``EQ_SPEED_FRACTIONS`` x ``driver_v_des`` (the free policy is fed
    ``driver_v_des``), each follower started at g_min + T v_l: ``{"v_des_input", "mean", "max", "within_15pct",
    "collisions"}``."""

    combos = list(itertools.product(EQ_T, EQ_G_MIN, EQ_SPEED_FRACTIONS))
    T, G = np.array([c[0] for c in combos]), np.array([c[1] for c in combos])
    vl = np.array([c[2] for c in combos]) * driver_v_des
    style = {"T": T, "g_min": G, "v_des": np.full(T.size, driver_v_des)}
    steps = int(round(duration_s / model.params.dt))
    out = []
    for vin in v_des_inputs:
        # a band [vin, vin] feeds every driver's follow policy vin (and drops the time-gap map)
        fn = model.with_follow_v_des((vin, vin)).with_style(**style)
        tr = follow_speed_profile(fn, np.repeat(vl[:, None], steps + 1, axis=1), vl, G + T * vl, 0.0, model.params.dt)
        err = np.abs((tr.gap[:, -1] - G) / vl - T) / T
        out.append({"v_des_input": float(vin), "mean": float(err.mean()), "max": float(err.max()),
                    "within_15pct": float(np.mean(err <= 0.15)), "collisions": int(tr.collided.sum())})
    return out


