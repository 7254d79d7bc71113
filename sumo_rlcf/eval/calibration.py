"""IDM calibration to a measured follower: minimise SSE(ln g) (paper section 5.5, Table 4).

The simulated IDM follower starts at the measured follower's speed and gap
and drives behind the measured leader (positions integrated from its speed);
the objective is ``sum_t (ln g_sim(t) - ln g_data(t))^2`` over every step.
Optimisation (``minimise_sse_ln_gap``, shared with the RL model's calibration in
``sumo_rlcf.calibrate``): a global differential evolution over the bounded box,
then bounded L-BFGS-B from its best point and from the best of a batch of random
points. Every generation, objective and finite-difference gradient is one batched
simulation (one parameter set per row), so an IDM calibration of a 25-minute lap
takes about a minute.
"""

from __future__ import annotations

import multiprocessing
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import differential_evolution, minimize

from sumo_rlcf.core.dynamics import DT_S
from sumo_rlcf.core.idm import IDMParams
from sumo_rlcf.core.rollout import follow
from sumo_rlcf.eval.experiments import idm_follower
from sumo_rlcf.util.workers import worker_signals

PARAM_NAMES = ("T", "g_min", "a_max", "b_comf", "v_des")
DEFAULT_BOUNDS = {"T": (0.3, 3.0), "g_min": (0.5, 10.0), "a_max": (0.3, 5.0), "b_comf": (0.3, 5.0), "v_des": (5.0, 45.0)}
"""Search box, s, m, m/s^2, m/s^2, m/s."""
DE_GENERATIONS = 60
"""Generations of the differential evolution before the L-BFGS-B polish (0: L-BFGS-B multi-start only)."""
DE_POPSIZE = 13
"""scipy's ``popsize``: 13 x 5 parameters = 65 members, one batched simulation per generation."""
DE_RUNS = 1
"""Differential evolutions per calibration (seeds ``seed, seed + 1, ...``, in parallel processes where ``jobs`` > 1);
the L-BFGS-B polish starts from the best of them. One for the IDM, whose smooth objective ends at the same point
from every start; ``eval.calibrate.STYLED_DE_RUNS`` for a neural policy, whose rugged objective makes the end point of
one evolution depend on its path."""
MIN_GAP_FOR_LOG_M = 0.1
"""Simulated gaps are floored here inside the logarithm, so a collision costs a large but finite error, m."""


@dataclass
class _BatchParams:
    """IDM parameters as arrays (one set per row), duck-typed for ``idm_acceleration``."""

    T: np.ndarray
    g_min: np.ndarray
    a_max: np.ndarray
    b_comf: np.ndarray
    v_des: np.ndarray
    delta: float = 4.0


def simulate_idm(x: np.ndarray, leader_pos: np.ndarray, leader_speed: np.ndarray, speed0: float, gap0: float, dt_s: float = DT_S):
    """IDM followers for parameter rows ``x`` (n, 5) in ``PARAM_NAMES`` order behind one leader."""

    x = np.atleast_2d(x)
    bp = _BatchParams(*(x[:, i] for i in range(len(PARAM_NAMES))))
    n = x.shape[0]
    return follow(idm_follower(bp), np.tile(leader_pos, (n, 1)), np.tile(leader_speed, (n, 1)),
                  np.full(n, speed0), np.full(n, gap0), 0.0, dt_s)


def sse_ln_gap(sim_gap: np.ndarray, data_gap: np.ndarray) -> np.ndarray:
    """``sum_t (ln g_sim - ln g_data)^2`` per row; simulated gaps floored at ``MIN_GAP_FOR_LOG_M``."""
    return np.sum((np.log(np.maximum(sim_gap, MIN_GAP_FOR_LOG_M)) - np.log(data_gap)) ** 2, axis=-1)


@dataclass
class Calibration:
    params: IDMParams
    sse_ln_gap: float
    starts: list[dict] = field(default_factory=list)
    """Per start: initial point, result, SSE, iterations."""
    n_steps: int = 0

    def to_dict(self) -> dict:
        return {"params": self.params.to_dict(), "sse_ln_gap": self.sse_ln_gap, "starts": self.starts, "n_steps": self.n_steps}


def calibrate_idm(
    platoon,
    n_starts: int = 3,
    n_screen: int = 48,
    maxiter: int = 40,
    seed: int = 0,
    bounds: dict[str, tuple[float, float]] = DEFAULT_BOUNDS,
    progress=None,
    generations: int | None = None,
    de_runs: int = DE_RUNS,
    jobs: int = 1,
) -> Calibration:
    """Calibrate IDM (T, g_min, a_max, b_comf, v_des) to the first follower of ``platoon`` (a ``core.data.Platoon``)
    with ``minimise_sse_ln_gap``."""
    data_gap = measured_gap(platoon)
    lx, lv = platoon.leader_pos, platoon.leader_speed
    v0, g0 = float(platoon.speed[1, 0]), float(data_gap[0])

    def simulate_rows(x: np.ndarray) -> np.ndarray:
        return simulate_idm(x, lx, lv, v0, g0, platoon.dt).gap

    best, sse, results = minimise_sse_ln_gap(simulate_rows, data_gap, PARAM_NAMES, bounds, n_starts, n_screen, maxiter, seed, progress,
                                             generations, de_runs, jobs)
    return Calibration(IDMParams(**best), sse, results, int(data_gap.size))


_DE_JOB = None
"""``(objective_rows, n_params, generations, progress)`` of the running ``minimise_sse_ln_gap``, read by
``_de_run`` (in forked workers too: a closure need not be pickled)."""


def _de_run(seed: int) -> tuple[np.ndarray, float, int, int]:
    """One differential evolution of ``_DE_JOB`` on the unit box: ``(best u, its SSE, generations, evaluations)``."""
    objective_rows, n, generations, progress = _DE_JOB

    def report(intermediate_result) -> None:
        gen = intermediate_result.nit
        if progress and (gen % 10 == 0 or gen == generations):
            progress(f"differential evolution (seed {seed}): generation {gen}/{generations}, best SSE(ln g) "
                     f"{intermediate_result.fun:.2f}")

    de = differential_evolution(lambda u: objective_rows(np.asarray(u).T), [(0.0, 1.0)] * n, maxiter=generations,
                                popsize=DE_POPSIZE, tol=1e-8, seed=seed, polish=False, vectorized=True,
                                updating="deferred", callback=report)
    return np.asarray(de.x), float(de.fun), int(de.nit), int(de.nfev)


MIN_FIT_S = 10.0
"""The shortest measured follower a calibration fits, s: five parameters, and an IDM's answer to its leader's
speed changes plays out over seconds (T 0.3-3 s, b_comf and a_max over several more), so a few rows fit anything
(a 2-row file reaches SSE 0 with any parameters)."""


def check_fit_data(platoon, source) -> None:
    """Refuse data a calibration cannot use, before any fitting (``ValueError`` naming ``source``): no measured
    follower with a positive gap at every step, a time step other than the models' 0.1 s (``DT_S``: the RL
    policies were trained at it, and calibrations are compared across models on the same steps), or fewer than
    ``MIN_FIT_S`` seconds."""
    measured_gap(platoon)
    dt = platoon.dt
    if abs(dt - DT_S) > 1e-6:
        raise ValueError(f"{source}: time step {dt:g} s, but the models step {DT_S:g} s: resample the data to "
                         f"{DT_S:g} s steps")
    need = int(round(MIN_FIT_S / DT_S)) + 1
    if platoon.time.size < need:
        raise ValueError(f"{source}: {platoon.time.size} rows ({(platoon.time.size - 1) * dt:.1f} s); a calibration "
                         f"needs at least {MIN_FIT_S:g} s of the measured follower ({need} rows)")


def measured_gap(platoon) -> np.ndarray:
    """The measured first follower's gap, m; raises ``ValueError`` when it cannot be calibrated to."""
    if platoon.speed.shape[0] < 2 or not np.all(np.isfinite(platoon.gap[0])):
        raise ValueError(f"{platoon.name}: calibration needs a measured first follower with a gap at every step")
    data_gap = platoon.gap[0]
    if (data_gap <= 0).any():
        raise ValueError(f"{platoon.name}: measured gap is not positive everywhere (min {data_gap.min():.2f} m)")
    return data_gap


def minimise_sse_ln_gap(
    simulate_rows,
    data_gap: np.ndarray,
    names: tuple[str, ...],
    bounds: dict[str, tuple[float, float]],
    n_starts: int = 3,
    n_screen: int = 48,
    maxiter: int = 40,
    seed: int = 0,
    progress=None,
    generations: int | None = None,
    de_runs: int = DE_RUNS,
    jobs: int = 1,
) -> tuple[dict[str, float], float, list[dict]]:
    """Minimise SSE(ln g) over the parameters ``names`` inside ``bounds`` for any car-following model.

    ``simulate_rows(x)`` drives one follower per parameter row of ``x`` (n, len(names)) behind the
    measured leader and returns the simulated gaps (n, T+1).

    1. ``de_runs`` differential evolutions of scipy (seeds ``seed``, ``seed + 1``, ...; up to ``jobs`` at once
       in forked processes), ``generations`` each (None: ``DE_GENERATIONS``) over the box (``DE_POPSIZE``,
       Latin-hypercube start, one batched simulation per generation); skipped when ``generations`` is 0.
    2. Bounded L-BFGS-B (forward differences, one batched simulation per gradient), ``n_starts`` runs: the
       first from the best evolution's best, the others from the best of ``n_screen`` random points (all from
       the screen when the evolution is skipped).

    The evolution matters for a neural policy: its SSE is rugged at the scale of the finite-difference step,
    so L-BFGS-B stops on a nearby ripple (the shipped styled model on the OpenACC follower: 439.74 from the
    best screened start, 416.32 from the best of its three evolutions). Returns ``(best parameters, its SSE(ln g), records)``:
    one record per evolution (``"from": "differential evolution"``, with its ``"seed"``) and one per L-BFGS-B start.
    """
    lo = np.array([bounds[k][0] for k in names])
    hi = np.array([bounds[k][1] for k in names])

    def objective_rows(u: np.ndarray) -> np.ndarray:
        return sse_ln_gap(simulate_rows(lo + np.atleast_2d(u) * (hi - lo)), data_gap)

    h = 1e-4

    def fun_and_grad(u: np.ndarray) -> tuple[float, np.ndarray]:
        # forward differences, stepping inwards at the upper bound; one batched simulation
        steps = np.where(u + h <= 1.0, h, -h)
        rows = np.vstack([u, u + np.diag(steps)])
        f = objective_rows(rows)
        return float(f[0]), (f[1:] - f[0]) / steps

    def to_params(u: np.ndarray) -> dict[str, float]:
        return dict(zip(names, (lo + np.asarray(u) * (hi - lo)).round(4).tolist()))

    generations = DE_GENERATIONS if generations is None else int(generations)
    if int(de_runs) < 1:
        raise ValueError(f"the calibration needs at least one differential evolution run, got {de_runs}")
    results, starts = [], []
    if generations > 0:
        seeds = [seed + i for i in range(int(de_runs))]
        global _DE_JOB
        _DE_JOB = (objective_rows, len(names), generations, progress)
        try:
            if jobs > 1 and len(seeds) > 1 and "fork" in multiprocessing.get_all_start_methods():
                with multiprocessing.get_context("fork").Pool(min(int(jobs), len(seeds)), worker_signals) as pool:
                    runs = pool.map(_de_run, seeds)
            else:
                runs = [_de_run(sd) for sd in seeds]
        finally:
            _DE_JOB = None
        for sd, (x, fun, nit, nfev) in zip(seeds, runs):
            results.append({"from": "differential evolution", "seed": sd, "params": to_params(x), "sse_ln_gap": fun,
                            "generations": nit, "evaluations": nfev})
        best_de = min(range(len(runs)), key=lambda i: runs[i][1])
        starts.append((f"differential evolution (seed {seeds[best_de]})", runs[best_de][0]))
    rng = np.random.default_rng(seed)
    screen = rng.uniform(0.0, 1.0, (n_screen, len(names)))
    f_screen = objective_rows(screen)
    starts += [(f"best {j + 1} of {n_screen} random points", u) for j, u in enumerate(screen[np.argsort(f_screen)])]
    starts = starts[:n_starts]
    for i, (origin, u0) in enumerate(starts):
        res = minimize(fun_and_grad, u0, jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * len(names),
                       options={"maxiter": maxiter})
        results.append({"from": origin, "start": to_params(u0), "params": to_params(res.x), "sse_ln_gap": float(res.fun),
                        "iterations": int(res.nit)})
        if progress:
            progress(f"calibration start {i + 1}/{len(starts)} ({origin}): SSE(ln g) {res.fun:.2f} after {res.nit} iterations")
    best = min(results, key=lambda r: r["sse_ln_gap"])
    # the rounded parameters are what is reported and used: score them exactly
    sse = float(objective_rows((np.array([best["params"][k] for k in names]) - lo) / (hi - lo))[0])
    return best["params"], sse, results
