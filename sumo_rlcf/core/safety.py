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


EMERGENCY_TRIGGER_MPS2 = 7.0
"""Required deceleration at which the emergency brake takes over, m/s^2 (see ``emergency_brake``)."""
EMERGENCY_MARGIN_M = 0.5
"""Gap the emergency brake aims to keep, m: without it a follower creeping at walking speed closes the last
centimetres within one 0.1 s step before the required deceleration reaches the trigger."""


def required_deceleration(gap_m, speed_mps, leader_speed_mps, leader_decel_mps2: float, margin_m: float = 0.0) -> np.ndarray:
    """Constant deceleration the follower needs to avoid a collision, m/s^2 (0 with no leader).

    The larger of two needs: matching the leader's speed before the gap closes while the leader holds its
    speed, ``(v - v_l)^2 / (2 g)`` where ``v > v_l``; and stopping behind the point where the leader would
    stop if it braked at ``leader_decel_mps2`` now, ``v^2 / (2 (g + v_l^2 / (2 b_l)))``; ``g`` is the gap
    less ``margin_m`` (at least 1 mm). ``gap_m`` bumper-to-bumper, ``inf`` for no leader.
    """
    g = np.asarray(gap_m, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    has = np.isfinite(g)
    vl = np.where(has, np.asarray(leader_speed_mps, dtype=float), 0.0)
    gg = np.where(has, np.maximum(g - margin_m, 1e-3), 1.0)
    closing = np.where(v > vl, (v - vl) ** 2 / (2.0 * gg), 0.0)
    stopping = v**2 / (2.0 * (gg + vl**2 / (2.0 * leader_decel_mps2)))
    return np.where(has, np.maximum(closing, stopping), 0.0)


def emergency_brake(gap_m, speed_mps, leader_speed_mps, a_min: float, trigger_mps2: float = EMERGENCY_TRIGGER_MPS2,
                    margin_m: float = EMERGENCY_MARGIN_M) -> np.ndarray:
    """The emergency actor of the arbitration, m/s^2: ``a_min`` where the required deceleration (the leader
    assumed able to brake at ``-a_min`` as well; ``margin_m`` kept) reaches ``trigger_mps2``, ``+inf`` (no
    constraint) elsewhere.

    Beyond the paper. The policies are trained with a jerk penalty, so a leader cutting in close gets a
    braking ramp (-6.4, -7.7, -8.1 m/s^2 ...) where only full braking at once avoids the collision; taken
    into the minimum with the two policies, this rule brakes at ``a_min`` from the first step instead.
    It stays silent in ordinary driving: every shipped model drives 300 OU episodes and the section 5.1
    scenario with exactly the accelerations of its policies alone (``tests/test_core_shipped.py``); what it
    changes in the adversarial cases is in ``python -m sumo_rlcf.stress`` (``RL`` vs ``RL-policies``).
    """
    need = required_deceleration(gap_m, speed_mps, leader_speed_mps, -a_min, margin_m)
    return np.where(need >= trigger_mps2, float(a_min), np.inf)
