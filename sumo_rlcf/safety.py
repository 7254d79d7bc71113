"""Safety measures shared by the SUMO runs and the validation: time-to-collision."""

from __future__ import annotations

import numpy as np


def time_to_collision(gap_m: np.ndarray, speed_mps: np.ndarray, leader_speed_mps: np.ndarray) -> np.ndarray:
    """``g / (v - v_l)`` where the follower is faster than its leader, else ``inf``; 0 once overlapping; s.

    ``gap_m`` bumper-to-bumper, ``inf`` for no leader (TTC ``inf``).
    """
    g = np.asarray(gap_m, dtype=float)
    dv = np.asarray(speed_mps, dtype=float) - np.asarray(leader_speed_mps, dtype=float)
    closing = np.isfinite(g) & (dv > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(closing, np.maximum(g, 0.0) / np.where(closing, dv, 1.0), np.inf)
    return np.where(np.isfinite(g) & (g <= 0), 0.0, ttc)
