"""The episodes of training and of its evaluation: their set-up (``EnvConfig``), the leaders' OU profiles and the
driver styles drawn for them, shared by the environments (``sumo_rlcf.training.env``) and the gates."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sumo_rlcf.core.leader import OUParams, ou_speed_profile
from sumo_rlcf.core.observation import StyleRanges
from sumo_rlcf.core.reward import RewardParams


@dataclass(frozen=True)
class EnvConfig:
    """Episode set-up shared by both environments."""

    episode_steps: int = 500
    """Steps per episode (0.1 s each)."""
    init_gap_m: float = 120.0
    """Initial bumper-to-bumper gap of car-following episodes, m (the paper's 120 m)."""
    init_gap_max_m: float = 0.0
    """If above ``init_gap_m``: initial gaps are drawn ``U[init_gap_m, init_gap_max_m]`` instead."""
    max_speed_factor: float = 0.0
    """Free driving only: truncate an episode once v exceeds this multiple of v_des (0 = never, the paper).

    Above v_des every r_speed is 0, so a policy that overshoots early in training
    fills the buffer with ever faster, reward-free states; cutting such
    episodes short keeps the data where the reward is informative."""
    init_accel_min: float = 0.0
    """Initial (previous) acceleration drawn ``U[init_accel_min, init_accel_max]``, m/s^2 (paper: 0).

    In the arbitrated model each policy observes the acceleration the *other*
    one may have chosen: a free policy that only ever saw its own gentle
    accelerations answers a car-following emergency brake (a_prev = -5 at low
    speed) with arbitrary, often harder braking, which the min then applies."""
    init_accel_max: float = 0.0
    """Upper bound of the initial acceleration, m/s^2."""
    rest_start_frac: float = 0.0
    """Car following only: the share of episodes that start with the follower at rest behind a leader standing for
    ``U[0, episode]`` before its speed process starts from 0 (0 = none, the paper). A queue start and the approach to
    a standing leader from rest (the gate's section 5.1 scenario) are otherwise rare in training."""
    collision_penalty: float = -50.0
    """Reward of the step on which a collision (gap <= 0) ends the episode.

    It must outweigh any stream of per-step penalties (each >= -1 - w_jerk *
    jerk term) that a collision would cut short: with gamma 0.95 that stream
    is worth at least about -20, so -50 keeps crashing the worst choice."""


def leader_positions(speed_mps: np.ndarray, x0_m: np.ndarray, dt_s: float) -> np.ndarray:
    """Positions of leaders driving speed profiles ``(n, T+1)`` (ballistic, trapezoidal), m."""
    disp = 0.5 * (speed_mps[:, 1:] + speed_mps[:, :-1]) * dt_s
    return np.concatenate([x0_m[:, None], x0_m[:, None] + np.cumsum(disp, axis=1)], axis=1)


def ou_episodes(
    n: int, params: RewardParams, seed: int, ou: OUParams = OUParams(), config: EnvConfig = EnvConfig()
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fresh OU episodes as in training: ``(leader_speed (n, T+1), follower speed0, gap0)``."""
    rng = np.random.default_rng(seed)
    v0 = rng.uniform(0.0, params.v_des, n)
    vl0 = rng.uniform(0.0, params.v_des, n)
    prof = ou_speed_profile(rng, vl0, config.episode_steps, ou, params.dt)
    return prof, v0, np.full(n, config.init_gap_m)


def scaled_ou(ou: OUParams, v_des_mps: float, base_v_des_mps: float = RewardParams().v_des) -> OUParams:
    """The OU leader of a driver with desired speed ``v_des``: mean and upper clip scaled by ``v_des / 15``."""
    s = float(v_des_mps) / base_v_des_mps
    return replace(ou, mu=ou.mu * s, v_max=ou.v_max * s)


def style_params(base: RewardParams, values: dict[str, np.ndarray]) -> RewardParams:
    """``base`` with the given fields replaced (scalars or arrays, one driver per row)."""
    return replace(base, **values)


def draw_styles(rng: np.random.Generator, style: StyleRanges, base: RewardParams, n: int) -> RewardParams:
    """``n`` drivers with styles uniform over the trained ranges (arrays ``(n,)``)."""
    return style_params(base, {k: rng.uniform(*style.bounds(k), n) for k in style.names})


def ou_leaders(
    rng: np.random.Generator, params: RewardParams, ou: OUParams, steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Fresh episodes as in styled training: ``(leader speed (n, steps+1), follower speed0 (n,))``."""
    v_des = np.asarray(params.v_des, dtype=float)
    v0 = rng.uniform(0.0, v_des)
    vl0 = rng.uniform(0.0, v_des)
    prof = np.concatenate(
        [ou_speed_profile(rng, vl0[i : i + 1], steps, scaled_ou(ou, v_des[i]), params.dt) for i in range(v_des.size)]
    )
    return prof, v0
