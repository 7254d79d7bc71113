"""Figures of a rollout that the gates, the validation and the SUMO plugin share: the accumulated reward, the
following regime and the time gap kept in it, and the section 5.1 scenario."""

from __future__ import annotations

import numpy as np

from sumo_rlcf.core.dynamics import DT_S
from sumo_rlcf.core.leader import STAND_S, external_leader_profile
from sumo_rlcf.core.reward import RewardParams, follow_reward
from sumo_rlcf.core.rollout import AccelFn, Trajectory, follow_speed_profile


def episode_return(tr: Trajectory, leader_speed: np.ndarray, params: RewardParams) -> np.ndarray:
    """Accumulated follow reward per episode (eq. rt2 summed over steps), up to any collision."""
    r = follow_reward(tr.gap[:, 1:], tr.speed[:, 1:], leader_speed[:, 1:], tr.accel[:, 1:], tr.accel[:, :-1], params)
    alive = np.cumprod(tr.gap[:, 1:] > 0, axis=1).astype(bool)
    return np.where(alive, r, 0.0).sum(axis=1)


FOLLOWING_MIN_SPEED_MPS = 5.0
"""Following regime of the time-gap checks: follower faster than this ..."""


FOLLOWING_LEADER_FRAC = 0.9
"""... and leader slower than this fraction of the follower's v_des (else the follower may be driving freely)."""


def following_regime(speed, leader_speed, v_des) -> np.ndarray:
    """Mask of the steps in the following regime of the time-gap checks (arrays broadcast; ``v_des`` may be
    ``(n, 1)``): follower faster than ``FOLLOWING_MIN_SPEED_MPS``, leader slower than ``FOLLOWING_LEADER_FRAC`` v_des."""
    return (np.asarray(speed) > FOLLOWING_MIN_SPEED_MPS) & (np.asarray(leader_speed) < FOLLOWING_LEADER_FRAC * np.asarray(v_des))


def following_time_gap_rows(tr: Trajectory, leader_speed: np.ndarray, params: RewardParams) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``tr``: the mean ``(g - g_min) / v`` over the following-regime steps (``following_regime``: v > 5
    m/s, leader slower than 0.9 v_des; NaN where there are none) and how many steps there were. ``params`` fields
    may be ``(n, 1)``."""
    sel = following_regime(tr.speed, leader_speed, params.v_des)
    tg = np.where(sel, (tr.gap - params.g_min) / np.where(sel, tr.speed, 1.0), 0.0)
    cnt = sel.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, tg.sum(axis=1) / cnt, np.nan), cnt


def following_time_gap(tr: Trajectory, leader_speed: np.ndarray, params: RewardParams) -> tuple[float, int]:
    """Mean ``(g - g_min) / v`` over the following-regime steps of all rows, and how many steps there were."""
    tg, cnt = following_time_gap_rows(tr, leader_speed, params)
    if not cnt.sum():
        return float("nan"), 0
    return float(np.nansum(tg * cnt) / cnt.sum()), int(cnt.sum())


def time_gap_within(time_gap_s: float, T: float, rel_tol: float) -> bool:
    """Is a mean time gap finite and within ``rel_tol * T`` of the requested ``T``?"""
    return bool(np.isfinite(time_gap_s) and abs(time_gap_s - T) <= rel_tol * T)


EXTERNAL_START_GAP_M = 200.0
"""The follower's initial gap to the standing leader in the section 5.1 scenario, m."""


def external_leader_run(accel_fn: AccelFn, dt_s: float = DT_S, v_des_mps: float = 15.0, stand_s: float = STAND_S
                        ) -> tuple[np.ndarray, np.ndarray, Trajectory]:
    """The section 5.1 scenario: ``(time, leader_speed, follower trajectory)``, follower from rest ``EXTERNAL_START_GAP_M`` back, the
    leader's last phase faster than the follower's ``v_des``, its standing phase ``stand_s`` long
    (``external_leader_profile``)."""
    lv = external_leader_profile(dt_s, v_des_mps, stand_s)[None, :]
    tr = follow_speed_profile(accel_fn, lv, np.zeros(1), np.full(1, EXTERNAL_START_GAP_M), 0.0, dt_s)
    return np.arange(lv.shape[1]) * dt_s, lv[0], tr
