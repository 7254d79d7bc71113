"""The time-gap map of a styled model: the requested time gap T -> the T input of its car-following policy.

A style-conditioned policy trained with the paper's reward does not keep the reward's T behind fluctuating
leaders: the safety and jerk terms pull the following gap away from g_opt = g_min + v T, by an amount that
depends on the style (the shipped ``styled``, fed each driver's own T and v_des, keeps 0.77-1.00 s for T 0.6
with g_min 1, and 1.59 s for T 2.5 with g_min 5 at v_des 10, behind the NGSIM leaders of ``styled_check``). A traffic engineer who sets a vType's ``tau``
means the time gap the driver keeps, so a styled model can carry a measured map from the time gap it keeps to
the T it is fed:

1. ``eval.time_gap_fit.fit_time_gap_map`` drives the model *without* the map behind smooth synthetic leaders
   (``core.leader.smooth_leaders``, met as ``MAP_LEADERS`` says: shifted up in speed at their own accelerations, or
   scaled by v_des / 15 as in the styled gate; a seed of its own, so neither the training gate's leaders nor the
   measured NGSIM leaders of ``styled_check`` are used) for every node of a grid T input x g_min x v_des, and records the mean
   following time gap ``(g - g_min) / v`` (``eval.metrics.following_time_gap``'s regime: v > 5 m/s, leader slower than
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

from dataclasses import dataclass

import numpy as np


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
                "time_gap": np.asarray(self.time_gap).round(5).tolist(), "leaders": self.leaders}

    @classmethod
    def from_dict(cls, d: dict) -> "TimeGapMap":
        return cls(d["T_in"], d["g_min"], d["v_des"], d["time_gap"], d.get("leaders", ""))

    def policy_T(self, T, g_min, v_des) -> np.ndarray | float:
        return policy_time_gap(T, g_min, v_des, np.asarray(self.T_in), np.asarray(self.g_min), np.asarray(self.v_des),
                               np.asarray(self.time_gap, dtype=float))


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
        + (gw * (1 - vw))[:, None] * env[gh, vl] + (gw * vw)[:, None] * env[gh, vh]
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

