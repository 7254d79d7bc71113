"""The paper's reward functions (eqs. r1Free, r2Free, rt1, r1_CFP, bkin, r2_CFP, r3_CFP, rt2).

Pure functions of arrays, shared by training, evaluation and the SUMO
controller. Every term is evaluated on the state reached after applying the
action ``a_t``: gap, speed and leader speed at ``t + 1``, with the acceleration
``a_t`` that led there and ``a_{t-1}`` before it.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, replace

import numpy as np

from sumo_rlcf.core.dynamics import DT_S


def reject_unknown_fields(cls, d: dict, what: str, where: str = "") -> None:
    """ValueError naming the keys of ``d`` that are not fields of the dataclass ``cls`` (``what`` they are, and
    ``where`` they were read, if given)."""
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = set(d) - known
    if unknown:
        raise ValueError(f"{where + ': ' if where else ''}unknown {what} {sorted(unknown)}; known: {sorted(known)}")


@dataclass(frozen=True)
class RewardParams:
    """Driver / reward parameters, defaults of the paper's Table 3."""

    v_des: float = 15.0
    """Desired speed, m/s."""
    T: float = 1.5
    """Desired time gap, s."""
    g_min: float = 2.0
    """Desired minimum (standstill) gap, m."""
    b_comf: float = 2.0
    """Comfortable deceleration, m/s^2 (positive)."""
    j_comf: float = 2.0
    """Comfortable jerk, m/s^3."""
    T_lim: float = 15.0
    """Time gap at which r_gap reaches zero, s (must be at least 2 T)."""
    w_gap: float = 0.5
    """Weight of r_gap."""
    gap_sd_frac: float = 0.5
    """Width of r_gap's Gaussian as a fraction of g_opt (``g_var = gap_sd_frac * g_opt``; the paper: 0.5)."""
    w_jerk: float = 0.004
    """Weight of r_jerk."""
    g_max: float = 200.0
    """Gap at which the observation is capped (also 'no leader'), m."""
    a_min: float = -9.0
    """Minimum acceleration (physical braking limit), m/s^2."""
    a_max: float = 2.0
    """Maximum acceleration, m/s^2."""
    dt: float = DT_S
    """Time step over which jerk is computed, s."""

    def __post_init__(self) -> None:
        # every field may also be an array (one driver per row, e.g. the style-conditioned training's
        # per-episode styles); the formulas below broadcast, and every element must be valid
        problems = []
        for name in ("v_des", "T", "b_comf", "j_comf", "T_lim", "g_max", "a_max", "dt", "gap_sd_frac"):
            val = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(val)) or np.any(val <= 0):
                problems.append(f"{name}={getattr(self, name)} must be positive")
        if not np.all(np.asarray(self.g_min) > 0):
            problems.append(f"g_min={self.g_min} must be positive")
        if not np.all(np.asarray(self.a_min) < 0):
            problems.append(f"a_min={self.a_min} must be negative")
        if np.any(np.asarray(self.T_lim) < 2 * np.asarray(self.T)):
            problems.append(f"T_lim={self.T_lim} must be at least 2*T={2 * self.T} for r_gap's tangent point to exist")
        if problems:
            raise ValueError("invalid RewardParams: " + "; ".join(problems))

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "RewardParams":
        reject_unknown_fields(cls, d, "reward parameters")
        return cls(**{k: float(v) for k, v in d.items()})


def _xp(x):
    """The array namespace of ``x``: numpy, or torch for tensors (the trainer's critic features).

    The reward formulas below are written once, against the operations both share.
    """
    mod = type(x).__module__
    if mod.startswith("torch"):
        # a tensor exists, so torch is loaded: its namespace without an import (torch is the trainer's alone)
        return sys.modules["torch"]
    return np


def _arr(x, xp):
    return x if xp is not np else np.asarray(x, dtype=float)


def _sqrt0(x, xp):
    # sqrt of a clipped-at-0 argument; under torch keep the derivative finite at 0 (a stopped vehicle)
    return np.sqrt(x) if xp is np else xp.sqrt(xp.clamp(x, min=1e-12))


def r_speed(speed_mps: np.ndarray, params: RewardParams = RewardParams()) -> np.ndarray:
    """Eq. (r1Free): ``v / v_des`` up to the desired speed, 0 above it."""
    xp = _xp(speed_mps)
    v = _arr(speed_mps, xp)
    return xp.where(v <= params.v_des, v / params.v_des, xp.zeros_like(v))


def r_jerk(accel_mps2: np.ndarray, prev_accel_mps2: np.ndarray, params: RewardParams = RewardParams()) -> np.ndarray:
    """Eqs. (r2Free, r3_CFP): ``-((a_t - a_{t-1}) / dt / j_comf)^2``."""
    xp = _xp(accel_mps2)
    jerk = (_arr(accel_mps2, xp) - _arr(prev_accel_mps2, xp)) / params.dt
    return -((jerk / params.j_comf) ** 2)


def kinematic_deceleration(gap_m: np.ndarray, speed_mps: np.ndarray, leader_speed_mps: np.ndarray) -> np.ndarray:
    """Eq. (bkin): ``(v - v_l)^2 / g`` when approaching, else 0; m/s^2. Infinite at ``g <= 0``."""
    xp = _xp(gap_m)
    g = _arr(gap_m, xp)
    dv = _arr(speed_mps, xp) - _arr(leader_speed_mps, xp)
    with np.errstate(divide="ignore", invalid="ignore"):
        b = xp.where(g > 0, dv * dv / xp.where(g > 0, g, xp.ones_like(g)), xp.full_like(g, float("inf")))
    return xp.where(dv > 0, b, xp.zeros_like(b))


def r_safe(
    gap_m: np.ndarray, speed_mps: np.ndarray, leader_speed_mps: np.ndarray, params: RewardParams = RewardParams()
) -> np.ndarray:
    """Eq. (r1_CFP): ``-tanh((b_kin - b_comf) / -a_min)`` when ``b_kin > b_comf``, else 0."""
    xp = _xp(gap_m)
    b_kin = kinematic_deceleration(gap_m, speed_mps, leader_speed_mps)
    with np.errstate(invalid="ignore"):
        val = -xp.tanh((b_kin - params.b_comf) / -params.a_min)
    return xp.where(b_kin > params.b_comf, val, xp.zeros_like(b_kin))


def gap_shape(speed_mps: np.ndarray, params: RewardParams = RewardParams()) -> tuple[np.ndarray, ...]:
    """``(g_opt, g_var, g_lim, g_star)`` of eq. (r2_CFP), m, for speeds ``v``.

    ``g_star`` is where the straight line down to ``(g_lim, 0)`` touches the
    Gaussian branch: the smaller root of ``(g - g_opt)(g_lim - g) = g_var^2``.
    """
    xp = _xp(speed_mps)
    v = _arr(speed_mps, xp)
    g_opt = v * params.T + params.g_min
    g_var = params.gap_sd_frac * g_opt
    g_lim = v * params.T_lim + 2.0 * params.g_min
    disc = (g_lim - g_opt) ** 2 - 4.0 * g_var**2
    disc = xp.where(disc > 0, disc, xp.zeros_like(disc))
    g_star = 0.5 * (g_opt + g_lim - _sqrt0(disc, xp))
    return g_opt, g_var, g_lim, g_star


def r_gap(gap_m: np.ndarray, speed_mps: np.ndarray, params: RewardParams = RewardParams()) -> np.ndarray:
    """Eq. (r2_CFP): Gaussian around ``g_opt`` below ``g*``, then linear (tangent) to 0 at ``g_lim``."""
    xp = _xp(gap_m)
    g = _arr(gap_m, xp)
    g_opt, g_var, g_lim, g_star = gap_shape(speed_mps, params)
    gauss = xp.exp(-0.5 * ((g - g_opt) / g_var) ** 2)  # phi(x) / phi(0)
    gauss_star = xp.exp(-0.5 * ((g_star - g_opt) / g_var) ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        line = gauss_star * (g_lim - g) / (g_lim - g_star)
    line = xp.where((g_lim > g_star) & (line > 0), line, xp.zeros_like(line))
    return xp.where(g < g_star, gauss, line)


def free_reward(
    speed: np.ndarray, accel: np.ndarray, prev_accel: np.ndarray, params: RewardParams = RewardParams()
) -> np.ndarray:
    """Eq. (rt1): ``r_speed + w_jerk * r_jerk``."""
    return r_speed(speed, params) + params.w_jerk * r_jerk(accel, prev_accel, params)


def follow_reward(
    gap: np.ndarray,
    speed: np.ndarray,
    leader_speed: np.ndarray,
    accel: np.ndarray,
    prev_accel: np.ndarray,
    params: RewardParams = RewardParams(),
) -> np.ndarray:
    """Eq. (rt2): ``r_safe + w_gap * r_gap + w_jerk * r_jerk``."""
    return (
        r_safe(gap, speed, leader_speed, params)
        + params.w_gap * r_gap(gap, speed, params)
        + params.w_jerk * r_jerk(accel, prev_accel, params)
    )


def params_rows(params: RewardParams) -> RewardParams:
    """Array fields ``(n,)`` reshaped to ``(n, 1)``, so they broadcast over trajectories ``(n, T+1)``."""
    return replace(params, **{f.name: np.asarray(getattr(params, f.name))[:, None]
                              for f in dataclasses.fields(params) if np.ndim(getattr(params, f.name)) == 1})
