"""Leader speed profiles: the paper's truncated Ornstein-Uhlenbeck process (eq. AR1), and the deterministic leaders
of the checks (the section 5.1 leader, smooth synthetic leaders like measured ones).

``dv = theta (mu - v) dt + sigma dW``, Euler-Maruyama with ``dW ~ N(0, dt)``;
the whole profile is generated first and then clipped to ``[v_min, v_max]``.

Beyond the paper (off by default): a share ``smooth_frac`` of the profiles is
passed through a first-order lag of time constant ``smooth_s``,
``v_f += (v - v_f) dt / smooth_s``. The paper's process changes speed by
``sigma sqrt(dt)`` = 1.2 m/s per 0.1 s step (accelerations of order
10 m/s^2 every step), which no car does; behind such leaders the safest gap
is far above ``g_opt`` and the short time gaps of measured traffic are never
rewarded. The lagged profiles stay inside ``[v_min, v_max]`` (a convex
combination of clipped speeds) and have accelerations of about
``sigma / sqrt(2 smooth_s)`` m/s^2 rms, like real lead cars.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sumo_rlcf.core.dynamics import DT_S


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
    smooth_frac: float = 0.0
    """Share of profiles lagged by ``smooth_s`` (0 = the paper's process only)."""
    smooth_s: float = 2.0
    """Time constant of the lag of the smoothed profiles, s."""

    def __post_init__(self) -> None:
        if not (self.theta >= 0 and self.sigma >= 0 and self.v_max > self.v_min >= 0):
            raise ValueError(f"invalid OU parameters {self}: need theta, sigma >= 0 and v_max > v_min >= 0")
        if not (0.0 <= self.smooth_frac <= 1.0 and self.smooth_s > 0):
            raise ValueError(f"invalid OU parameters {self}: need smooth_frac in [0, 1] and smooth_s > 0")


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
    th, mu = params.theta, params.mu
    v = _recurrence(lambda x, s: x + th * (mu - x) * dt_s + s, v0, params.sigma * dw)  # Euler-Maruyama
    v = np.clip(v, params.v_min, params.v_max)
    if params.smooth_frac > 0:
        rows = rng.random(n) < params.smooth_frac
        v[rows] = first_order_lag(v[rows], params.smooth_s, dt_s)
    return v


_SCALAR_ROWS = 32
"""Below this many rows a recurrence runs row by row on Python floats: the same IEEE operations in the same order,
so the same values to the bit, without NumPy's per-call cost on a handful of rows (the trainer resets a few
environments at a time)."""


def _recurrence(step, first: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """``out[:, 0] = first``, ``out[:, k + 1] = step(out[:, k], inputs[:, k])``, shape ``(n, m + 1)`` for inputs
    ``(n, m)``: column by column for many rows, row by row on Python floats for few."""
    n, m = inputs.shape
    out = np.empty((n, m + 1))
    if n >= _SCALAR_ROWS:
        out[:, 0] = first
        for k in range(m):
            out[:, k + 1] = step(out[:, k], inputs[:, k])
        return out
    for i, row_inputs in enumerate(inputs.tolist()):
        x = float(first[i])
        row = [x]
        for u in row_inputs:
            x = step(x, u)
            row.append(x)
        out[i] = row
    return out


def first_order_lag(speed_mps: np.ndarray, tau_s: float, dt_s: float = DT_S) -> np.ndarray:
    """``y_0 = x_0``, ``y_{k+1} = y_k + (x_{k+1} - y_k) dt / tau`` along the last axis (``dt <= tau``)."""
    x = np.asarray(speed_mps, dtype=float)
    alpha = min(dt_s / tau_s, 1.0)
    rows = x.reshape(-1, x.shape[-1])
    y = _recurrence(lambda y, xn: y + alpha * (xn - y), rows[:, 0], rows[:, 1:])
    return y.reshape(x.shape)


def piecewise_linear(times_s: list[float], speeds_mps: list[float], dt_s: float = DT_S) -> np.ndarray:
    """Speed profile through the given (time, speed) knots, sampled every ``dt_s``."""
    t = np.arange(0.0, times_s[-1] + 0.5 * dt_s, dt_s)
    return np.interp(t, times_s, speeds_mps)


FAST_LEADER_MARGIN_MPS = 5.0
"""How much faster than the follower's v_des the section 5.1 leader runs at its end (at least its 20 m/s)."""
FAST_PHASE_FROM_S, FAST_PHASE_FROM_MPS = 88.0, 8.0
"""Where the section 5.1 leader starts its last acceleration, to that faster speed: time and speed."""


STAND_S = 30.0
"""How long the section 5.1 leader stands 200 m ahead of the follower at rest, s."""


def external_leader_profile(dt_s: float = DT_S, v_des_mps: float = 15.0, stand_s: float = STAND_S) -> np.ndarray:
    """The section 5.1 leader: standing 200 m ahead until 30 s, drives off to 12 m/s,
    brakes at -9 m/s^2 to a stop at 46 s, moves in waves, runs faster than the follower's v_des from 96 s: at the
    paper's 20 m/s, or ``v_des + FAST_LEADER_MARGIN_MPS`` for a driver whose v_des is above 15 m/s. ``stand_s``
    above 30 s: it stands that long, every later phase as much later (a slow driver's approach)."""
    fast = max(20.0, float(v_des_mps) + FAST_LEADER_MARGIN_MPS)
    late = max(float(stand_s), STAND_S) - STAND_S
    knots = [
        (0.0, 0.0), (30.0, 0.0), (36.0, 12.0), (46.0, 12.0), (46.0 + 12.0 / 9.0, 0.0), (52.0, 0.0),
        (56.0, 6.0), (60.0, 10.0), (64.0, 6.0), (68.0, 3.0), (72.0, 8.0), (76.0, 12.0), (80.0, 7.0),
        (84.0, 4.0), (FAST_PHASE_FROM_S, FAST_PHASE_FROM_MPS), (96.0, fast), (130.0, fast),
    ]
    t, v = zip(*knots)
    return piecewise_linear([0.0] + [x + late for x in t[1:]], list(v), dt_s)


def smooth_leaders(dt_s: float = DT_S, seed: int = 0, n: int = 40, duration_s: float = 120.0) -> np.ndarray:
    """Smooth leaders like measured ones: two sinusoids about 9 m/s, speeds in [4.5, 13.5] m/s, |a| <= 2.1 m/s^2."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s + 0.5 * dt_s, dt_s)
    p1, p2 = rng.uniform(20.0, 60.0, (n, 1)), rng.uniform(8.0, 15.0, (n, 1))
    f1, f2 = rng.uniform(0, 2 * np.pi, (n, 1)), rng.uniform(0, 2 * np.pi, (n, 1))
    return 9.0 + 3.0 * np.sin(2 * np.pi * t / p1 + f1) + 1.5 * np.sin(2 * np.pi * t / p2 + f2)
