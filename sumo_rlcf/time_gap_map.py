"""The time-gap map of a styled model: the requested time gap T -> the T input of its car-following policy.

A style-conditioned policy trained with the paper's reward does not keep the reward's T behind fluctuating
leaders: the safety and jerk terms pull the following gap away from g_opt = g_min + v T, by an amount that
depends on the style (the shipped ``styled``, fed each driver's own T and v_des, keeps 0.77-1.00 s for T 0.6
with g_min 1, and 1.59 s for T 2.5 with g_min 5 at v_des 10, behind the NGSIM leaders of ``styled_check``). A traffic engineer who sets a vType's ``tau``
means the time gap the driver keeps, so a styled model can carry a measured map from the time gap it keeps to
the T it is fed:

1. ``fit_time_gap_map`` drives the model *without* the map behind smooth synthetic leaders
   (``gate.smooth_leaders``, met as ``MAP_LEADERS`` says: shifted up in speed at their own accelerations, or
   scaled by v_des / 15 as in the styled gate; a seed of its own, so neither the training gate's leaders nor the
   measured NGSIM leaders of the issue-5 check are used) for every node of a grid T input x g_min x v_des, and records the mean
   following time gap ``(g - g_min) / v`` (``gate.following_time_gap``'s regime: v > 5 m/s, leader slower than
   0.9 v_des).
2. ``policy_time_gap`` inverts it: per driver, the kept-time-gap curve over the T inputs is interpolated
   bilinearly in (g_min, v_des) from its running maximum (monotone), and the smallest T input whose curve
   reaches the requested T is taken, within the map's T inputs (a time gap the policy keeps at none of them
   gets the nearest end).

The T inputs reach above the trained T range (``MAP_T_ABOVE`` nodes, to 3.02 s against 2.5): fed 2.5, the shipped
policy keeps 18-19 % less than 2.5 s with g_min 5 at v_des 10 and 20 behind the NGSIM leaders (``styled_check`` of
``pack --map-t-above 0``), so no input of its range keeps that request; above its range the kept time gap goes on
growing smoothly with the input at every node, so the map feeds what it measured there. Below the range the inputs
reach only as far as training drew T (``[style.draw]``: the ``t_below_drawn`` nodes, then the lowest T drawn,
``t_floor_drawn``): none for the first styled policy, trained on
0.6-2.5 s, which fed less keeps no smaller gaps at high v_des (fed 0.25 s with g_min 1 at v_des 35 it keeps 1.17 s
behind the scaled leaders, more than fed 0.6 s); 0.43 s and 0.35 s for a policy continued with T drawn down to
0.35 s (``training/experiments/styled_follow_continue.toml``, ``training/styled_follow_anchor.toml``). Requests stay within the trained range, and every
check (``styled_check``: collisions, emergency brake, time gaps) drives the mapped model. The nodes within the
trained range are those of a map without the extensions (the fit measures each node on its own).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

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
"""How the map's smooth leaders (``gate.smooth_leaders``: about 9 m/s, at most 13.5 m/s, |a| <= 2.1 m/s^2) meet a
driver of desired speed v_des. ``"shifted"`` (the shipped map): slowed, where v_des is low, until the fastest stays
at or below the following regime's 0.9 v_des (speeds times min(1, 0.9 v_des / max)), and repeated shifted up by
each of ``MAP_LEADER_SHIFTS_MPS`` that keeps it there: never faster accelerations than measured-like leaders, speeds
up to the regime's limit, and no leader the driver cannot keep up with (whose catch-up gaps would count as
following). ``"scaled"`` (the first styled model's map, README fifth round): speeds times v_des / 15, which also
multiplies the accelerations, 2.3 times at v_des 35, leaders harsher than measured ones at any speed. Per
follower-speed band the policies keep the same time gap behind the shifted leaders as behind the NGSIM leaders
(``training/experiments/map_leaders_by_speed.py``), and not behind the scaled ones at high v_des (README, sixth
round)."""
MAP_LEADER_SHIFTS_MPS = (0.0, 5.0, 10.0)
"""Speed shifts of the ``"shifted"`` map leaders, m/s."""
LEADER_SCHEMES = ("shifted", "scaled")
MAP_GRID = {"T": 12, "g_min": 5, "v_des": 6}
"""Nodes per axis of the fitted map, evenly spaced over each trained range (T: plus ``MAP_T_ABOVE``)."""
MAP_T_ABOVE = 3
"""T-input nodes continuing the trained range's node spacing above it (12 nodes over 0.6-2.5 s, then 2.67, 2.85
and 3.02 s; ``pack --map-t-above N``, 0: the trained range only)."""


@dataclass(frozen=True)
class TimeGapMap:
    """Kept time gap ``time_gap[i, j, k]`` (s) of the policy fed ``T_in[k]`` for drivers ``g_min[i]``, ``v_des[j]``."""

    T_in: tuple[float, ...]
    g_min: tuple[float, ...]
    v_des: tuple[float, ...]
    time_gap: tuple  # nested (len g_min, len v_des, len T_in); arrays and lists are converted
    leaders: str = ""

    def __post_init__(self) -> None:
        tg = np.asarray(self.time_gap, dtype=float)
        for name in ("T_in", "g_min", "v_des"):  # plain tuples of floats, so maps compare and serialise alike
            object.__setattr__(self, name, tuple(float(x) for x in np.asarray(getattr(self, name), dtype=float).ravel()))
        if tg.ndim == 3:
            object.__setattr__(self, "time_gap", tuple(tuple(tuple(float(x) for x in r) for r in m) for m in tg))
        shape = (len(self.g_min), len(self.v_des), len(self.T_in))
        if tg.shape != shape:
            raise ValueError(f"time-gap map: time_gap has shape {tg.shape}, the axes need {shape}")
        for name in ("T_in", "g_min", "v_des"):
            ax = np.asarray(getattr(self, name), dtype=float)
            if ax.size < 2 or np.any(np.diff(ax) <= 0):
                raise ValueError(f"time-gap map: axis {name} must hold at least two increasing values, got {ax.tolist()}")
        if not np.all(np.isfinite(tg)):
            raise ValueError("time-gap map: time_gap contains NaN or inf (a grid node without following-regime steps)")

    def to_dict(self) -> dict:
        return {"T_in": list(self.T_in), "g_min": list(self.g_min), "v_des": list(self.v_des),
                "time_gap": np.asarray(self.time_gap).round(5).tolist(), "leaders": self.leaders}  # fmt: skip

    @classmethod
    def from_dict(cls, d: dict) -> "TimeGapMap":
        return cls(d["T_in"], d["g_min"], d["v_des"], d["time_gap"], d.get("leaders", ""))

    def policy_T(self, T, g_min, v_des) -> np.ndarray | float:
        return policy_time_gap(T, g_min, v_des, np.asarray(self.T_in), np.asarray(self.g_min), np.asarray(self.v_des),
                               np.asarray(self.time_gap, dtype=float))  # fmt: skip


def _bilinear_weights(axis: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower node index, upper node index and the upper node's weight of ``x`` on ``axis`` (clamped to its ends)."""
    xc = np.clip(x, axis[0], axis[-1])
    hi = np.clip(np.searchsorted(axis, xc, side="right"), 1, axis.size - 1)
    lo = hi - 1
    w = (xc - axis[lo]) / (axis[hi] - axis[lo])
    return lo, hi, w


def policy_time_gap(T, g_min, v_des, T_in: np.ndarray, g_axis: np.ndarray, v_axis: np.ndarray, kept: np.ndarray):
    """The policy's T input for drivers who request the time gap ``T`` (s), given the kept time gaps ``kept``
    ``(len g_axis, len v_axis, len T_in)`` of the policy fed ``T_in``. ``T``, ``g_min``, ``v_des``: scalars or
    ``(n,)`` arrays (broadcast); returns the same shape, within ``[T_in[0], T_in[-1]]``."""
    T, g, v = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (T, g_min, v_des)))
    scalar = T.ndim == 0
    T, g, v = (np.atleast_1d(x).ravel() for x in (T, g, v))
    env = np.maximum.accumulate(kept, axis=-1)  # a monotone kept-gap curve per node
    gl, gh, gw = _bilinear_weights(g_axis, g)
    vl, vh, vw = _bilinear_weights(v_axis, v)
    curve = ((1 - gw) * (1 - vw))[:, None] * env[gl, vl] + ((1 - gw) * vw)[:, None] * env[gl, vh] \
        + (gw * (1 - vw))[:, None] * env[gh, vl] + (gw * vw)[:, None] * env[gh, vh]  # fmt: skip
    # the smallest T input whose curve reaches T (a plateau's first node); below the curve: T_in[0], above: T_in[-1]
    k = np.clip((curve < T[:, None]).sum(axis=1), 1, T_in.size - 1)
    rows = np.arange(T.size)
    c0, c1 = curve[rows, k - 1], curve[rows, k]
    frac = np.where(c1 > c0, (T - c0) / np.where(c1 > c0, c1 - c0, 1.0), 0.0)  # flat: the plateau's first input
    out = np.clip(T_in[k - 1] + np.clip(frac, 0.0, 1.0) * (T_in[k] - T_in[k - 1]), T_in[0], T_in[-1])
    return float(out[0]) if scalar else out


def t_node_step(style, n_trained: int) -> float:
    """Spacing of the map's T inputs, s: ``n_trained`` nodes evenly over the trained T range."""
    lo, hi = style.bounds("T")
    return (hi - lo) / (int(n_trained) - 1)


def t_input_axis(style, n_trained: int, n_above: int, n_below: int = 0, floor: float | None = None) -> np.ndarray:
    """The map's T inputs, s: ``n_trained`` nodes evenly over the trained T range, continued at the same spacing
    by ``n_above`` nodes above it and ``n_below`` below it, and preceded by ``floor`` if given (below them all;
    all inputs must stay positive)."""
    for name, n in (("above", n_above), ("below", n_below)):
        if int(n) != n or n < 0:
            raise ValueError(f"T-input nodes {name} the trained range must be a whole number >= 0, got {n!r}")
    axis = style.bounds("T")[0] + t_node_step(style, n_trained) * np.arange(-int(n_below), int(n_trained) + int(n_above))
    if floor is not None:
        if not floor < axis[0]:
            raise ValueError(f"T-input floor {floor:.3g} s must lie below the lowest node, {axis[0]:.3g} s")
        axis = np.concatenate([[float(floor)], axis])
    if axis[0] <= 0:
        raise ValueError(f"{int(n_below)} T-input nodes below the trained range reach {axis[0]:.3g} s: inputs must stay positive")
    return axis


def t_below_drawn(style, n_trained: int) -> int:
    """T-input nodes below the normalisation range, at the map's node spacing, that stay within the range T was
    drawn from in training (``[style.draw]``; 0 when it was drawn over the input range only)."""
    return int(np.floor((style.bounds("T")[0] - style.draw_bounds("T")[0]) / t_node_step(style, n_trained) + 1e-9))


def t_floor_drawn(style, n_trained: int) -> float | None:
    """The lowest T training drew (``[style.draw]``), as one more T input below the ``t_below_drawn`` nodes, where
    it lies below them (None where it is one of them, or T was drawn over the input range only): the map then
    reaches every input the policy was trained on."""
    floor = style.draw_bounds("T")[0]
    lowest = style.bounds("T")[0] - t_node_step(style, n_trained) * t_below_drawn(style, n_trained)
    return floor if floor < lowest - 1e-6 else None


def fit_time_gap_map(model, grid: dict[str, int] | None = None, n_leaders: int = 40, duration_s: float = 120.0,
                     seed: int = MAP_SEED, t_above: int = MAP_T_ABOVE, t_below: int = 0,
                     leaders: str = MAP_LEADERS, t_floor: float | None = None) -> TimeGapMap:  # fmt: skip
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
    from sumo_rlcf.reward import RewardParams

    if leaders == "shifted":
        shifts = ", ".join(f"{x:g}" for x in MAP_LEADER_SHIFTS_MPS)
        return f"x min(1, 0.9 v_des / max) + each of {shifts} m/s keeping max <= 0.9 v_des"
    if leaders == "scaled":
        return f"x v_des / {RewardParams().v_des:g}"
    raise ValueError(f"time-gap map leaders must be one of {LEADER_SCHEMES}, got {leaders!r}")


def map_leader_rows(v_des: np.ndarray, base_max: float, leaders: str = MAP_LEADERS):
    """``(driver index, speed factor, speed shift m/s)`` per leader set a driver of ``v_des`` (``(n,)``) meets under
    the scheme ``leaders`` (``MAP_LEADERS``), for smooth leaders no faster than ``base_max``."""
    from sumo_rlcf.gate import FOLLOWING_LEADER_FRAC
    from sumo_rlcf.reward import RewardParams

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
                    leaders: str = MAP_LEADERS):  # fmt: skip
    """The drivers ``drivers`` (``RewardParams``, fields scalars or ``(n,)``), their car-following policy fed ``fed``
    (``StyledModel.accel_fn_fed``), each behind every map leader it meets (``gate.smooth_leaders`` of ``seed``, met
    as ``leaders`` says: ``MAP_LEADERS``), started at ``g_min + (fed T) v_l(0)``, in one batched rollout:
    ``(row, n, leader_speed, trajectory, rows)``, ``row`` the driver of each rollout row, ``n`` the number of drivers
    and ``rows`` the drivers' parameters repeated per rollout row."""
    from sumo_rlcf.gate import smooth_leaders
    from sumo_rlcf.simulate import follow_speed_profile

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
                            duration_s: float = 120.0, leaders: str = MAP_LEADERS) -> np.ndarray:  # fmt: skip
    """Mean following time gap ``(g - g_min) / v``, s, per row of the drivers ``drivers`` (``RewardParams``, fields
    scalars or ``(n,)``) whose car-following policy is fed ``fed``, behind the map's leaders (``map_leader_runs``);
    pooled over the leaders' following-regime steps (as ``gate.following_time_gap``), NaN for a row without any.
    ``(n,)``."""
    from sumo_rlcf.gate import following_time_gap_rows
    from sumo_rlcf.styled import params_rows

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
    import itertools

    from sumo_rlcf.simulate import follow_speed_profile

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
                    "within_15pct": float(np.mean(err <= 0.15)), "collisions": int(tr.collided.sum())})  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> int:
    """``python -m sumo_rlcf.time_gap_map [--model styled]``: the equilibrium table behind ``FOLLOW_V_DES_BAND``."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m sumo_rlcf.time_gap_map", description=main.__doc__)
    ap.add_argument("--model", default="styled", help="styled model (shipped name or path)")
    ap.add_argument("--v-des", type=float, nargs="+", default=[10.0, 15.0, 20.0, 25.0, 30.0, 35.0],
                    help="driver v_des values (rows), m/s")
    ap.add_argument("--inputs", type=float, nargs="+", default=[10.0, 15.0, 20.0, 22.5, 25.0, 30.0, 35.0],
                    help="v_des values fed to the car-following policy (columns), m/s")
    args = ap.parse_args(argv)
    from sumo_rlcf import load_model

    try:
        model = load_model(args.model)
        if not getattr(model, "style", None):
            raise ValueError(f"{args.model} is not a style-conditioned model")
        table = {vd: equilibrium_errors(model, vd, args.inputs) for vd in args.v_des}  # before printing anything
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("mean relative error of the equilibrium time gap behind constant-speed leaders "
          f"(T {EQ_T} x g_min {EQ_G_MIN} x leader {EQ_SPEED_FRACTIONS} v_des); rows: driver v_des, columns: v_des fed "
          "to the car-following policy")  # fmt: skip
    print("driver v_des | " + " | ".join(f"{x:g}" for x in args.inputs))
    for vd, rows in table.items():
        print(f"{vd:g} | " + " | ".join(f"{r['mean']:.3f}" + (f" ({r['collisions']} coll.)" if r["collisions"] else "") for r in rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
