"""Open-loop rollouts: followers driven by a model behind given leader trajectories.

Used by the quality gate, the validation and the tests; the same kinematics
(``core.dynamics.ballistic_step``) as the training environment.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from sumo_rlcf.core.dynamics import DT_S, ballistic_step
from sumo_rlcf.core.episodes import leader_positions

AccelFn = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``f(speed, accel, leader_speed, gap) -> accel``, all arrays ``(n,)`` in SI units."""


@dataclass
class Trajectory:
    """Follower states over time, each ``(n, T+1)``: m, m/s, m/s^2 (realized), m."""

    pos: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    gap: np.ndarray

    @property
    def collided(self) -> np.ndarray:
        """Per follower: did the gap ever reach 0?"""
        return (self.gap <= 0).any(axis=1)


def follow(
    accel_fn: AccelFn,
    leader_pos: np.ndarray,
    leader_speed: np.ndarray,
    speed0: np.ndarray,
    gap0: np.ndarray,
    accel0: np.ndarray | float = 0.0,
    dt_s: float = DT_S,
) -> Trajectory:
    """Drive ``n`` followers behind leaders given as positions and speeds ``(n, T+1)``.

    The follower starts ``gap0`` behind the leader's position at step 0. After
    a collision the rollout goes on (the gap turns negative) so it can be
    counted; callers decide what a collision means.
    """
    lx = np.atleast_2d(np.asarray(leader_pos, dtype=float))
    lv = np.atleast_2d(np.asarray(leader_speed, dtype=float))
    n, steps = lx.shape[0], lx.shape[1] - 1
    x = lx[:, 0] - np.broadcast_to(np.asarray(gap0, dtype=float), (n,))
    v = np.broadcast_to(np.asarray(speed0, dtype=float), (n,)).copy()
    a = np.broadcast_to(np.asarray(accel0, dtype=float), (n,)).copy()
    out = {k: np.empty((n, steps + 1)) for k in ("pos", "speed", "accel", "gap")}
    for k in range(steps + 1):
        gap = lx[:, k] - x
        out["pos"][:, k], out["speed"][:, k], out["accel"][:, k], out["gap"][:, k] = x, v, a, gap
        if k == steps:
            break
        cmd = accel_fn(v, a, lv[:, k], np.where(gap > 0, gap, 1e-6))
        x, v, a = ballistic_step(x, v, cmd, dt_s)
    return Trajectory(**out)


def follow_speed_profile(
    accel_fn: AccelFn,
    leader_speed: np.ndarray,
    speed0: np.ndarray,
    gap0: np.ndarray,
    accel0: np.ndarray | float = 0.0,
    dt_s: float = DT_S,
) -> Trajectory:
    """As :func:`follow`, for leaders given by speed profiles only (trapezoidal positions)."""
    lv = np.atleast_2d(np.asarray(leader_speed, dtype=float))
    lx = leader_positions(lv, np.zeros(lv.shape[0]), dt_s)
    return follow(accel_fn, lx, lv, speed0, gap0, accel0, dt_s)


def chain(
    members: list[tuple[AccelFn, np.ndarray | float]],
    leader_speed: np.ndarray,
    speed0: np.ndarray,
    dt_s: float = DT_S,
) -> list[Trajectory]:
    """A chain of followers ``(accel_fn, gap0)``, first to last, behind speed-profile leaders.

    Each follower drives behind the realized trajectory of the one ahead, starting ``gap0`` behind it;
    ``speed0`` and each ``gap0`` broadcast over leaders.
    """
    lv = np.atleast_2d(np.asarray(leader_speed, dtype=float))
    lx = leader_positions(lv, np.zeros(lv.shape[0]), dt_s)
    out = []
    for accel_fn, gap0 in members:
        tr = follow(accel_fn, lx, lv, speed0, gap0, 0.0, dt_s)
        out.append(tr)
        lx, lv = tr.pos, tr.speed
    return out


def platoon(
    accel_fn: AccelFn,
    leader_speed: np.ndarray,
    n_followers: int,
    speed0: np.ndarray,
    gap0: np.ndarray,
    dt_s: float = DT_S,
) -> list[Trajectory]:
    """A chain of ``n_followers`` identical followers behind speed-profile leaders (:func:`chain`).

    ``speed0`` and ``gap0`` broadcast over leaders and followers.
    """
    return chain([(accel_fn, gap0)] * n_followers, leader_speed, speed0, dt_s)
