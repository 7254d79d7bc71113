"""The section 5 experiments as pure functions of acceleration functions and leader arrays.

Followers are simulated with ``sumo_rlcf.core.rollout`` (the training kinematics);
IDM followers use ``sumo_rlcf.core.idm.idm_acceleration`` clipped to
``[a_min, a_max] = [-9, a_max]`` m/s^2 (the same physical braking limit as the
RL actor). Every platoon first drives ``WARMUP_S`` behind its leader holding
its initial speed, each follower started at speed ``v_l(0)``, gap
``g_min + T v_l(0)``, acceleration 0; the warm-up is then cut off, so the
measured profile finds every follower settled in its own equilibrium.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sumo_rlcf.core.dynamics import DT_S
from sumo_rlcf.core.idm import IDMParams, idm_acceleration
from sumo_rlcf.core.leader import OUParams, ou_speed_profile
from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.core.rollout import AccelFn, Trajectory, chain, platoon
from sumo_rlcf.core.safety import time_to_collision
from sumo_rlcf.eval.metrics import following_time_gap

A_MIN = -9.0
"""Physical braking limit of every simulated follower, m/s^2."""
WARMUP_S = 60.0
"""Seconds each platoon drives behind its leader at the leader's initial speed before the profile, cut off
afterwards. No model keeps the reward's nominal gap g_min + T v exactly (the default RL model keeps 1.35-1.42 s
for T = 1.5, the IDM s*(v) / sqrt(1 - (v / v_des)^4)), so a follower started there adjusts its gap in the first
seconds, and each follower of a platoon does so again: that start transient, not the leader, can make the
variance grow along a platoon started so (measured in docs/research-log.md). Statistics are then about the
leader only."""


def idm_follower(params: IDMParams, a_min: float = A_MIN) -> AccelFn:
    """An IDM follower as an ``AccelFn``: ``clip(idm_acceleration, a_min, a_max)``.

    ``params`` may be an :class:`IDMParams` or any object with array-valued
    fields of the same names (one parameter set per simulated follower), as the
    batched calibration uses.
    """

    def fn(v, a, vl, g):
        return np.clip(idm_acceleration(v, vl, g, params), a_min, params.a_max)

    return fn


def idm_like(p: RewardParams) -> IDMParams:
    """The IDM with the driver parameters of an RL model (v_des, T, g_min, a_max, b_comf)."""
    return IDMParams(v_des=p.v_des, T=p.T, g_min=p.g_min, a_max=p.a_max, b_comf=p.b_comf)


# -- leaders ------------------------------------------------------------------------------------------------------
@dataclass
class LeaderSet:
    """Leader speed profiles padded to one length; ``valid`` marks the measured steps."""

    name: str
    speed: np.ndarray
    """(n, T) m/s; after a profile's end the leader holds its last speed."""
    valid: np.ndarray
    """(n, T) bool."""
    labels: list[str]
    measured_speed: list[np.ndarray] = field(default_factory=list)
    """Per leader: (n_followers, len) m/s of the measured followers (shifted like the leader), possibly empty."""
    shift_mps: np.ndarray | None = None
    """Per leader: the speed subtracted from the measured profile (0 if none), m/s."""

    @classmethod
    def synthetic(cls, name: str, speed: np.ndarray) -> "LeaderSet":
        """Generated leaders: every step valid, no measured followers, no shift; labelled ``NAME #i``."""
        n = len(speed)
        return cls(name, speed, np.ones_like(speed, dtype=bool), [f"{name} #{i}" for i in range(n)], [], np.zeros(n))


def _pad(profiles: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    n_t = max(p.size for p in profiles)
    speed = np.empty((len(profiles), n_t))
    valid = np.zeros((len(profiles), n_t), dtype=bool)
    for i, p in enumerate(profiles):
        speed[i, : p.size] = p
        speed[i, p.size :] = p[-1]
        valid[i, : p.size] = True
    return speed, valid


def ngsim_leaders(platoons: list) -> LeaderSet:
    """NGSIM I-80 chains: vehicle 1 leads, vehicles 2-6 are the measured followers (speeds 0-16 m/s: used as measured)."""
    pls = [p for p in platoons if p.meta.get("format") == "ngsim"]
    speed, valid = _pad([p.speed[0] for p in pls]) if pls else (np.zeros((0, 2)), np.zeros((0, 2), bool))
    return LeaderSet("NGSIM I-80", speed, valid, [p.name for p in pls], [p.speed[1:] for p in pls], np.zeros(len(pls)))


SHIFT_TO_FRACTION_OF_V_DES = 0.8
"""OpenACC windows are shifted so that the leader's maximum speed is this fraction of v_des (the following
regime of ``eval.metrics.following_time_gap`` is a leader below 0.9 v_des)."""


def openacc_leaders(platoons: list, v_des: float, window_s: float = 120.0, max_windows: int | None = None) -> LeaderSet:
    """OpenACC leaders cut into ``window_s`` windows, each shifted down in speed so that its maximum is 0.8 v_des.

    The AstaZero leaders drive 16-28 m/s, above the shipped models' v_des = 15 m/s, where an RL follower
    just drives free at v_des and falls behind. Subtracting a constant speed per window keeps the leader's
    accelerations exactly (what string stability and TTC depend on) and brings it into the car-following
    range; speeds are then clipped at 0. Windows where the leader stands still most of the time are dropped.
    """
    profiles, labels, measured, shifts = [], [], [], []
    for p in platoons:
        if p.meta.get("format") != "openacc":
            continue
        n_w = round(window_s / p.dt)
        for k in range(0, p.time.size - n_w + 1, n_w):
            v = p.speed[0, k : k + n_w]
            if np.mean(v > 1.0) < 0.8:
                continue
            shift = max(0.0, float(v.max()) - SHIFT_TO_FRACTION_OF_V_DES * v_des)
            profiles.append(np.maximum(v - shift, 0.0))
            measured.append(np.maximum(p.speed[1:, k : k + n_w] - shift, 0.0))
            shifts.append(shift)
            labels.append(f"{p.name} {p.time[k]:.0f}-{p.time[k] + window_s:.0f} s")
    if max_windows is not None:
        profiles, labels, measured, shifts = profiles[:max_windows], labels[:max_windows], measured[:max_windows], shifts[:max_windows]
    if not profiles:
        return LeaderSet("OpenACC AstaZero", np.zeros((0, 2)), np.zeros((0, 2), bool), [], [], np.zeros(0))
    speed, valid = _pad(profiles)
    return LeaderSet("OpenACC AstaZero (speed-shifted)", speed, valid, labels, measured, np.array(shifts))


def ou_leaders(n: int, steps: int, seed: int, ou: OUParams | None = None, v_max0: float = 15.0) -> LeaderSet:
    """Training-like OU leaders (paper eq. AR1, clipped to [0, 16.6] m/s), initial speeds U[0, v_max0]."""
    rng = np.random.default_rng(seed)
    speed = ou_speed_profile(rng, rng.uniform(0.0, v_max0, n), steps, ou or OUParams())
    return LeaderSet.synthetic("OU", speed)


# -- platoons -----------------------------------------------------------------------------------------------------
@dataclass
class PlatoonRun:
    """A chain of followers behind each leader of a :class:`LeaderSet` (trajectories from the profile's start)."""

    leaders: LeaderSet
    followers: list[Trajectory]
    params: RewardParams | IDMParams
    """Of the followers (the first one's, in a mixed platoon)."""
    warmup_s: float = 0.0
    """Seconds driven before the profile (cut off); 0: the followers start the profile at the nominal gap."""
    warmup_collided: list[np.ndarray] | None = None
    """Per follower, ``(n_leaders,)``: did it collide during the warm-up (cut off from ``followers``)?"""

    @property
    def n_collisions(self) -> int:
        """Followers (over all leaders) that collided during the warm-up or the profile."""
        warm = self.warmup_collided or [False] * len(self.followers)
        return int(sum(((np.where(self.leaders.valid, tr.gap, np.inf) <= 0).any(axis=1) | w).sum()
                       for tr, w in zip(self.followers, warm)))

    def accel(self) -> np.ndarray:
        """(n_positions, n_leaders, T-1) accelerations, leader first, m/s^2 (realized: speed differences)."""
        lv = self.leaders.speed
        out = [np.diff(lv, axis=1) / DT_S] + [tr.accel[:, 1:] for tr in self.followers]
        return np.stack(out)

    def speeds(self) -> np.ndarray:
        """(n_positions, n_leaders, T) speeds, leader first, m/s."""
        return np.stack([self.leaders.speed] + [tr.speed for tr in self.followers])

    def ttc(self, position: int = 1) -> np.ndarray:
        """(n_leaders, T) TTC of follower ``position`` (1 = first) to the vehicle ahead, s; inf where not closing."""
        ahead = self.leaders.speed if position == 1 else self.followers[position - 2].speed
        tr = self.followers[position - 1]
        return np.where(self.leaders.valid, time_to_collision(tr.gap, tr.speed, ahead), np.inf)


def run_platoon(accel_fn: AccelFn, leaders: LeaderSet, params, n_followers: int = 5, warmup_s: float = WARMUP_S) -> PlatoonRun:
    """``n_followers`` identical followers behind every leader (see :func:`run_mixed_platoon`)."""
    return run_mixed_platoon([(accel_fn, params)] * n_followers, leaders, warmup_s)


def run_mixed_platoon(members: list[tuple[AccelFn, object]], leaders: LeaderSet, warmup_s: float = WARMUP_S) -> PlatoonRun:
    """A chain of followers ``(accel_fn, params)``, first to last, behind every leader. Each is started at
    ``v_l(0)``, ``g_min + T v_l(0)`` (its own ``params``) ``warmup_s`` before the profile, behind the vehicle
    ahead while the leader holds ``v_l(0)``; the returned trajectories start with the profile."""
    if not members:
        raise ValueError("a platoon needs at least one follower")
    n_w = int(round(warmup_s / DT_S))
    v0 = leaders.speed[:, 0]
    lv = np.concatenate([np.repeat(v0[:, None], n_w, axis=1), leaders.speed], axis=1)
    full = chain([(fn, prm.g_min + prm.T * v0) for fn, prm in members], lv, v0)
    warm = [(tr.gap[:, : n_w + 1] <= 0).any(axis=1) for tr in full]
    trs = [Trajectory(tr.pos[:, n_w:], tr.speed[:, n_w:], tr.accel[:, n_w:], tr.gap[:, n_w:]) for tr in full]
    return PlatoonRun(leaders, trs, members[0][1], n_w * DT_S, warm)


def masked_stat(x: np.ndarray, valid: np.ndarray, fn=np.var, skip: int = 20) -> np.ndarray:
    """``fn`` over the valid steps of each row after dropping the first ``skip`` steps (start transient)."""
    out = np.empty(x.shape[:-1])
    for idx in np.ndindex(*x.shape[:-1]):
        row, ok = x[idx], valid[idx[-1], : x.shape[-1]].copy()
        ok[:skip] = False
        out[idx] = fn(row[ok]) if ok.any() else np.nan
    return out


START_TRANSIENT_STEPS = 20
"""Steps (2 s) the statistics drop from a platoon started at the nominal gap without warm-up (the gate's
advisory); after a warm-up there is no start transient, and dropping steps would only cut the leader's first
disturbance while keeping the followers' later response to it."""


def _skip(run: PlatoonRun, skip: int | None) -> int:
    return skip if skip is not None else (0 if run.warmup_s > 0 else START_TRANSIENT_STEPS)


def accel_variance(run: PlatoonRun, skip: int | None = None) -> np.ndarray:
    """(n_positions, n_leaders) variance of the acceleration, (m/s^2)^2, leader at position 0, over the profile
    (``skip``: steps dropped at its start; default none after a warm-up, else ``START_TRANSIENT_STEPS``)."""
    return masked_stat(run.accel(), run.leaders.valid[:, 1:], np.var, _skip(run, skip))


def speed_std(run: PlatoonRun, skip: int | None = None) -> np.ndarray:
    """(n_positions, n_leaders) std of the speed about its mean (perturbation amplitude), m/s (``skip`` as
    :func:`accel_variance`)."""
    return masked_stat(run.speeds(), run.leaders.valid, np.std, _skip(run, skip))


def measured_accel_variance(leaders: LeaderSet, skip: int = 0) -> list[np.ndarray]:
    """Per leader: variance of the leader's and its measured followers' accelerations (speed differences)."""
    out = []
    for i, m in enumerate(leaders.measured_speed):
        n = m.shape[1]
        rows = np.vstack([leaders.speed[i, :n][None], m])
        out.append(np.var(np.diff(rows, axis=1)[:, skip:] / DT_S, axis=1))
    return out


def strictly_decreasing(values: np.ndarray) -> np.ndarray:
    """Per column of ``(n_positions, n)``: is every position's value below the one ahead?"""
    return np.all(np.diff(values, axis=0) < 0, axis=0)


# -- frequency response -------------------------------------------------------------------------------------------
@dataclass
class FrequencyResponse:
    freq_hz: np.ndarray
    base_speed_mps: np.ndarray
    gain: np.ndarray
    """(n_base, n_freq) follower speed amplitude / leader speed amplitude."""
    collisions: int


def sinusoid_gain(
    accel_fn: AccelFn,
    params,
    base_mps: np.ndarray,
    freq_hz: np.ndarray,
    amplitude_mps: float = 1.0,
    settle_s: float = 60.0,
    measure_s: float = 300.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Per row: ``|G|`` of one follower behind ``v_l = base + A sin(2 pi freq t)`` and whether it collided.

    ``base_mps``, ``freq_hz``: ``(n,)``; ``params`` fields scalars or ``(n,)`` (one driver per row; the follower
    starts at ``g_min + T base``). The amplitude is the least-squares fit of ``c + a sin + b cos`` over the
    whole periods in the last ``measure_s`` seconds after ``settle_s`` of transient.
    """
    base, ff = np.broadcast_arrays(np.asarray(base_mps, dtype=float), np.asarray(freq_hz, dtype=float))
    t = np.arange(0.0, settle_s + measure_s + 0.5 * DT_S, DT_S)
    lv = base[:, None] + amplitude_mps * np.sin(2 * np.pi * ff[:, None] * t[None])
    (tr,) = platoon(accel_fn, lv, 1, base, np.asarray(params.g_min) + np.asarray(params.T) * base)
    gain = np.empty(base.size)
    for i in range(base.size):
        period = 1.0 / ff[i]
        span = np.floor(measure_s / period) * period
        sel = t >= t[-1] - span - 1e-9
        w = 2 * np.pi * ff[i] * t[sel]
        basis = np.column_stack([np.ones(w.size), np.sin(w), np.cos(w)])
        coef, *_ = np.linalg.lstsq(basis, tr.speed[i, sel], rcond=None)
        gain[i] = np.hypot(coef[1], coef[2]) / amplitude_mps
    return gain, np.asarray(tr.collided)


def frequency_response(
    accel_fn: AccelFn,
    params,
    freq_hz: np.ndarray,
    base_speeds_mps: tuple[float, ...] = (5.0, 10.0),
    amplitude_mps: float = 1.0,
    settle_s: float = 60.0,
    measure_s: float = 300.0,
) -> FrequencyResponse:
    """|G(w)| of one follower behind ``v_l = v0 + A sin(2 pi f t)`` for every base speed ``v0`` and frequency ``f``
    (``sinusoid_gain``)."""
    f = np.asarray(freq_hz, dtype=float)
    base = np.repeat(np.asarray(base_speeds_mps, dtype=float), f.size)
    gain, collided = sinusoid_gain(accel_fn, params, base, np.tile(f, len(base_speeds_mps)), amplitude_mps, settle_s, measure_s)
    return FrequencyResponse(f, np.asarray(base_speeds_mps, dtype=float), gain.reshape(len(base_speeds_mps), f.size), int(collided.sum()))


# -- time gap -----------------------------------------------------------------------------------------------------
def actual_time_gap(tr: Trajectory, row: int, params, v_min_mps: float = 1.0) -> np.ndarray:
    """The paper's actual time gap ``(g - g_min) / v`` over time, NaN where ``v <= v_min``; s."""
    v = tr.speed[row]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(v > v_min_mps, (tr.gap[row] - params.g_min) / v, np.nan)


def pooled_time_gap(run: PlatoonRun, params: RewardParams) -> float:
    """Mean ``(g - g_min) / v`` of the first followers over the following regime (v > 5 m/s, leader below
    0.9 v_des; as ``eval.metrics.following_time_gap``), valid steps only."""

    lv = np.where(run.leaders.valid, run.leaders.speed, np.inf)
    return following_time_gap(run.followers[0], lv, params)[0]


# -- steady following ---------------------------------------------------------------------------------------------
@dataclass
class SteadyState:
    speed_mps: np.ndarray
    accel_std: np.ndarray
    """Std of the follower's acceleration after the transient, m/s^2 (0 for a settled follower)."""
    speed_std: np.ndarray
    mean_gap_m: np.ndarray
    collisions: int


def steady_following(accel_fn: AccelFn, params, speeds_mps: np.ndarray, settle_s: float = 60.0, measure_s: float = 120.0) -> SteadyState:
    """One follower behind a leader at constant speed, from equilibrium: does it settle, or keep oscillating?"""
    v = np.asarray(speeds_mps, dtype=float)
    n_t = round((settle_s + measure_s) / DT_S) + 1
    (tr,) = platoon(accel_fn, np.repeat(v[:, None], n_t, axis=1), 1, v, params.g_min + params.T * v)
    k = round(settle_s / DT_S)
    return SteadyState(v, tr.accel[:, k:].std(axis=1), tr.speed[:, k:].std(axis=1), tr.gap[:, k:].mean(axis=1), int(tr.collided.sum()))
