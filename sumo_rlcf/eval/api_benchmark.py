"""The model API's speed: decisions per second and peak memory of ``acceleration`` at 100 to 10^6 vehicles,
against the previous implementation (``reference_acceleration``), on one and on the default BLAS threads."""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from sumo_rlcf.core.observation import action_to_accel, follow_observation, free_observation
from sumo_rlcf.core.safety import emergency_brake
from sumo_rlcf.model.policy import _check_inputs
from sumo_rlcf.model.registry import load_model
from sumo_rlcf.model.styled import StyledModel

DEFAULT_SIZES = (100, 1000, 10_000, 100_000, 1_000_000)
NO_LEADER_SHARE = 0.2
IDLE_THREADS_S = 0.3
"""Pause after a timing with the default BLAS threads: OpenBLAS's threads spin for about 0.1 s after a product
before they sleep, and would take a core from the next timing."""


def _reference_action(policy, obs: np.ndarray) -> np.ndarray:
    h = np.asarray(obs, dtype=np.float64)
    for w, b in policy.weights[:-1]:
        h = np.maximum(h @ w.T + b, 0.0)
    w, b = policy.weights[-1]
    return np.tanh(h @ w.T + b)[:, 0]


def _reference_drive(policy, speed, accel, leader_speed=None, gap=None, params=None) -> np.ndarray:
    p = policy.params if params is None else params
    if policy.kind == "free":
        obs = free_observation(speed, accel, p)
    else:
        obs = follow_observation(speed, accel, leader_speed, gap, p, policy.style.speed_scale or None)
    if policy.style:
        n = obs.shape[:1]
        v_in = np.broadcast_to(np.asarray(speed, dtype=float), n)
        g_in = None if gap is None else np.broadcast_to(np.asarray(gap, dtype=float), n)
        obs = np.concatenate([obs, policy.style.inputs(p, v_in, g_in)], axis=1)
    return action_to_accel(_reference_action(policy, obs), p)


def reference_acceleration(model, speed, accel, leader_speed, gap, **style) -> np.ndarray:
    """``model.acceleration(speed, accel, leader_speed, gap, **style)`` as computed before the chunked inference:
    the same input checks, then whole-batch float64 products on the transposed weights, a new array for every bias
    and ReLU, the emergency brake evaluated on every row."""

    v, a, vl, g = _check_inputs(speed, accel, leader_speed, gap)
    if isinstance(model, StyledModel):
        params = model.style_params(v.shape[0], **style)
        acc = _reference_drive(model.follow, v, a, vl, g, model.policy_inputs(params))
        a_free = _reference_drive(model.free, v, a, params=params)
        acc = np.where(g >= params.g_max, a_free, np.minimum(acc, a_free))
    else:
        free, follow = model.free, model.follow
        a_free = action_to_accel(_reference_action(free, free_observation(v, a, free.params)), free.params)
        obs = follow_observation(v, a, vl, g, follow.params)
        a_follow = action_to_accel(_reference_action(follow, obs), follow.params)
        acc = np.minimum(a_free, a_follow)
    if model.emergency_brake:
        acc = np.minimum(acc, emergency_brake(g, v, vl, model.params.a_min))
    return acc


STATES = ("traffic", "uniform")


def random_inputs(model, n: int, seed: int = 0, states: str = "traffic") -> tuple[tuple[np.ndarray, ...], dict]:
    """``(speed, accel, leader_speed, gap)`` of ``n`` vehicles, a fifth without a leader (gap inf, leader speed NaN),
    and for a style-conditioned model a style per vehicle, uniform over its trained ranges (else ``{}``).

    Speeds 0-30 m/s, accelerations -3 to 2 m/s^2; ``states``: ``traffic``, vehicles following at time gaps of
    0.5-3 s (gap 2 m + v * gap), leaders within about 2 m/s of their followers' speed (a few need the emergency
    brake); ``uniform``, gaps 1-200 m and leader speeds 0-30 m/s drawn independently (about 5 % brake)."""

    if states not in STATES:
        raise ValueError(f"states {states!r} is not one of {STATES}")
    rng = np.random.default_rng(seed)
    v = rng.uniform(0.0, 30.0, n)
    a = rng.uniform(-3.0, 2.0, n)
    if states == "traffic":
        g = 2.0 + v * rng.uniform(0.5, 3.0, n)
        vl = np.maximum(v + rng.normal(0.0, 2.0, n), 0.0)
    else:
        g = rng.uniform(1.0, 200.0, n)
        vl = rng.uniform(0.0, 30.0, n)
    alone = rng.random(n) < NO_LEADER_SHARE
    g[alone], vl[alone] = np.inf, np.nan
    style = {}
    if isinstance(model, StyledModel):
        style = {k: rng.uniform(*model.style.bounds(k), n) for k in model.style.names}
    return (v, a, vl, g), style


def _rates(fns: dict, n: int, repeats: int) -> dict[str, float]:
    """Decisions per second of each ``fn()`` on ``n`` vehicles: the fastest of ``repeats`` timings, each of enough
    calls to take about 20 ms, taken in turns (so a busy spell of the machine meets all alike). ``fns``: ``{label:
    fn}``; each is timed under ``threadpool_limits(1)`` (``LABEL_1_thread_per_s``; ``LABEL_1_thread_cpu_per_s`` by
    the process's CPU time, which time spent waiting for a core shared with other work does not count) and with
    the default threads (``LABEL_default_threads_per_s``), then a pause of ``IDLE_THREADS_S``."""
    calls = max(1, int(2e4 // n))
    best: dict[str, float] = {}
    for _ in range(repeats):
        for label, fn in fns.items():
            for one in (True, False):
                with threadpool_limits(1 if one else None, user_api="blas"):
                    c0, t0 = time.process_time(), time.perf_counter()
                    for _ in range(calls):
                        fn()
                    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                times = {f"{label}_1_thread_per_s": wall, f"{label}_1_thread_cpu_per_s": cpu} if one else \
                    {f"{label}_default_threads_per_s": wall}
                if not one:
                    time.sleep(IDLE_THREADS_S)
                for k, t in times.items():
                    best[k] = min(best.get(k, np.inf), max(t, 1e-9) / calls)
    return {k: n / t for k, t in best.items()}


def _peak_ratio(fn, inputs_bytes: int) -> float:
    """Peak memory allocated during ``fn()``, as a multiple of ``inputs_bytes``."""
    tracemalloc.start()
    try:
        fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / inputs_bytes


def benchmark_model(name: str, sizes=DEFAULT_SIZES, repeats: int = 5, reference: bool = True,
                    states: str = "traffic") -> dict:
    """Figures of one model (see the module docstring)."""

    model = load_model(name)
    blas = [f"{i['internal_api']} {i['version']}, {i['num_threads']} threads"
            for i in threadpool_info() if i["user_api"] == "blas"]
    out: dict = {"model": name, "states": states, "blas": blas, "repeats": repeats, "sizes": []}
    for n in sizes:
        (v, a, vl, g), style = random_inputs(model, n, seed=n, states=states)
        api = lambda: model.acceleration(v, a, vl, g, **style)  # noqa: E731
        ref = lambda: reference_acceleration(model, v, a, vl, g, **style)  # noqa: E731
        got, want = api(), reference_acceleration(model, v, a, vl, g, **style)
        row = {"n": n, "max_abs_diff": float(np.max(np.abs(got - want))), "differing": int(np.sum(got != want))}
        row.update(_rates({"api": api, "reference": ref} if reference else {"api": api}, n, repeats))
        out["sizes"].append(row)
    n = max(sizes)
    (v, a, vl, g), style = random_inputs(model, n, seed=n, states=states)
    nbytes = sum(x.nbytes for x in (v, a, vl, g, *style.values()))
    out["memory"] = {"n": n, "inputs_mb": nbytes / 1e6,
                     "api_peak_ratio": _peak_ratio(lambda: model.acceleration(v, a, vl, g, **style), nbytes)}
    if reference:
        ref = lambda: reference_acceleration(model, v, a, vl, g, **style)  # noqa: E731
        out["memory"]["reference_peak_ratio"] = _peak_ratio(ref, nbytes)
    return out


def report(res: dict) -> str:
    """The figures of ``benchmark_model`` as a table, M decisions/s."""
    labels = ["api"] + (["reference"] if "reference_1_thread_per_s" in res["sizes"][0] else [])
    head = {"api": "API", "reference": "before (reference)"}
    lines = [f"{res['model']}, {res['states']} states: M decisions/s, the fastest of {res['repeats']} timings "
             f"({'; '.join(res['blas']) or 'no BLAS found'}); 1 thread, default threads, 1 thread by CPU time",
             f"{'':>8}" + "".join(f"   {head[k]:<26}" for k in labels) + "   max |diff|   differing",
             f"{'n':>8}" + "   1 thread  default  1 thr CPU" * len(labels) + "        m/s^2"]
    for r in res["sizes"]:
        line = f"{r['n']:>8}"
        for k in labels:
            line += "".join(f"{r[f'{k}_{c}_per_s'] / 1e6:{w}.2f}" for c, w in (("1_thread", 11), ("default_threads", 9),
                                                                                ("1_thread_cpu", 11)))
        lines.append(line + f" {r['max_abs_diff']:12.1e} {r['differing']:11d}")
    m = res["memory"]
    mem = (f"peak memory of one call at n = {m['n']} ({m['inputs_mb']:.0f} MB of inputs): "
           f"{m['api_peak_ratio']:.2f}x the inputs")
    if "reference_peak_ratio" in m:
        mem += f" (before: {m['reference_peak_ratio']:.1f}x)"
    lines.append(mem)
    return "\n".join(lines)


