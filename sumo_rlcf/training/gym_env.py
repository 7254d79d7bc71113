"""The training environments through the gymnasium API, for other RL libraries.

``FollowGymEnv`` / ``FreeGymEnv`` are single environments; ``FollowVectorEnv`` /
``FreeVectorEnv`` are ``gymnasium.vector.VectorEnv`` over the numpy vectorised
environments (next-step autoreset, as gymnasium's default). Actions are the
actor output in ``[-1, 1]`` (mapped to ``min(9 a, 2)`` m/s^2).
Registered ids: ``sumo_rlcf/Follow-v0`` and ``sumo_rlcf/Free-v0``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import batch_space

from sumo_rlcf.core.episodes import EnvConfig
from sumo_rlcf.core.leader import OUParams
from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.training.env import FollowEnv, FreeEnv

_OBS_BOUNDS = {
    # v/v_des may exceed 1 (bounded here at 10 v_des), relative speed likewise; the gap is capped at g_max
    # (it turns negative only on the collision that ends an episode)
    "follow": (np.array([0.0, 0.0, -10.0, -1.0]), np.array([10.0, 1.0, 10.0, 1.0])),
    "free": (np.array([0.0, 0.0]), np.array([10.0, 1.0])),
}


class _GymEnv(gym.Env):
    metadata = {"render_modes": []}
    _cls = FollowEnv
    _kind = "follow"

    def __init__(self, params: RewardParams = RewardParams(), ou: OUParams = OUParams(), config: EnvConfig = EnvConfig()):
        self._env = self._cls(1, params, ou, config, seed=None)
        lo, hi = _OBS_BOUNDS[self._kind]
        self.observation_space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._env.rng = self.np_random
        obs = self._env.reset()
        return obs[0].astype(np.float32), {}

    def step(self, action):
        obs, rew, term, trunc = self._env.step(np.asarray(action, dtype=float).reshape(1))
        return obs[0].astype(np.float32), float(rew[0]), bool(term[0]), bool(trunc[0]), {}


class FollowGymEnv(_GymEnv):
    """Car following behind an OU leader (see ``sumo_rlcf.training.env.FollowEnv``)."""


class FreeGymEnv(_GymEnv):
    """Free driving (see ``sumo_rlcf.training.env.FreeEnv``)."""

    _cls = FreeEnv
    _kind = "free"


class _VectorEnv(gym.vector.VectorEnv):
    _cls = FollowEnv
    _kind = "follow"

    def __init__(
        self,
        num_envs: int = 8,
        params: RewardParams = RewardParams(),
        ou: OUParams = OUParams(),
        config: EnvConfig = EnvConfig(),
    ):
        self.num_envs = num_envs
        self._env = self._cls(num_envs, params, ou, config, seed=None)
        lo, hi = _OBS_BOUNDS[self._kind]
        self.single_observation_space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}
        self._needs_reset = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._env.seed(seed)
        self._needs_reset[:] = False
        return self._env.reset().astype(np.float32), {}

    def step(self, actions):
        act = np.asarray(actions, dtype=float).reshape(self.num_envs)
        was_done = self._needs_reset.copy()
        obs, rew, term, trunc = self._env.step(act)
        if was_done.any():
            # next-step autoreset: environments that finished last step start a new episode now
            obs = self._env.reset(was_done)
            rew = np.where(was_done, 0.0, rew)
            term = np.where(was_done, False, term)
            trunc = np.where(was_done, False, trunc)
        self._needs_reset = term | trunc
        return obs.astype(np.float32), rew, term, trunc, {}


class FollowVectorEnv(_VectorEnv):
    """``num_envs`` car-following environments stepped together."""


class FreeVectorEnv(_VectorEnv):
    """``num_envs`` free-driving environments stepped together."""

    _cls = FreeEnv
    _kind = "free"


def register() -> None:
    """Register the gymnasium ids (idempotent)."""
    for env_id, entry, vec in (
        ("sumo_rlcf/Follow-v0", FollowGymEnv, FollowVectorEnv),
        ("sumo_rlcf/Free-v0", FreeGymEnv, FreeVectorEnv),
    ):
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=entry, vector_entry_point=vec)


register()
