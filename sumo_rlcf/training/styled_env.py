"""The training environments of a style-conditioned policy: a driver style drawn per episode from
``StyleRanges`` and appended, normalised, to the observation (``sumo_rlcf.model.styled`` explains the design)."""

from __future__ import annotations

import numpy as np

from sumo_rlcf.core.episodes import EnvConfig, scaled_ou, style_params
from sumo_rlcf.core.leader import OUParams, ou_speed_profile
from sumo_rlcf.core.observation import FOLLOW_OBS_DIM, FREE_OBS_DIM, StyleRanges, follow_observation
from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.training.env import ENVS, FollowEnv, FreeEnv


class _StyleDraw:
    """Per-environment styles drawn at every reset; mixed into the environments below."""

    def _init_style(self, n_envs: int, params: RewardParams, style: StyleRanges) -> None:
        if not style:
            raise ValueError("a styled environment needs at least one style range")
        self.style, self.base = style, params
        self._values = {k: np.full(int(n_envs), float(getattr(params, k))) for k in style.names}

    def _draw(self, mask: np.ndarray | None) -> None:
        idx = np.arange(self.n) if mask is None else np.flatnonzero(mask)
        for k in self.style.names:
            lo, hi = self.style.draw_bounds(k)
            self._values[k][idx] = self.rng.uniform(lo, hi, idx.size)
        self.params = style_params(self.base, {k: v.copy() for k, v in self._values.items()})

    def reset(self, mask=None):
        """Draw new styles for the environments in ``mask`` (all if None), then reset them."""
        self._draw(mask)
        return super().reset(mask)

    def _with_style(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([obs, self.style.inputs(self.params, self.v)], axis=1)


class StyledFollowEnv(_StyleDraw, FollowEnv):
    """``FollowEnv`` with a driver style per episode (observation: the paper's 4 + the style inputs)."""

    def __init__(self, n_envs=1, params=RewardParams(), ou=OUParams(), config=EnvConfig(), seed=None,
                 style: StyleRanges = StyleRanges()) -> None:
        self._init_style(n_envs, params, style)
        self.obs_dim = FOLLOW_OBS_DIM + style.n_inputs
        super().__init__(n_envs, params, ou, config, seed)

    def observe(self) -> np.ndarray:
        obs = follow_observation(self.v, self.a, self.leader_speed, self.gap, self.params, self.style.speed_scale or None)
        return np.concatenate([obs, self.style.inputs(self.params, self.v, self.gap)], axis=1)

    def _leader_profiles(self, idx, vl0_mps):
        v_des = np.broadcast_to(self.params.v_des, (self.n,))
        steps = self.config.episode_steps
        return np.concatenate([
            ou_speed_profile(self.rng, vl0_mps[j : j + 1], steps, scaled_ou(self.ou, v_des[i], self.base.v_des), self.params.dt)
            for j, i in enumerate(idx)
        ])


class StyledFreeEnv(_StyleDraw, FreeEnv):
    """``FreeEnv`` with a driver style (v_des, a_max) per episode."""

    def __init__(self, n_envs=1, params=RewardParams(), ou=None, config=EnvConfig(), seed=None,
                 style: StyleRanges = StyleRanges()) -> None:
        self._init_style(n_envs, params, style)
        self.obs_dim = FREE_OBS_DIM + style.n_inputs
        super().__init__(n_envs, params, ou, config, seed)

    def observe(self) -> np.ndarray:
        return self._with_style(super().observe())


def make_env(cfg, seed: int):
    """The training environment of a ``TrainConfig``: styled when ``cfg.style`` names any parameter."""

    if not cfg.style:
        return ENVS[cfg.kind](cfg.n_envs, cfg.reward, cfg.leader, cfg.env, seed=seed)
    if cfg.kind == "free" and set(cfg.style.names) - {"v_des", "a_max"}:
        raise ValueError(
            f"a free policy's reward depends on v_des and a_max only, not on {sorted(set(cfg.style.names) - {'v_des', 'a_max'})}"
        )
    if cfg.kind == "free" and (cfg.style.hidden or cfg.style.speed_scale):
        raise ValueError("a free policy's reward depends on v_des and a_max: neither can be hidden, and its observation "
                         "is v / v_des (no speed_scale)")
    env_cls = StyledFreeEnv if cfg.kind == "free" else StyledFollowEnv
    return env_cls(cfg.n_envs, cfg.reward, cfg.leader, cfg.env, seed=seed, style=cfg.style)
