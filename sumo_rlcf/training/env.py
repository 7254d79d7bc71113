"""Vectorised training environments (paper sections 3.3 and 4.3), numpy only.

State is held as arrays over ``n_envs`` environments; finished environments
are reset in place with a mask; all randomness comes from one explicit
``np.random.Generator``.

FollowEnv
=========
============  ==============================================================
observation   eq. (stateFollow): ``[v/v_des, (a-a_min)/(a_max-a_min), (v_l-v)/v_des, min(g, g_max)/g_max]``
action        actor output in ``[-1, 1]``, mapped to ``min(9 a, 2)`` m/s^2
reward        eq. (rt2) on the state after the step; ``collision_penalty`` on a collision
termination   collision: bumper-to-bumper gap ``<= 0``
truncation    ``episode_steps`` steps (500 = 50 s)
reset         follower and leader speed ``U[0, v_des]``, gap ``init_gap_m`` (120 m),
              leader speed an OU profile clipped to ``[0, 16.6]`` m/s, acceleration 0
============  ==============================================================

FreeEnv
=======
============  ==============================================================
observation   eq. (stateFree): ``[v/v_des, (a-a_min)/(a_max-a_min)]``
action        as above
reward        eq. (rt1) on the state after the step
termination   none
truncation    ``episode_steps`` steps, or speed above ``max_speed_factor * v_des`` if set;
              reset: speed ``U[0, v_des]``, acceleration 0 (or ``U[init_accel_min, init_accel_max]``)
============  ==============================================================

The acceleration in the observation and in the jerk term is the *realized*
one, ``(v_{t+1} - v_t) / dt``: it equals the command except when a vehicle
stops within the step, and it is what SUMO reports, so the SUMO controller
observes exactly what training did.
"""

from __future__ import annotations

import numpy as np

from sumo_rlcf.core.dynamics import ballistic_step
from sumo_rlcf.core.episodes import EnvConfig, leader_positions
from sumo_rlcf.core.leader import OUParams, ou_speed_profile
from sumo_rlcf.core.observation import (
    FOLLOW_OBS_DIM,
    FREE_OBS_DIM,
    action_to_accel,
    follow_observation,
    free_observation,
)
from sumo_rlcf.core.reward import RewardParams, follow_reward, free_reward


def _rows(value, idx: np.ndarray):
    """A reward parameter for the environments ``idx``: a scalar as is, a per-environment array indexed."""
    return value if np.ndim(value) == 0 else np.asarray(value)[idx]


def standing_first(profiles: np.ndarray, hold_steps: np.ndarray) -> np.ndarray:
    """Speed profiles ``(n, T+1)`` that start at 0, delayed by ``hold_steps`` each: the leader stands that long,
    then drives its profile from the start."""
    t = np.arange(profiles.shape[1])[None, :] - np.asarray(hold_steps)[:, None]
    return np.where(t < 0, 0.0, np.take_along_axis(profiles, np.maximum(t, 0), axis=1))


class FollowEnv:
    """A follower behind an Ornstein-Uhlenbeck leader, ``n_envs`` at once."""

    obs_dim = FOLLOW_OBS_DIM

    def __init__(
        self,
        n_envs: int = 1,
        params: RewardParams = RewardParams(),
        ou: OUParams = OUParams(),
        config: EnvConfig = EnvConfig(),
        seed: int | None = None,
    ) -> None:
        self.n = int(n_envs)
        self.params, self.ou, self.config = params, ou, config
        self.rng = np.random.default_rng(seed)
        steps = config.episode_steps
        self.v = np.zeros(self.n)
        self.a = np.zeros(self.n)
        self.x = np.zeros(self.n)
        self.t = np.zeros(self.n, dtype=int)
        self.leader_v = np.zeros((self.n, steps + 1))
        self.leader_x = np.zeros((self.n, steps + 1))
        self.reset()

    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def _k(self) -> np.ndarray:
        # an environment stepped past its end (not yet reset) keeps seeing the last leader state
        return np.minimum(self.t, self.config.episode_steps)

    @property
    def gap(self) -> np.ndarray:
        return self.leader_x[np.arange(self.n), self._k()] - self.x

    @property
    def leader_speed(self) -> np.ndarray:
        return self.leader_v[np.arange(self.n), self._k()]

    def observe(self) -> np.ndarray:
        return follow_observation(self.v, self.a, self.leader_speed, self.gap, self.params)

    def reset(self, mask: np.ndarray | None = None) -> np.ndarray:
        """Reset the environments where ``mask`` is true (all if None); return all observations."""
        idx = np.arange(self.n) if mask is None else np.flatnonzero(mask)
        if idx.size:
            k = idx.size
            p = self.params
            v_des = _rows(p.v_des, idx)
            self.v[idx] = self.rng.uniform(0.0, v_des, k)
            vl0 = self.rng.uniform(0.0, v_des, k)
            c = self.config
            rest = self.rng.random(k) < c.rest_start_frac if c.rest_start_frac > 0 else None
            if rest is not None:
                self.v[idx[rest]] = 0.0
                vl0[rest] = 0.0
            prof = self._leader_profiles(idx, vl0)
            if rest is not None:
                prof[rest] = standing_first(prof[rest], self.rng.integers(0, c.episode_steps + 1, int(rest.sum())))
            self.leader_v[idx] = prof
            gap0 = (
                self.rng.uniform(c.init_gap_m, c.init_gap_max_m, k)
                if c.init_gap_max_m > c.init_gap_m
                else np.full(k, c.init_gap_m)
            )
            self.leader_x[idx] = leader_positions(prof, gap0, p.dt)
            self.x[idx] = 0.0
            self.a[idx] = 0.0
            self.t[idx] = 0
        return self.observe()

    def _leader_profiles(self, idx: np.ndarray, vl0_mps: np.ndarray) -> np.ndarray:
        """Leader speed profiles ``(len(idx), T+1)`` for the environments ``idx`` starting at ``vl0``."""
        return ou_speed_profile(self.rng, vl0_mps, self.config.episode_steps, self.ou, self.params.dt)

    def step_accel(self, accel_mps2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply accelerations (m/s^2); return ``(obs, reward, terminated, truncated)``.

        Finished environments are *not* reset: call ``reset(terminated | truncated)``.
        """
        prev_a = self.a
        self.x, self.v, self.a = ballistic_step(self.x, self.v, np.asarray(accel_mps2, dtype=float), self.params.dt)
        self.t = self.t + 1
        gap, vl = self.gap, self.leader_speed
        reward = follow_reward(gap, self.v, vl, self.a, prev_a, self.params)
        terminated = gap <= 0.0
        reward = np.where(terminated, self.config.collision_penalty, reward)
        truncated = (self.t >= self.config.episode_steps) & ~terminated
        return self.observe(), reward, terminated, truncated

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply actor outputs in ``[-1, 1]``; see :meth:`step_accel`."""
        return self.step_accel(action_to_accel(np.clip(action, -1.0, 1.0), self.params))


class FreeEnv:
    """Free driving towards the desired speed, ``n_envs`` at once."""

    obs_dim = FREE_OBS_DIM

    def __init__(
        self,
        n_envs: int = 1,
        params: RewardParams = RewardParams(),
        ou: OUParams | None = None,
        config: EnvConfig = EnvConfig(),
        seed: int | None = None,
    ) -> None:
        self.n = int(n_envs)
        self.params, self.config = params, config
        self.rng = np.random.default_rng(seed)
        self.v = np.zeros(self.n)
        self.a = np.zeros(self.n)
        self.x = np.zeros(self.n)
        self.t = np.zeros(self.n, dtype=int)
        self.reset()

    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def observe(self) -> np.ndarray:
        return free_observation(self.v, self.a, self.params)

    def reset(self, mask: np.ndarray | None = None) -> np.ndarray:
        idx = np.arange(self.n) if mask is None else np.flatnonzero(mask)
        if idx.size:
            self.v[idx] = self.rng.uniform(0.0, _rows(self.params.v_des, idx), idx.size)
            c = self.config
            self.a[idx] = self.rng.uniform(c.init_accel_min, c.init_accel_max, idx.size) if c.init_accel_max > c.init_accel_min else 0.0
            self.x[idx] = 0.0
            self.t[idx] = 0
        return self.observe()

    def step_accel(self, accel_mps2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        prev_a = self.a
        self.x, self.v, self.a = ballistic_step(self.x, self.v, np.asarray(accel_mps2, dtype=float), self.params.dt)
        self.t = self.t + 1
        reward = free_reward(self.v, self.a, prev_a, self.params)
        terminated = np.zeros(self.n, dtype=bool)
        truncated = self.t >= self.config.episode_steps
        if self.config.max_speed_factor > 0:
            truncated |= self.v > self.config.max_speed_factor * self.params.v_des
        return self.observe(), reward, terminated, truncated

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.step_accel(action_to_accel(np.clip(action, -1.0, 1.0), self.params))


ENVS = {"free": FreeEnv, "follow": FollowEnv}
