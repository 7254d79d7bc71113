"""``python -m sumo_rlcf.crossval --data FILE.csv [--out DIR]``: the paper's section 5.5 (Tables 4 and 5).

1. Calibrate the IDM (T, g_min, a_max, b_comf, v_des) to the measured first follower by minimising SSE(ln g)
   (``sumo_rlcf.calibration``).
2. Train an RL agent (free and car-following policies, the core trainer) whose reward uses the same five
   parameters; the other reward parameters keep the paper's Table 3 values. The training leaders must cover
   the data's speed range, which the paper's OU clip of 16.6 m/s does not (the AstaZero leaders drive up to
   28 m/s): the OU mean ``mu`` is set to the data leader's mean speed while moving and the upper clip
   ``v_max`` to 1.1 times its maximum speed (theta and sigma as in the paper). Or pass ``--policy`` to
   evaluate an already trained calibrated model, or a style-conditioned one (``styled``: trained with a range
   of reward parameters), which then drives with the calibrated parameters as its style, without training;
   a calibrated value outside its trained range is an error.
3. Drive both followers behind the measured leader from the measured follower's initial speed and gap and
   report both objective functions for both models: SSE(ln g) against the measured gap and the
   accumulated reward (eq. rt2 summed over steps) with the calibrated parameters.

Writes ``crossval.json`` (keys ``idm_params``, ``sse_ln_gap``, ``accumulated_reward``, each objective as
``{rl, idm}``; ``sse_ln_gap_reward_optimum``: SSE(ln g) of the reward's optimum gap g_min + v T at the measured
follower's speed: how far the reward's own gap target lies from the measured gaps; ``sse_ln_gap_time_gap_band``:
the lowest SSE(ln g) of any follower whose time gap stays within 20 % of T above 5 m/s), ``fig_5_5_crossval.png``
and, when training, the runs under ``DIR/train``. Training takes
``--steps`` environment steps per policy (default: the shipped configs' 500k/300k, about 10-20 CPU minutes).
``--out`` and the data are checked before anything is fitted (``sumo_rlcf.outputs``,
``calibration.check_fit_data``: 0.1 s steps, at least 10 s of the follower); the folder is written all at
once, so an interrupted or failed run, training included, leaves nothing and an earlier output untouched.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from sumo_rlcf import cli
from sumo_rlcf.config import TRAINING_DIR
from sumo_rlcf.outputs import Legacy, OutputDir

COMMAND = "crossval"
LEGACY = Legacy("crossval.json", ("crossval.json", "fig_5_5_crossval.png", "rl_calibrated.safetensors", "train",
                                  "train/*"))  # fmt: skip
"""An output folder from before the marker: ``crossval.json`` and nothing but what crossval writes."""
SEED_MAX = 2**32 - 1
"""The training seeds are numpy seeds."""
CALIBRATED = ("T", "g_min", "a_max", "b_comf", "v_des")
"""The IDM parameters calibrated, also the RL reward's (the paper's Table 4)."""


def calibrated_values(cal_params) -> dict[str, float]:
    """The ``CALIBRATED`` fields of a calibration's parameters, as floats."""
    return {k: float(getattr(cal_params, k)) for k in CALIBRATED}

FAST_TRAINER = {"free": "styled_free.toml", "follow": "benchmark_follow.toml"}
"""``--fast``: the configs in ``training/`` whose trainer settings (``FAST_KEYS``) replace the default configs'."""
FAST_KEYS = ("n_envs", "updates_per_step")
FAST_ALGO_KEYS = ("batch_size", "batched_critics", "fused_adam")


def fast_trainer_settings(kind: str) -> dict:
    """The trainer settings ``--fast`` takes for a ``kind`` policy, read from its config in ``FAST_TRAINER``."""
    src = tomllib.loads((TRAINING_DIR / FAST_TRAINER[kind]).read_text())
    return {**{k: src[k] for k in FAST_KEYS}, "algo": {k: src["algo"][k] for k in FAST_ALGO_KEYS}}


def training_configs(cal_params, leader_speed: np.ndarray, steps_follow: int | None, steps_free: int | None, free_path: Path,
                     seed: int | None = None, fast: bool = False, smooth_frac: float | None = None):
    """The shipped default free/follow configs with the calibrated reward parameters and a data-covering OU leader
    (``fast``: with ``FAST_TRAINER``'s settings; ``smooth_frac``: that share of the leaders lagged)."""
    from sumo_rlcf.config import config_from_dict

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
            data.update({k: over[k] for k in FAST_KEYS})
            data["algo"] = {**data.get("algo", {}), **over["algo"]}
        data["reward"] = {**data.get("reward", {}), **reward}
        data["reward"]["T_lim"] = max(15.0, 2.0 * reward["T"])
        data["leader"] = {**data.get("leader", {}), **leader}
        if steps:
            data["total_steps"] = int(steps)
            data["eval_every"] = min(int(data.get("eval_every", 10_000)), max(int(steps) // 2, 1000))
            data["learning_starts"] = min(int(data.get("learning_starts", 5000)), max(int(steps) // 4, 500))
        if kind == "follow":
            data["free_policy"] = str(free_path)
        if seed is not None:
            data["seed"] = int(seed)
        cfgs[kind] = config_from_dict(data, f"crossval {kind} config")
    return cfgs


def train_calibrated(cal_params, leader_speed, out: Path, steps_follow=None, steps_free=None, progress=print,
                     free_policy: Path | None = None, seed: int | None = None, fast: bool = False,
                     smooth_frac: float | None = None) -> Path:  # fmt: skip
    """Train free and follow policies with the calibrated parameters and pack them into ``out/rl_calibrated.safetensors``.

    ``free_policy``: reuse a free policy already trained with these parameters instead of training one."""
    from sumo_rlcf.training import pack, run_training

    free_dir, follow_dir = out / "train" / "free", out / "train" / "follow"
    free_file = Path(free_policy) if free_policy else free_dir / "policy.safetensors"
    if free_policy:
        # the model needs free and follow to agree exactly on v_des and a_max: take the free policy's values,
        # which must match this calibration (a rerun of the calibration can differ in the last digits)
        from dataclasses import replace

        from sumo_rlcf.training import load_free_policy

        fp = load_free_policy(free_file).params
        for k in ("v_des", "a_max"):
            if abs(getattr(fp, k) - getattr(cal_params, k)) > 0.01 * getattr(cal_params, k):
                raise ValueError(f"free policy {free_file} has {k}={getattr(fp, k)}, the calibration {getattr(cal_params, k)}")
        cal_params = replace(cal_params, v_des=fp.v_des, a_max=fp.a_max)
    cfgs = training_configs(cal_params, leader_speed, steps_follow, steps_free, free_file, seed, fast, smooth_frac)
    jobs = [("follow", follow_dir)] if free_policy else [("free", free_dir), ("follow", follow_dir)]
    for kind, d in jobs:
        progress(f"training the {kind} policy ({cfgs[kind].total_steps} steps) into {d}")
        run_training(cfgs[kind], d, progress=False)
    path = out / "rl_calibrated.safetensors"
    _, gate = pack(free_file, follow_dir / "policy.safetensors", "rl_calibrated", path)
    progress(gate.summary())
    return path


def scoring_params(cal_params):
    """The reward both models are scored with: Table 3 with the calibrated parameters (``T_lim`` at least 2 T)."""
    from sumo_rlcf.reward import RewardParams

    cal_d = calibrated_values(cal_params)
    return RewardParams(**{**RewardParams().to_dict(), **cal_d, "T_lim": max(15.0, 2 * cal_d["T"])})


def reward_optimum_sse(reward_params, platoon) -> float:
    """SSE(ln g) of a follower that always keeps the gap its reward pays most for, g_opt = g_min + v T, at the
    measured follower's speed: how far the reward's own gap target lies from the measured gaps."""
    from sumo_rlcf.calibration import sse_ln_gap
    from sumo_rlcf.reward import gap_shape

    return float(sse_ln_gap(gap_shape(platoon.speed[1], reward_params)[0], platoon.gap[0]))


def time_gap_band_sse(reward_params, platoon, rel_tol: float | None = None) -> float:
    """The lowest SSE(ln g) any follower can score while its time gap (g - g_min) / v stays within ``rel_tol`` T
    of the reward's T at every step where the measured follower drives faster than the gate's
    ``FOLLOWING_MIN_SPEED_MPS`` (default tolerance: the gate's ``time_gap_rel_tol``, 20 %). SSE(ln g) is a sum over
    steps, so the minimum clips each measured gap into that step's band ``g_min + (1 -+ rel_tol) T v``; slower
    steps are free. Above the IDM's SSE: a driver keeping the time gap its reward asks for cannot fit better."""
    from sumo_rlcf.calibration import sse_ln_gap
    from sumo_rlcf.gate import FOLLOWING_MIN_SPEED_MPS, GateLimits

    tol = GateLimits().time_gap_rel_tol if rel_tol is None else float(rel_tol)
    v, g = platoon.speed[1], platoon.gap[0]
    p = reward_params
    band = np.clip(g, p.g_min + (1.0 - tol) * p.T * v, p.g_min + (1.0 + tol) * p.T * v)
    return float(sse_ln_gap(np.where(v > FOLLOWING_MIN_SPEED_MPS, band, g), g))


def calibrated_driver(model, cal_params):
    """``(accel_fn, reward parameters, styled)`` of the RL follower with the calibrated parameters: a
    style-conditioned model (``StyledModel``, trained with a range of reward parameters) drives with them as its
    style, ``ValueError`` naming a value outside its trained range; any other model drives as it is (trained with
    them; else its parameters are reported as a mismatch)."""
    from sumo_rlcf.styled import StyledModel

    if not isinstance(model, StyledModel):
        return model.acceleration, model.params, False
    style = {k: v for k, v in calibrated_values(cal_params).items() if k in model.style.names}
    return model.with_style(**style), model.style_params(None, **style), True


def outside_trained_range(model, cal_params) -> list[str]:
    """The calibrated values a style-conditioned ``model`` was not trained on, as ``"b_comf 0.66 outside [1, 3.5]"``."""
    out = []
    for k, v in calibrated_values(cal_params).items():
        if k in model.style.names and model.outside_trained(k, v):
            lo, hi = model.style.bounds(k)
            out.append(f"{k} {v:.3g} outside [{lo:g}, {hi:g}]")
    return out


def cross_compare(model, cal_params, platoon) -> dict:
    """Table 5 for one calibration: both objective functions of the RL follower (``calibrated_driver``) and of the
    calibrated IDM behind the measured leader (``evaluate``), with the RL parameters and any mismatch."""
    fn, rp, styled = calibrated_driver(model, cal_params)
    res = evaluate(fn, cal_params, scoring_params(cal_params), platoon)
    mismatch = {k: {"rl": float(getattr(rp, k)), "calibrated": v} for k, v in calibrated_values(cal_params).items()
                if abs(getattr(rp, k) - v) > 1e-3 * max(abs(v), 1)}  # fmt: skip
    return {**res, "rl_styled": styled, "rl_params": {k: float(v) for k, v in rp.to_dict().items()}, "rl_params_mismatch": mismatch}


def evaluate(model_fn, idm_params, reward_params, platoon) -> dict:
    """Both objective functions for the RL (``model_fn``) and IDM followers behind the measured leader."""
    from sumo_rlcf.calibration import sse_ln_gap
    from sumo_rlcf.gate import episode_return
    from sumo_rlcf.simulate import follow
    from sumo_rlcf.validation.experiments import idm_follower

    lx, lv = platoon.leader_pos[None], platoon.leader_speed[None]
    v0, g0 = platoon.speed[1, :1], platoon.gap[0, :1]
    trs = {"rl": follow(model_fn, lx, lv, v0, g0), "idm": follow(idm_follower(idm_params), lx, lv, v0, g0)}
    return {
        "sse_ln_gap": {k: float(sse_ln_gap(tr.gap[0], platoon.gap[0])) for k, tr in trs.items()},
        "sse_ln_gap_reward_optimum": reward_optimum_sse(reward_params, platoon),
        "sse_ln_gap_time_gap_band": time_gap_band_sse(reward_params, platoon),
        "accumulated_reward": {k: float(episode_return(tr, lv, reward_params)[0]) for k, tr in trs.items()},
        "collisions": {k: int(tr.collided[0]) for k, tr in trs.items()},
        "_trajectories": trs,
    }


def run_crossval(data: Path, out: Path, policy: str | None = None, steps_follow: int | None = None,
                 steps_free: int | None = None, n_starts: int = 3, progress=print, free_policy: Path | None = None,
                 seed: int | None = None, fast: bool = False, smooth_frac: float | None = None) -> dict:
    from sumo_rlcf import load_model
    from sumo_rlcf.calibration import calibrate_idm, check_fit_data
    from sumo_rlcf.data import load_any
    from sumo_rlcf.policy import limit_blas_threads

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
    with folder.writing() as tmp:
        if policy is None:
            trained = train_calibrated(cal.params, pl.leader_speed, tmp, steps_follow, steps_free, progress, free_policy,
                                       seed, fast, smooth_frac)  # fmt: skip
            model = load_model(trained)
            policy = str(out / trained.relative_to(tmp))  # where it will be
        return _compare(model, policy, cal, pl, data, tmp, t0, progress)


def _compare(model, policy: str, cal, pl, data: Path, folder: Path, t0: float, progress) -> dict:
    """Table 5 of the calibrated RL model and IDM behind the measured leader, written into ``folder``."""
    from sumo_rlcf.styled import StyledModel
    from sumo_rlcf.validation import figures as fg

    if isinstance(model, StyledModel):
        progress(f"{model.name}: style-conditioned, driving with the calibrated parameters as its style")
    res = cross_compare(model, cal.params, pl)
    trs = res.pop("_trajectories")
    result = {
        "data": str(data),
        "idm_params": cal.params.to_dict(),
        "calibration": cal.to_dict(),
        "rl_model": policy,
        "rl_gate": {k: model.meta.get("gate", {}).get(k) for k in ("passed", "checks")},
        **res,
        "wall_s": time.time() - t0,
    }
    t = pl.time - pl.time[0]
    fg.crossval_plot(t, pl.leader_speed, pl.speed[1], pl.gap[0],
                     {"RL (calibrated parameters)": (trs["rl"].speed[0], trs["rl"].gap[0]), "IDM (calibrated)": (trs["idm"].speed[0], trs["idm"].gap[0])},
                     folder / "fig_5_5_crossval.png", f"{pl.name}: RL and IDM with the calibrated parameters vs the measured follower (paper Fig. IDMvsRL)")  # fmt: skip
    (folder / "crossval.json").write_text(json.dumps(result, indent=2))
    return result


def table(cv: dict) -> str:
    rows = [("SSE(ln g)", "sse_ln_gap", "389.10", "418.05"), ("accumulated reward", "accumulated_reward", "6.86e3", "6.73e3")]
    lines = [f"{'':22s} {'RL agent':>12s} {'IDM':>12s}   paper RL / IDM"]
    for label, key, pr, pi in rows:
        lines.append(f"{label:22s} {cv[key]['rl']:12.2f} {cv[key]['idm']:12.2f}   {pr} / {pi}")
    if "sse_ln_gap_reward_optimum" in cv:
        lines.append(f"SSE(ln g) of g_min + v T at the measured follower's speed (the reward's optimum gap): "
                     f"{cv['sse_ln_gap_reward_optimum']:.2f}")  # fmt: skip
    if "sse_ln_gap_time_gap_band" in cv:
        lines.append(f"lowest SSE(ln g) with the time gap within 20 % of T above 5 m/s: {cv['sse_ln_gap_time_gap_band']:.2f}")
    return "\n".join(lines)


def report_crossval(rep, cv: dict, cv_dir: Path, stage: Path) -> None:
    """Add Tables 4 and 5 and Fig. IDMvsRL from a crossval result to a validation report."""
    import shutil

    p = cv["idm_params"]
    rep.text(f"From `{cv_dir / 'crossval.json'}`: data {cv['data']}, RL model {cv['rl_model']}.")
    rep.table(["parameter (Table 4)", "calibrated", "paper (Napoli)"], [
        ["T (s)", p["T"], 0.83], ["g_min (m)", p["g_min"], 4.90], ["a_max (m/s^2)", p["a_max"], 4.32],
        ["b_comf (m/s^2)", p["b_comf"], 2.34], ["v_des (m/s)", p["v_des"], 33.73]])  # fmt: skip
    rep.table(["Table 5", "RL agent", "IDM", "paper RL / IDM"], [
        ["SSE(ln g)", cv["sse_ln_gap"]["rl"], cv["sse_ln_gap"]["idm"], "389.10 / 418.05"],
        ["accumulated reward", cv["accumulated_reward"]["rl"], cv["accumulated_reward"]["idm"], "6.86e3 / 6.73e3"]])  # fmt: skip
    if "sse_ln_gap_reward_optimum" in cv:
        rep.text(f"SSE(ln g) of a follower that keeps exactly the gap its reward pays most for, g_opt = g_min + v T at "
                 f"the measured follower's speed: {cv['sse_ln_gap_reward_optimum']:.2f} (IDM {cv['sse_ln_gap']['idm']:.2f}): "
                 "where it lies far above the IDM's, the reward's gap target itself, not the training, keeps an RL "
                 "agent that does what its reward asks from the measured gaps.")  # fmt: skip
    if "sse_ln_gap_time_gap_band" in cv:
        rep.text(f"Lowest SSE(ln g) of any follower whose time gap (g - g_min)/v stays within 20 % of T whenever it "
                 f"drives faster than 5 m/s: {cv['sse_ln_gap_time_gap_band']:.2f}.")  # fmt: skip
    gate = cv.get("rl_gate") or {}
    if gate.get("passed") is not None:
        rep.text(f"Quality gate of the calibrated RL model (sumo_rlcf.gate, with the calibrated parameters): "
                 f"{'passed' if gate['passed'] else 'FAILED'}; checks {gate.get('checks')}.")
    if cv.get("rl_params_mismatch"):
        rep.text(f"Warning: the RL model's parameters differ from the calibrated ones: {cv['rl_params_mismatch']}")
    fig = cv_dir / "fig_5_5_crossval.png"
    if fig.is_file():
        shutil.copy(fig, stage / fig.name)
        rep.figure(stage / fig.name, "Fig. IDMvsRL: measured follower, RL and IDM with the calibrated parameters.")
    rep.check("RL SSE(ln g) below IDM's (calibrated parameters)", cv["sse_ln_gap"]["rl"] < cv["sse_ln_gap"]["idm"],
              f"RL {cv['sse_ln_gap']['rl']:.2f}, IDM {cv['sse_ln_gap']['idm']:.2f}", "Table 5: 389.10 vs 418.05")  # fmt: skip
    rep.check("RL accumulated reward above IDM's (calibrated parameters)",
              cv["accumulated_reward"]["rl"] > cv["accumulated_reward"]["idm"],
              f"RL {cv['accumulated_reward']['rl']:.1f}, IDM {cv['accumulated_reward']['idm']:.1f}", "Table 5: 6.86e3 vs 6.73e3")  # fmt: skip


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(prog="python -m sumo_rlcf.crossval", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, type=Path, help="measured leader-follower file (canonical CSV, OpenACC, NGSIM chain)")
    ap.add_argument("--out", type=Path, default=Path("crossval"), help="output directory (default ./crossval)")
    ap.add_argument("--policy", help="evaluate this calibrated model instead of training one; a style-conditioned "
                    "model (such as 'styled') drives with the calibrated parameters as its style, no training")
    ap.add_argument("--steps", type=cli.integer(ge=1), help="environment steps of the follow training (default: the config's)")
    ap.add_argument("--free-steps", type=cli.integer(ge=1), help="environment steps of the free training (default: the config's)")
    ap.add_argument("--starts", type=cli.integer(ge=1), default=3, help="L-BFGS-B starts of the calibration, the first from its "
                    "differential evolution's best (default 3)")
    ap.add_argument("--free-policy", type=Path, help="reuse this free policy (trained with the same parameters) instead of training one")
    ap.add_argument("--seed", type=cli.integer(ge=0, le=SEED_MAX, what="a seed"), help="override the training configs' seeds")
    ap.add_argument("--fast", action="store_true", help="train with the benchmark's trainer settings (48 environments, "
                    "fewer updates on larger batches; minutes instead of tens of minutes)")
    ap.add_argument("--smooth-frac", type=cli.number(ge=0, le=1, what="a share"), metavar="F", help="share of the training leaders lagged by 2 s "
                    "(default: the config's 0.5; 1 = no raw OU profile)")
    args = ap.parse_args(argv)
    log = lambda m: print(m, file=sys.stderr, flush=True)
    try:
        if not args.data.is_file():
            raise ValueError(f"data file {args.data} does not exist")
        if args.free_policy is not None and not args.free_policy.is_file():
            raise ValueError(f"free policy {args.free_policy} does not exist")
        cv = run_crossval(args.data, args.out, args.policy, args.steps, args.free_steps, args.starts, log, args.free_policy,
                          args.seed, args.fast, args.smooth_frac)  # fmt: skip
    except ValueError as exc:
        return cli.error(str(exc))
    except KeyboardInterrupt:
        return cli.interrupted(f"the cross-validation on {args.data} (python -m sumo_rlcf.crossval)", cli.kept(args.out))
    print("IDM parameters: " + ", ".join(f"{k}={v:.3f}" for k, v in cv["idm_params"].items()))
    print(table(cv))
    print(f"wrote {args.out}/crossval.json and fig_5_5_crossval.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
