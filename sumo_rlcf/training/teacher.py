"""A teacher for the start of a training run: the IDM with the run's own driver parameters, on observations.

A fresh actor drives into its leader for tens of thousands of steps (episodes ending at the collision penalty)
before its critic has learned what a collision costs. Acting with the IDM of the same driver (v_des, T, g_min,
a_max, b_comf of ``[reward]``) for the first steps fills the replay buffer with collision-free driving, and cloning
it gives the actor a start that already follows; reinforcement learning then shapes it to the reward. The teacher
reads only what the actor sees, so its labels are a function of the stored observations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sumo_rlcf.core.idm import IDMParams, idm_acceleration
from sumo_rlcf.core.reward import RewardParams

TEACHERS = ("idm",)
"""Names ``TrainConfig.teacher`` accepts ('' is none)."""


def idm_params(params: RewardParams) -> IDMParams:
    """The IDM of a reward's driver: its v_des, T, g_min, a_max and b_comf (delta 4)."""
    return IDMParams(v_des=float(params.v_des), T=float(params.T), g_min=float(params.g_min),
                     a_max=float(params.a_max), b_comf=float(params.b_comf))


def teacher_acceleration(kind: str, obs: np.ndarray, params: RewardParams) -> np.ndarray:
    """The IDM's acceleration (m/s^2) for observations ``(n, obs)`` of a ``kind`` ('free' or 'follow') policy,
    cut to ``[max(a_min, -v / dt), a_max]`` (what the car can realize). A follow observation at ``g_max`` is no
    leader (the free-road term only), as the policy sees it."""
    obs = np.asarray(obs, dtype=float)
    p = params
    v = obs[:, 0] * p.v_des
    if kind == "free":
        gap, vl = np.full(v.shape, np.inf), v
    elif kind == "follow":
        vl = v + obs[:, 2] * p.v_des
        gap = np.where(obs[:, 3] >= 1.0, np.inf, obs[:, 3] * p.g_max)
    else:
        raise ValueError(f"kind must be 'free' or 'follow', got {kind!r}")
    a = idm_acceleration(v, vl, gap, idm_params(p))
    return np.clip(a, np.maximum(p.a_min, -v / p.dt), p.a_max)


@dataclass(frozen=True)
class Teacher:
    """The teacher in a policy's place, for what takes one (``accel`` of observations, ``params`` its driver):
    the gate scores it as it scores a checkpoint."""

    kind: str
    params: RewardParams

    def accel(self, obs: np.ndarray) -> np.ndarray:
        return teacher_acceleration(self.kind, obs, self.params)
