"""Training the paper's section 5.5 RL agent whose reward carries the IDM's calibrated parameters (the training
side of ``python -m sumo_rlcf.crossval``)."""

from __future__ import annotations

import time
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

from sumo_rlcf import load_model
from sumo_rlcf.core.data import load_any
from sumo_rlcf.eval.calibration import calibrate_idm, check_fit_data
from sumo_rlcf.eval.crossval import calibrated_values, compare_and_write
from sumo_rlcf.model.policy import limit_blas_threads
from sumo_rlcf.model.registry import load_free_policy
from sumo_rlcf.training.config import TRAINING_DIR, TrainConfig, config_from_dict, follow_gamma
from sumo_rlcf.training.gates import run_training
from sumo_rlcf.training.pack import pack
from sumo_rlcf.util.outputs import Legacy, OutputDir

FAST_TRAINER = {"free": "benchmark_free.toml", "follow": "benchmark_follow.toml"}
"""``--fast``: the configs in ``training/`` whose trainer settings (``FAST_KEYS``) replace the default configs'."""


FAST_KEYS = ("n_envs", "updates_per_step", "population", "exploit_every", "total_steps", "eval_every")
"""With these, ``--fast`` also stops each training one evaluation after its gate first passed, as the benchmark does."""


FAST_ALGO_KEYS = ("batch_size", "batched_critics", "fused_adam", "critic_hidden", "gamma", "critic_layer_norm", "actor_lr",
                  "critic_lr", "exploration", "gauss_sigma")


FAST_ENV_KEYS = ("rest_start_frac",)


def fast_trainer_settings(kind: str) -> dict:
    """The trainer settings ``--fast`` takes for a ``kind`` policy, read from its config in ``FAST_TRAINER`` (the keys
    above that it sets)."""
    src = tomllib.loads((TRAINING_DIR / FAST_TRAINER[kind]).read_text())
    return {**{k: src[k] for k in FAST_KEYS if k in src},
            "algo": {k: src["algo"][k] for k in FAST_ALGO_KEYS if k in src.get("algo", {})},
            "env": {k: src["env"][k] for k in FAST_ENV_KEYS if k in src.get("env", {})}}


def training_configs(cal_params, leader_speed: np.ndarray, steps_follow: int | None, steps_free: int | None, free_path: Path,
                     seed: int | None = None, fast: bool = False, smooth_frac: float | None = None):
    """The shipped default free/follow configs with the calibrated reward parameters and a data-covering OU leader
    (``fast``: with ``FAST_TRAINER``'s settings; ``smooth_frac``: that share of the leaders lagged)."""

    reward = calibrated_values(cal_params)
    moving = leader_speed[leader_speed > 1.0]
    leader = {"mu": float(moving.mean() if moving.size else leader_speed.mean()), "v_max": float(1.1 * leader_speed.max())}
    if smooth_frac is not None:
        leader["smooth_frac"] = float(smooth_frac)
    cfgs = {}
    for kind, steps in (("free", steps_free), ("follow", steps_follow)):
        data = tomllib.loads((TRAINING_DIR / f"default_{kind}.toml").read_text())
        if fast:
            over = fast_trainer_settings(kind)
            data.update({k: over[k] for k in FAST_KEYS if k in over})
            data["algo"] = {**data.get("algo", {}), **over["algo"]}
            data["env"] = {**data.get("env", {}), **over["env"]}
            data["stop_after_pass"] = 1
        data["reward"] = {**data.get("reward", {}), **reward}
        data["reward"]["T_lim"] = max(15.0, 2.0 * reward["T"])
        data["leader"] = {**data.get("leader", {}), **leader}
        if steps:
            data["total_steps"] = int(steps)
            data["eval_every"] = min(int(data.get("eval_every", 10_000)), max(int(steps) // 2, 1000))
            data["learning_starts"] = min(int(data.get("learning_starts", 5000)), max(int(steps) // 4, 500))
        if kind == "follow":
            data["free_policy"] = str(free_path)
            algo = data.setdefault("algo", {})
            algo["gamma"] = follow_gamma(algo.get("gamma", TrainConfig().algo.gamma), cal_params)
        if seed is not None:
            data["seed"] = int(seed)
        cfgs[kind] = config_from_dict(data, f"crossval {kind} config")
    return cfgs


def train_calibrated(cal_params, leader_speed, out: Path, steps_follow=None, steps_free=None, progress=print,
                     free_policy: Path | None = None, seed: int | None = None, fast: bool = False,
                     smooth_frac: float | None = None) -> Path:
    """Train free and follow policies with the calibrated parameters and pack them into ``out/rl_calibrated.safetensors``.

    ``free_policy``: reuse a free policy already trained with these parameters instead of training one."""

    free_dir, follow_dir = out / "train" / "free", out / "train" / "follow"
    free_file = Path(free_policy) if free_policy else free_dir / "policy.safetensors"
    if free_policy:
        # the model needs free and follow to agree exactly on v_des and a_max: take the free policy's values,
        # which must match this calibration (a rerun of the calibration can differ in the last digits)


        fp = load_free_policy(free_file).params
        for k in ("v_des", "a_max"):
            if abs(getattr(fp, k) - getattr(cal_params, k)) > 0.01 * getattr(cal_params, k):
                raise ValueError(f"free policy {free_file} has {k}={getattr(fp, k)}, the calibration {getattr(cal_params, k)}")
        cal_params = replace(cal_params, v_des=fp.v_des, a_max=fp.a_max)
    cfgs = training_configs(cal_params, leader_speed, steps_follow, steps_free, free_file, seed, fast, smooth_frac)
    jobs = [("follow", follow_dir)] if free_policy else [("free", free_dir), ("follow", follow_dir)]
    training = {}
    for kind, d in jobs:
        progress(f"training the {kind} policy ({cfgs[kind].total_steps} steps) into {d}")
        res = run_training(cfgs[kind], d, progress=False)
        training[kind] = res.times()
        progress(f"{kind} policy: {res.steps} steps in {res.wall_s:.1f} s, gate first passed "
                 + ("never" if res.first_pass_step is None else f"at {res.first_pass_step} steps, {res.first_pass_wall_s:.1f} s"))
    path = out / "rl_calibrated.safetensors"
    _, gate = pack(free_file, follow_dir / "policy.safetensors", "rl_calibrated", path)
    progress(gate.summary())
    return path, training


def run_crossval(data: Path, out: Path, policy: str | None = None, steps_follow: int | None = None,
                 steps_free: int | None = None, n_starts: int = 3, progress=print, free_policy: Path | None = None,
                 seed: int | None = None, fast: bool = False, smooth_frac: float | None = None) -> dict:
    out = Path(out)
    folder = OutputDir(out, COMMAND, LEGACY)
    limit_blas_threads(1)
    t0 = time.time()
    pl = load_any(data)
    check_fit_data(pl, data)
    model = load_model(policy) if policy is not None else None  # a wrong name fails before the calibration
    progress(f"calibrating IDM to {pl.name} ({pl.time.size} steps)")
    cal = calibrate_idm(pl, n_starts=n_starts, progress=progress)
    progress(f"calibrated: {cal.params.to_dict()} SSE(ln g) {cal.sse_ln_gap:.2f}")
    extra = {}
    with folder.writing() as tmp:
        if policy is None:
            trained, extra["training"] = train_calibrated(cal.params, pl.leader_speed, tmp, steps_follow, steps_free,
                                                          progress, free_policy, seed, fast, smooth_frac)
            model = load_model(trained)
            policy = str(out / trained.relative_to(tmp))  # where it will be
        return compare_and_write(model, policy, cal, pl, data, tmp, t0, progress, extra)


COMMAND = "crossval"


LEGACY = Legacy("crossval.json", ("crossval.json", "fig_5_5_crossval.png", "rl_calibrated.safetensors", "train",
                                  "train/*"))
"""An output folder from before the marker: ``crossval.json`` and nothing but what crossval writes."""


SEED_MAX = 2**32 - 1
"""The training seeds are numpy seeds."""
