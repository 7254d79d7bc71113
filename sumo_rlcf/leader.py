"""Leader speed profiles: the paper's truncated Ornstein-Uhlenbeck process (eq. AR1).

``dv = theta (mu - v) dt + sigma dW``, Euler-Maruyama with ``dW ~ N(0, dt)``;
the whole profile is generated first and then clipped to ``[v_min, v_max]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sumo_rlcf.dynamics import DT_S


@dataclass(frozen=True)
class OUParams:
    """Parameters of the leader's Ornstein-Uhlenbeck speed process (paper section 4.3)."""

    theta: float = 0.132
    """Mean-reversion rate, 1/s."""
    mu: float = 7.5
    """Long-run mean speed, m/s."""
    sigma: float = 3.847
    """Diffusion, m/s^1.5."""
    v_min: float = 0.0
    """Lower clip of the generated profile, m/s."""
    v_max: float = 16.6
    """Upper clip of the generated profile, m/s."""

    def __post_init__(self) -> None:
        if not (self.theta >= 0 and self.sigma >= 0 and self.v_max > self.v_min >= 0):
            raise ValueError(f"invalid OU parameters {self}: need theta, sigma >= 0 and v_max > v_min >= 0")


def ou_speed_profile(
    rng: np.random.Generator,
    v0_mps: np.ndarray,
    n_steps: int,
    params: OUParams = OUParams(),
    dt_s: float = DT_S,
) -> np.ndarray:
    """Speed profiles of shape ``(len(v0), n_steps + 1)``, m/s, starting at ``v0``.

    Column 0 is ``v0`` itself (clipped like the rest).
    """
    v0 = np.atleast_1d(np.asarray(v0_mps, dtype=float))
    n = v0.shape[0]
    dw = rng.normal(0.0, np.sqrt(dt_s), size=(n, n_steps))
    v = np.empty((n, n_steps + 1))
    v[:, 0] = v0
    for k in range(n_steps):
        v[:, k + 1] = v[:, k] + params.theta * (params.mu - v[:, k]) * dt_s + params.sigma * dw[:, k]
    return np.clip(v, params.v_min, params.v_max)
