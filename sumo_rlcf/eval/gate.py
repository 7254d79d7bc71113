"""The quality gate: what 'trained' means for a shipped model.

* 0 collisions in ``n_episodes`` fresh OU-leader episodes of 500 steps;
* the section 5.1 external-leader scenario: peak deceleration while approaching
  the standing leader <= 2.5 m/s^2, standstill gap g_min +- 1 m, no collision
  through the emergency stop with peak deceleration <= 6 m/s^2, speed back to
  v_des +- 0.3 m/s when the leader is faster (20 m/s, or 5 m/s above a v_des above 15);
  the leader stands 30 s, longer for a driver too slow to close up by then (``approach_stand_s``);
* with a free policy: with no leader at all, from the free gate's starts, speed within v_des +- 0.3 m/s after
  its settling time (the car-following policy sees g_max there and is in the minimum too);
* the mean time gap ``(g - g_min) / v`` in the following regime (v > 5 m/s,
  leader slower than 0.9 v_des) within 20 % of T;
* beyond these, reported as an *advisory* (not gating): from rest behind a
  standing leader 3-100 m ahead, the follower closes up to g_min +- 1 m within
  40 s (else an all-RL queue or ring started from rest never moves);
* advisories for string stability (sections 5.2-5.3): behind leaders at
  constant speed the follower settles (acceleration std below 0.05 m/s^2
  after 60 s, no self-sustained oscillation), and in a platoon of five behind
  smooth leaders the acceleration variance decreases from each vehicle to the
  next (mean over leaders), and the amplification |G(f)| of a sinusoidal leader
  speed (1 m/s about 5, 10 and 13 m/s, 0.01-0.5 Hz) stays at or below 1;
* a safety advisory: no collision in the stress suite's emergency stops
  (``sumo_rlcf.stress``: equal speeds, 0.25-1.5 x the equilibrium gap, the
  leader braking at -9 m/s^2) where braking at -9 m/s^2 avoids one.

The gate is a pure function of an acceleration function, so it runs on the
numpy model, on a policy during training, or on anything else.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from sumo_rlcf.core.data import default_data_dir, measured_leaders
from sumo_rlcf.core.dynamics import ballistic_step
from sumo_rlcf.core.episodes import EnvConfig, ou_episodes
from sumo_rlcf.core.leader import FAST_PHASE_FROM_MPS, FAST_PHASE_FROM_S, STAND_S, smooth_leaders
from sumo_rlcf.core.reward import RewardParams, free_reward
from sumo_rlcf.core.rollout import AccelFn, follow, follow_speed_profile
from sumo_rlcf.eval.experiments import (
    LeaderSet,
    accel_variance,
    frequency_response,
    idm_follower,
    idm_like,
    run_platoon,
    steady_following,
)
from sumo_rlcf.eval.metrics import (
    EXTERNAL_START_GAP_M,
    episode_return,
    external_leader_run,
    following_time_gap,
    time_gap_within,
)
from sumo_rlcf.eval.stress import emergency_family, evaluate_family

STANDSTILL_START_GAPS_M = (3.0, 5.0, 8.0, 12.0, 20.0, 30.0, 50.0, 100.0)
"""Initial gaps of the standstill-start check: follower and leader at rest, m."""

EXTERNAL_PHASES_S = {"approach": (0.0, 30.0), "emergency": (46.0, 52.0), "fast_leader": (115.0, 130.0)}
"""The checked phases of the section 5.1 scenario with its leader standing 30 s; later by as much for a longer stand."""
APPROACH_SLACK_S = 10.0
"""The section 5.1 leader stands this much longer than a driver's fastest comfortable approach, at least 30 s."""


def fastest_approach_s(params: RewardParams, decel_max: float, distance_m: float) -> float:
    """The shortest time from rest to a standstill ``distance_m`` on: at a_max, at most v_des, braking at
    ``decel_max`` (no jerk limit)."""
    a, b, v_top = float(params.a_max), float(decel_max), float(params.v_des)
    v_peak = min(v_top, float(np.sqrt(2.0 * distance_m / (1.0 / a + 1.0 / b))))
    ramps = v_peak * v_peak / 2.0 * (1.0 / a + 1.0 / b)
    return v_peak / a + v_peak / b + (distance_m - ramps) / v_peak


def approach_stand_s(params: RewardParams, limits: "GateLimits") -> float:
    """How long the section 5.1 leader stands for a driver: 30 s (the paper's), or ``APPROACH_SLACK_S`` more than
    its fastest approach to g_min at its a_max and the approach limit, in whole seconds, if that is longer (Table
    3's driver: 19.95 s; the OpenACC platoon3 driver, a_max 1.04 and b_comf 0.66 m/s^2: 29.3 s, so 40 s)."""
    fastest = fastest_approach_s(params, limits.approach_decel_max, EXTERNAL_START_GAP_M - float(params.g_min))
    return max(STAND_S, float(np.ceil(fastest + APPROACH_SLACK_S)))


def gate_external_run(accel_fn: AccelFn, params: RewardParams, limits: "GateLimits"):
    """The section 5.1 scenario as the gate runs it for a driver (its leader standing ``approach_stand_s``):
    ``(time, leader_speed, follower trajectory, stand s)``."""
    stand = approach_stand_s(params, limits)
    return (*external_leader_run(accel_fn, params.dt, params.v_des, stand), stand)


def external_phases(stand_s: float) -> dict[str, tuple[float, float]]:
    """``EXTERNAL_PHASES_S`` for a leader standing ``stand_s``: the approach until it drives off, the rest later by
    as much."""
    late = stand_s - STAND_S
    return {k: (0.0, stand_s) if k == "approach" else (a + late, b + late) for k, (a, b) in EXTERNAL_PHASES_S.items()}


@dataclass
class GateLimits:
    n_episodes: int = 1000
    approach_decel_max: float = 2.5
    standstill_gap_tol_m: float = 1.0
    emergency_decel_max: float = 6.0
    v_des_tol_mps: float = 0.3
    time_gap_rel_tol: float = 0.2
    standstill_start_s: float = 40.0
    steady_speeds_mps: tuple[float, ...] = (2.0, 4.0, 7.0, 10.0, 13.0)
    steady_accel_std_max: float = 0.05
    platoon_followers: int = 5
    gain_speeds_mps: tuple[float, ...] = (5.0, 10.0, 13.0)
    gain_freqs_hz: tuple[float, ...] = (0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5)


EMERGENCY_SPEED_MPS, EMERGENCY_LEADER_DECEL_MPS2 = 12.0, 9.0
"""The emergency phase of the section 5.1 leader (``core.leader.external_leader_profile``): from 12 m/s to a stop
at -9 m/s^2."""


def driver_limits(params: RewardParams, base: GateLimits = GateLimits()) -> GateLimits:
    """The gate's limits scaled to a driver: the approach and emergency deceleration limits in proportion to its
    b_comf (the defaults, 2.5 and 6 m/s^2, are 1.25 and 3 times Table 3's b_comf of 2 m/s^2, so Table 3's driver
    keeps them). g_min, T and v_des enter the checks through ``params`` already."""
    k = float(params.b_comf) / RewardParams().b_comf
    return replace(base, approach_decel_max=base.approach_decel_max * k, emergency_decel_max=base.emergency_decel_max * k)


def infeasible_checks(params: RewardParams, limits: GateLimits) -> dict[str, str]:
    """The checks no driver of ``params`` can pass within ``limits``, with the reason: the emergency stop, where
    even from its equilibrium gap ``g_min + T v`` the deceleration needed to stop behind the leader exceeds the
    emergency limit; v_des behind the fast leader, where even at a_max from the leader's 8 m/s at 88 s the driver
    cannot reach its v_des by the start of the checked phase."""
    out = {}
    v, b = EMERGENCY_SPEED_MPS, EMERGENCY_LEADER_DECEL_MPS2
    gap = float(params.g_min) + float(params.T) * v
    need = v**2 / (2.0 * (gap + v**2 / (2.0 * b)))
    if need > limits.emergency_decel_max:
        out["emergency_stop"] = (f"stopping from {v:g} m/s behind a leader braking at -{b:g} m/s^2 from its equilibrium "
                                 f"gap of {gap:.1f} m needs at least {need:.2f} m/s^2, above the limit of "
                                 f"{limits.emergency_decel_max:.2f} m/s^2 for its b_comf of {float(params.b_comf):g}")
    window = EXTERNAL_PHASES_S["fast_leader"][0] - FAST_PHASE_FROM_S
    climb = (float(params.v_des) - FAST_PHASE_FROM_MPS) / float(params.a_max)
    if climb > window:
        out["v_des_when_leader_fast"] = (f"from {FAST_PHASE_FROM_MPS:g} m/s to its v_des of {float(params.v_des):g} m/s "
                                         f"takes {climb:.1f} s at its a_max of {float(params.a_max):g} m/s^2, longer than "
                                         f"the {window:g} s before the checked phase")
    return out


SAFETY_ADVISORIES = ("stress_emergency",)
"""Advisories that rank before the others when choosing a checkpoint: safety before comfort."""


@dataclass
class GateResult:
    passed: bool
    """All ``checks`` passed (``advisories`` are reported, not gating)."""
    checks: dict[str, bool]
    figures: dict[str, float]
    limits: dict = field(default_factory=dict)
    advisories: dict[str, bool] = field(default_factory=dict)
    """Checks beyond the gate's, reported and preferred when choosing checkpoints."""
    infeasible: dict[str, str] = field(default_factory=dict)
    """Checks that no driver with these parameters can pass under these limits, each with the reason
    (``infeasible_checks``); they still count as failed, and do not rank checkpoints (``counted``)."""

    def counted(self) -> int:
        """The checks passed that rank checkpoints: all but those infeasible for the driver, which a policy passes
        only by not driving as the driver (one that never sets off passes the emergency stop)."""
        return sum(v for k, v in self.checks.items() if k not in self.infeasible)

    def key(self) -> tuple:
        """Ordering of checkpoints: passed, checks passed (``counted``), safety advisories passed, other advisories
        passed, score."""
        safety = sum(v for k, v in self.advisories.items() if k in SAFETY_ADVISORIES)
        other = sum(v for k, v in self.advisories.items() if k not in SAFETY_ADVISORIES)
        return (self.passed, self.counted(), safety, other, self.figures.get("score", 0.0))

    def summary(self) -> str:
        marks = ", ".join(f"{k} {'ok' if v else 'FAIL'}" for k, v in self.checks.items())
        if self.advisories:
            marks += " | advisory: " + ", ".join(f"{k} {'ok' if v else 'FAIL'}" for k, v in self.advisories.items())
        figs = ", ".join(f"{k}={v:.3g}" for k, v in self.figures.items())
        why = "".join(f" | {k} infeasible for this driver: {v}" for k, v in self.infeasible.items())
        return f"gate {'PASSED' if self.passed else 'failed'}: {marks} | {figs}{why}"

    def to_dict(self) -> dict:
        return asdict(self)


def evaluate_gate(
    accel_fn: AccelFn,
    params: RewardParams,
    limits: GateLimits = GateLimits(),
    seed: int = 12345,
    check_free: bool = True,
    with_advisories: bool = True,
) -> GateResult:
    """Run the synthetic part of the gate (OU collisions, section 5.1 scenario, time gap behind OU leaders).

    ``check_free`` includes the v_des check of the fast-leader phase, which only
    an arbitrated model (with a free-driving policy) can pass. ``with_advisories=False`` skips the advisories (about
    two thirds of the gate's time): the checks, ``passed`` and their figures are the same, ``advisories`` is empty.
    """
    figures: dict[str, float] = {}
    checks: dict[str, bool] = {}
    advisories: dict[str, bool] = {}
    prof, v0, g0 = ou_episodes(limits.n_episodes, params, seed)
    tr = follow_speed_profile(accel_fn, prof, v0, g0, 0.0, params.dt)
    figures["ou_collisions"] = float(tr.collided.sum())
    figures["ou_min_gap_m"] = float(tr.gap.min())
    figures["ou_mean_return"] = float(episode_return(tr, prof, params).mean())
    figures["score"] = figures["ou_mean_return"]
    checks["ou_no_collision"] = figures["ou_collisions"] == 0

    t, lv, ext, stand = gate_external_run(accel_fn, params, limits)
    phase = {k: (t >= a) & (t < b) for k, (a, b) in external_phases(stand).items()}
    acc, gap, v = ext.accel[0], ext.gap[0], ext.speed[0]
    figures["approach_peak_decel"] = float(-acc[phase["approach"]].min())
    figures["standstill_gap_m"] = float(gap[np.searchsorted(t, stand - 0.05)])
    figures["emergency_peak_decel"] = float(-acc[phase["emergency"]].min())
    figures["external_min_gap_m"] = float(gap.min())
    figures["fast_leader_speed_err"] = float(np.abs(v[phase["fast_leader"]] - params.v_des).max())
    checks["approach_comfortable"] = figures["approach_peak_decel"] <= limits.approach_decel_max
    checks["standstill_gap"] = abs(figures["standstill_gap_m"] - params.g_min) <= limits.standstill_gap_tol_m
    checks["emergency_stop"] = figures["external_min_gap_m"] > 0 and figures["emergency_peak_decel"] <= limits.emergency_decel_max
    if check_free:
        checks["v_des_when_leader_fast"] = figures["fast_leader_speed_err"] <= limits.v_des_tol_mps
        # no leader at all: the car-following policy observes g_max and is in the minimum too; one that brakes
        # there (it learnt nothing of standing far behind a leader) holds a car at rest on an empty road forever.
        # The free gate's 13 starts from rest to 1.2 v_des and 50 of its random ones
        free_lim = free_driver_limits(params, FreeGateLimits(n_episodes=50))
        _, err, _ = _free_episodes(lambda v, a: accel_fn(v, a, v, np.full(np.shape(v), np.inf)), params, free_lim, seed)
        figures["no_leader_speed_err"] = float(err.max())
        checks["v_des_without_leader"] = figures["no_leader_speed_err"] <= limits.v_des_tol_mps

    if not with_advisories:  # the time gap alone: the first follower of the chain below, which only it depends on
        lv_s = smooth_leaders(params.dt, seed + 1)
        tg_tr = run_platoon(accel_fn, LeaderSet.synthetic("smooth", lv_s), params, 1, warmup_s=0.0).followers[0]
        figures["smooth_time_gap_s"], _ = following_time_gap(tg_tr, lv_s, params)
        checks["time_gap"] = time_gap_within(figures["smooth_time_gap_s"], params.T, limits.time_gap_rel_tol)
        checks["time_gap_no_collision"] = not tg_tr.collided.any()
        return GateResult(all(checks.values()), checks, figures, asdict(limits), {}, infeasible_checks(params, limits))

    # from rest behind a standing leader (queues, a ring started from rest): close up to g_min, never stall
    g0 = np.array(STANDSTILL_START_GAPS_M)
    steps = int(round(limits.standstill_start_s / params.dt))
    st = follow_speed_profile(accel_fn, np.zeros((g0.size, steps + 1)), np.zeros(g0.size), g0, 0.0, params.dt)
    end_gap = st.gap[:, -1]
    figures["standstill_start_worst_gap_m"] = float(np.max(np.abs(end_gap - params.g_min)) + params.g_min)
    advisories["standstill_start"] = bool(
        np.all(np.abs(end_gap - params.g_min) <= limits.standstill_gap_tol_m) and not st.collided.any()
    )

    # time gap behind smooth synthetic leaders (the measured-leader check is in the tests and the validation),
    # the first follower of a platoon whose variance along the chain is the string-stability advisory

    lv_s = smooth_leaders(params.dt, seed + 1)
    # the gate's advisory starts the chain at the nominal gap, no warm-up: unchanged, so the shipped models' gate
    # records (computed so) stay reproducible
    chain = run_platoon(accel_fn, LeaderSet.synthetic("smooth", lv_s), params, limits.platoon_followers, warmup_s=0.0)
    tg_tr = chain.followers[0]
    tg, _ = following_time_gap(tg_tr, lv_s, params)
    figures["smooth_time_gap_s"] = tg
    checks["time_gap"] = time_gap_within(tg, params.T, limits.time_gap_rel_tol)
    checks["time_gap_no_collision"] = not tg_tr.collided.any()
    var = np.nanmean(accel_variance(chain), axis=1)
    figures["platoon_accel_var_first"] = float(var[1])
    figures["platoon_accel_var_last"] = float(var[-1])
    advisories["platoon_variance_decreasing"] = bool(np.all(np.diff(var) < 0) and chain.n_collisions == 0)
    steady = steady_following(accel_fn, params, np.array([v for v in limits.steady_speeds_mps if v < params.v_des]))
    figures["steady_accel_std_max"] = float(steady.accel_std.max())
    advisories["steady_following"] = bool(figures["steady_accel_std_max"] <= limits.steady_accel_std_max and steady.collisions == 0)
    fr = string_gain(accel_fn, params, limits)
    figures["gain_max"] = float(fr.gain.max())
    advisories["string_stable"] = bool(figures["gain_max"] <= 1.0 and fr.collisions == 0)


    res = evaluate_family(emergency_family(params), "model", accel_fn)
    figures["stress_emergency_avoidable_collisions"] = float(res.collisions_avoidable)
    advisories["stress_emergency"] = res.collisions_avoidable == 0
    return GateResult(all(checks.values()), checks, figures, asdict(limits), advisories, infeasible_checks(params, limits))


def string_gain(accel_fn: AccelFn, params: RewardParams, limits: GateLimits = GateLimits(), freqs_hz=None):
    """The string-stability measure of the gate (advisory ``string_stable``) and of the validation's styles:
    |G(f)| of one follower at ``limits.gain_speeds_mps`` below v_des, over ``freqs_hz`` (default
    ``limits.gain_freqs_hz``); a ``eval.experiments.FrequencyResponse``."""

    f = np.array(limits.gain_freqs_hz if freqs_hz is None else freqs_hz, dtype=float)
    return frequency_response(accel_fn, params, f, tuple(v for v in limits.gain_speeds_mps if v < params.v_des))


def measured_time_gap(accel_fn: AccelFn, platoons: list, params: RewardParams) -> tuple[float, int, int]:
    """Mean following-regime time gap ``(g - g_min) / v`` pooled over measured leaders.

    Each follower starts at its own equilibrium behind the measured leader
    (speed ``v_l(0)``, gap ``g_min + T v_l(0)``), as the differently
    parameterised agents of the paper's Fig. differentT follow one leader.
    ``platoons``: ``sumo_rlcf.core.data.Platoon`` objects. Returns ``(mean time gap s,
    steps pooled, collisions)``.
    """
    num, count, crashes = 0.0, 0, 0
    for pl in platoons:
        lv = pl.leader_speed[None]
        v0 = lv[:, 0]
        tr = follow(accel_fn, pl.leader_pos[None], lv, v0, params.g_min + params.T * v0, 0.0, params.dt)
        tg, n = following_time_gap(tr, lv, params)
        if n:
            num += tg * n
            count += n
        crashes += int(tr.collided.sum())
    return (num / count if count else float("nan")), count, crashes


@dataclass
class FreeGateLimits:
    settle_s: float = 25.0
    v_des_tol_mps: float = 0.3
    n_episodes: int = 200
    idm_score_frac: float = 0.9
    """Check ``scores_near_idm``: the score at least this share of the IDM's free-road term's on the same episodes
    (a policy can settle in time after a start that earns a tenth of the reward); 0 turns the check off."""


def settle_time_s(params: RewardParams) -> float:
    """When a free driver must be settled at its v_des: 10 s plus 1.2 times the climb from rest at a_max, at most
    45 s of the 50 s episode."""
    return min(45.0, 10.0 + 1.2 * float(params.v_des) / float(params.a_max))


def free_driver_limits(params: RewardParams, base: FreeGateLimits = FreeGateLimits()) -> FreeGateLimits:
    """The free gate's limits for a driver: its settling time no shorter than ``settle_time_s`` (Table 3's driver
    keeps 25 s; one with v_des 26.3 m/s and a_max 1.04 m/s^2, which needs 25.3 s from rest at a_max, gets 40.4 s)."""
    return replace(base, settle_s=max(base.settle_s, settle_time_s(params)))


def evaluate_free_gate(
    accel_fn, params: RewardParams, limits: FreeGateLimits = FreeGateLimits(), seed: int = 12345
) -> GateResult:
    """Free driving from speeds in [0, 1.2 v_des] and accelerations in [a_min, a_max]: within ``v_des_tol``
    of v_des after ``settle_s``, and (``idm_score_frac`` > 0) a score of at least that share of the IDM's.

    ``accel_fn(speed, accel) -> accel``. The score is the mean accumulated free reward
    of episodes started as in training; ``idm_score`` the same of the IDM's free-road term with the driver's
    parameters (v_des, a_max), cut to [a_min, a_max].
    """

    ret, err, peak_jerk = _free_episodes(accel_fn, params, limits, seed)
    figures = {
        "score": float(ret.mean()),
        "settled_speed_err": float(err.max()),
        "peak_jerk": float(peak_jerk.max()),
    }
    checks = {"settles_at_v_des": figures["settled_speed_err"] <= limits.v_des_tol_mps}
    if limits.idm_score_frac > 0:
        try:
            figures["idm_score"] = _idm_free_score(params, limits.n_episodes, seed)
        except TypeError:  # array-valued parameters: not hashable, computed without the cache
            figures["idm_score"] = _idm_free_score.__wrapped__(params, limits.n_episodes, seed)
        checks["scores_near_idm"] = figures["score"] >= limits.idm_score_frac * figures["idm_score"]
    return GateResult(all(checks.values()), checks, figures, asdict(limits))


@functools.lru_cache(maxsize=64)
def _idm_free_score(params: RewardParams, n_episodes: int, seed: int) -> float:
    """The free gate's score of the IDM free-road term with the driver's parameters, cut to [a_min, a_max]: the
    reference of ``scores_near_idm``, the same at every evaluation of a training, so computed once per driver."""
    idm = idm_follower(idm_like(params), params.a_min)
    ret = _free_episodes(lambda v, a: idm(v, a, v, np.inf), params, FreeGateLimits(n_episodes=n_episodes), seed)[0]
    return float(ret.mean())


def _free_episodes(accel_fn, params: RewardParams, limits: FreeGateLimits, seed: int):
    """The free gate's episodes driven by ``accel_fn``: each random start's return, and over every start the
    speed error after ``settle_s`` and the peak jerk, arrays."""
    rng = np.random.default_rng(seed)
    n = limits.n_episodes
    v = np.concatenate([np.linspace(0.0, 1.2 * params.v_des, 13), rng.uniform(0.0, params.v_des, n)])
    # the 13 grid starts from rest-acceleration; the random ones inherit any acceleration, as in the
    # arbitrated model, where the car-following policy may just have braked hard
    a = np.concatenate([np.zeros(13), rng.uniform(params.a_min, params.a_max, n)])
    x = np.zeros_like(v)
    steps = EnvConfig().episode_steps
    ret = np.zeros_like(v)
    err = np.zeros_like(v)
    peak_jerk = np.zeros_like(v)
    for k in range(steps):
        cmd = accel_fn(v, a)
        prev = a
        x, v, a = ballistic_step(x, v, cmd, params.dt)
        ret += free_reward(v, a, prev, params)
        peak_jerk = np.maximum(peak_jerk, np.abs(a - prev) / params.dt)
        if (k + 1) * params.dt >= limits.settle_s:
            err = np.maximum(err, np.abs(v - params.v_des))
    return ret[13:], err, peak_jerk


def full_gate(model, data_dir=None, limits: GateLimits | None = None) -> GateResult:
    """The whole gate on an arbitrated model: the synthetic part plus the time gap behind measured
    NGSIM lead cars (within 20 % of T), where the data is present (else reported as skipped); ``limits`` default to
    the gate's scaled to the model's driver (``driver_limits``), as training and ``pack`` judge it."""

    limits = driver_limits(model.params) if limits is None else limits
    g = evaluate_gate(model.acceleration, model.params, limits, check_free=True)
    root = default_data_dir() if data_dir is None else data_dir
    platoons, _ = measured_leaders(root)
    ngsim = [p for p in platoons if p.meta.get("format") == "ngsim"]
    if ngsim:
        tg, n, crashes = measured_time_gap(model.acceleration, ngsim, model.params)
        g.figures["ngsim_time_gap_s"] = tg
        g.figures["ngsim_leaders"] = float(len(ngsim))
        g.figures["ngsim_collisions"] = float(crashes)
        g.checks["ngsim_time_gap"] = time_gap_within(tg, model.params.T, limits.time_gap_rel_tol)
        g.checks["ngsim_no_collision"] = crashes == 0
    else:
        g.limits["skipped"] = f"no NGSIM chains under {root}: measured-leader time gap not checked"
    g.passed = all(g.checks.values())
    return g
