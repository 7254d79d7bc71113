"""The Intelligent Driver Model (paper eqs. IDM, IDMsstar), a pure function of arrays."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class IDMParams:
    v_des: float = 15.0
    """Desired speed, m/s."""
    T: float = 1.5
    """Time gap, s."""
    g_min: float = 2.0
    """Minimum gap, m."""
    a_max: float = 2.0
    """Maximum acceleration, m/s^2."""
    b_comf: float = 2.0
    """Comfortable deceleration, m/s^2."""
    delta: float = 4.0
    """Acceleration exponent."""

    def __post_init__(self) -> None:
        bad = [k for k, v in asdict(self).items() if not (np.isfinite(v) and v > 0)]
        if bad:
            raise ValueError(f"IDM parameters must be positive and finite: {bad}")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def idm_acceleration(
    speed_mps: np.ndarray, leader_speed_mps: np.ndarray, gap_m: np.ndarray, params: IDMParams = IDMParams()
) -> np.ndarray:
    """``a_max [1 - (v/v_des)^delta - (s*/g)^2]``, ``s* = g_min + max(0, vT + v dv / (2 sqrt(a_max b)))``.

    ``gap = inf`` means no leader (free road term only). m/s^2, unbounded below.
    """
    v = np.asarray(speed_mps, dtype=float)
    g = np.asarray(gap_m, dtype=float)
    vl = np.where(np.isfinite(g), np.asarray(leader_speed_mps, dtype=float), v)
    p = params
    s_star = p.g_min + np.maximum(0.0, v * p.T + v * (v - vl) / (2.0 * np.sqrt(p.a_max * p.b_comf)))
    with np.errstate(divide="ignore"):
        interaction = np.where(np.isfinite(g), (s_star / np.maximum(g, 1e-3)) ** 2, 0.0)
    return p.a_max * (1.0 - (v / p.v_des) ** p.delta - interaction)
