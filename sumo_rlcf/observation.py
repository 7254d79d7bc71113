"""Observation vectors (eqs. stateFree, stateFollow) and the actor's action mapping.

Shared by the training environment, the numpy policy and the SUMO controller.
"""

from __future__ import annotations

import numpy as np

from sumo_rlcf.reward import RewardParams

FREE_OBS_DIM = 2
FOLLOW_OBS_DIM = 4


def free_observation(speed_mps: np.ndarray, accel_mps2: np.ndarray, params: RewardParams) -> np.ndarray:
    """Eq. (stateFree): ``[v / v_des, (a - a_min) / (a_max - a_min)]``, shape ``(n, 2)``."""
    v = np.asarray(speed_mps, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    return np.stack([v / params.v_des, (a - params.a_min) / (params.a_max - params.a_min)], axis=-1)


def follow_observation(
    speed_mps: np.ndarray,
    accel_mps2: np.ndarray,
    leader_speed_mps: np.ndarray,
    gap_m: np.ndarray,
    params: RewardParams,
) -> np.ndarray:
    """Eq. (stateFollow): ``[v/v_des, (a-a_min)/(a_max-a_min), (v_l-v)/v_des, g/g_max]``, shape ``(n, 4)``.

    The gap is capped at ``g_max``; no leader (``gap = inf``) observes ``g_max``
    with zero relative speed.
    """
    v = np.asarray(speed_mps, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    g = np.asarray(gap_m, dtype=float)
    no_leader = ~np.isfinite(g)
    vl = np.where(no_leader, v, np.asarray(leader_speed_mps, dtype=float))
    g = np.where(no_leader, params.g_max, np.minimum(g, params.g_max))
    return np.stack(
        [
            v / params.v_des,
            (a - params.a_min) / (params.a_max - params.a_min),
            (vl - v) / params.v_des,
            g / params.g_max,
        ],
        axis=-1,
    )


def action_to_accel(action: np.ndarray, params: RewardParams) -> np.ndarray:
    """Map the actor's tanh output in ``[-1, 1]`` to ``min(|a_min| * a, a_max)``, m/s^2."""
    return np.minimum(-params.a_min * np.asarray(action, dtype=float), params.a_max)
