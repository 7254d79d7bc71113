"""Point-mass kinematics with the ballistic update (paper section 3.3).

``v' = v + a dt``, ``x' = x + (v + v') / 2 dt``. A vehicle whose speed would turn
negative stops within the step instead, as SUMO's ballistic update does: it
covers its stopping distance ``v^2 / (2 |a|)`` and ends the step at rest, so
speed is never negative and position never moves back.
"""

from __future__ import annotations

import numpy as np

DT_S = 0.1
"""Simulation step of the paper and of training, s."""


def ballistic_step(
    pos_m: np.ndarray, speed_mps: np.ndarray, accel_mps2: np.ndarray, dt_s: float = DT_S
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance point masses one step.

    Returns ``(pos_m, speed_mps, realized_accel_mps2)``; the realized
    acceleration ``(v' - v) / dt`` differs from the command only when the
    vehicle stops within the step (it is what SUMO reports as acceleration).
    """
    pos = np.asarray(pos_m, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    v_new = v + a * dt_s
    stops = v_new < 0.0
    # Stopping distance v^2 / (2|a|) when the vehicle comes to rest within the step.
    with np.errstate(divide="ignore", invalid="ignore"):
        stop_dist = np.where(stops, v * v / np.maximum(-2.0 * a, 1e-12), 0.0)
    dist = np.where(stops, stop_dist, 0.5 * (v + v_new) * dt_s)
    v_new = np.where(stops, 0.0, v_new)
    return pos + dist, v_new, (v_new - v) / dt_s
