"""The paper's section 5.5 cross comparison (Tables 4 and 5): the calibrated IDM against an RL model with the
calibrated parameters behind the measured leader, and its report section."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np

from sumo_rlcf.core.reward import RewardParams, gap_shape
from sumo_rlcf.core.rollout import follow
from sumo_rlcf.eval import figures as fg
from sumo_rlcf.eval.calibration import sse_ln_gap
from sumo_rlcf.eval.experiments import idm_follower
from sumo_rlcf.eval.gate import GateLimits
from sumo_rlcf.eval.metrics import FOLLOWING_MIN_SPEED_MPS, episode_return
from sumo_rlcf.model.styled import StyledModel

CALIBRATED = ("T", "g_min", "a_max", "b_comf", "v_des")
"""The IDM parameters calibrated, also the RL reward's (the paper's Table 4)."""


def calibrated_values(cal_params) -> dict[str, float]:
    """The ``CALIBRATED`` fields of a calibration's parameters, as floats."""
    return {k: float(getattr(cal_params, k)) for k in CALIBRATED}


def scoring_params(cal_params):
    """The reward both models are scored with: Table 3 with the calibrated parameters (``T_lim`` at least 2 T)."""

    cal_d = calibrated_values(cal_params)
    return RewardParams(**{**RewardParams().to_dict(), **cal_d, "T_lim": max(15.0, 2 * cal_d["T"])})


def reward_optimum_sse(reward_params, platoon) -> float:
    """SSE(ln g) of a follower that always keeps the gap its reward pays most for, g_opt = g_min + v T, at the
    measured follower's speed: how far the reward's own gap target lies from the measured gaps."""

    return float(sse_ln_gap(gap_shape(platoon.speed[1], reward_params)[0], platoon.gap[0]))


def time_gap_band_sse(reward_params, platoon, rel_tol: float | None = None) -> float:
    """The lowest SSE(ln g) any follower can score while its time gap (g - g_min) / v stays within ``rel_tol`` T
    of the reward's T at every step where the measured follower drives faster than the gate's
    ``FOLLOWING_MIN_SPEED_MPS`` (default tolerance: the gate's ``time_gap_rel_tol``, 20 %). SSE(ln g) is a sum over
    steps, so the minimum clips each measured gap into that step's band ``g_min + (1 -+ rel_tol) T v``; slower
    steps are free. Above the IDM's SSE: a driver keeping the time gap its reward asks for cannot fit better."""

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
                if abs(getattr(rp, k) - v) > 1e-3 * max(abs(v), 1)}
    return {**res, "rl_styled": styled, "rl_params": {k: float(v) for k, v in rp.to_dict().items()}, "rl_params_mismatch": mismatch}


def evaluate(model_fn, idm_params, reward_params, platoon) -> dict:
    """Both objective functions for the RL (``model_fn``) and IDM followers behind the measured leader."""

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


def compare_and_write(model, policy: str, cal, pl, data: Path, folder: Path, t0: float, progress,
                      extra: dict | None = None) -> dict:
    """Table 5 of the calibrated RL model and IDM behind the measured leader, written into ``folder`` (with ``extra``
    keys, such as the trainings' steps and wall times)."""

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
        **(extra or {}),
        "wall_s": time.time() - t0,
    }
    t = pl.time - pl.time[0]
    fg.crossval_plot(t, pl.leader_speed, pl.speed[1], pl.gap[0],
                     {"RL (calibrated parameters)": (trs["rl"].speed[0], trs["rl"].gap[0]), "IDM (calibrated)": (trs["idm"].speed[0], trs["idm"].gap[0])},
                     folder / "fig_5_5_crossval.png", f"{pl.name}: RL and IDM with the calibrated parameters vs the measured follower (paper Fig. IDMvsRL)")
    (folder / "crossval.json").write_text(json.dumps(result, indent=2))
    return result


def table(cv: dict) -> str:
    rows = [("SSE(ln g)", "sse_ln_gap", "389.10", "418.05"), ("accumulated reward", "accumulated_reward", "6.86e3", "6.73e3")]
    lines = [f"{'':22s} {'RL agent':>12s} {'IDM':>12s}   paper RL / IDM"]
    for label, key, pr, pi in rows:
        lines.append(f"{label:22s} {cv[key]['rl']:12.2f} {cv[key]['idm']:12.2f}   {pr} / {pi}")
    if "sse_ln_gap_reward_optimum" in cv:
        lines.append(f"SSE(ln g) of g_min + v T at the measured follower's speed (the reward's optimum gap): "
                     f"{cv['sse_ln_gap_reward_optimum']:.2f}")
    if "sse_ln_gap_time_gap_band" in cv:
        lines.append(f"lowest SSE(ln g) with the time gap within 20 % of T above 5 m/s: {cv['sse_ln_gap_time_gap_band']:.2f}")
    return "\n".join(lines)


def report_crossval(rep, cv: dict, cv_dir: Path, stage: Path) -> None:
    """Add Tables 4 and 5 and Fig. IDMvsRL from a crossval result to a validation report."""
    p = cv["idm_params"]
    rep.text(f"From `{cv_dir / 'crossval.json'}`: data {cv['data']}, RL model {cv['rl_model']}.")
    rep.table(["parameter (Table 4)", "calibrated", "paper (Napoli)"], [
        ["T (s)", p["T"], 0.83], ["g_min (m)", p["g_min"], 4.90], ["a_max (m/s^2)", p["a_max"], 4.32],
        ["b_comf (m/s^2)", p["b_comf"], 2.34], ["v_des (m/s)", p["v_des"], 33.73]])
    rep.table(["Table 5", "RL agent", "IDM", "paper RL / IDM"], [
        ["SSE(ln g)", cv["sse_ln_gap"]["rl"], cv["sse_ln_gap"]["idm"], "389.10 / 418.05"],
        ["accumulated reward", cv["accumulated_reward"]["rl"], cv["accumulated_reward"]["idm"], "6.86e3 / 6.73e3"]])
    if "sse_ln_gap_reward_optimum" in cv:
        rep.text(f"SSE(ln g) of a follower that keeps exactly the gap its reward pays most for, g_opt = g_min + v T at "
                 f"the measured follower's speed: {cv['sse_ln_gap_reward_optimum']:.2f} (IDM {cv['sse_ln_gap']['idm']:.2f}): "
                 "where it lies far above the IDM's, the reward's gap target itself, not the training, keeps an RL "
                 "agent that does what its reward asks from the measured gaps.")
    if "sse_ln_gap_time_gap_band" in cv:
        rep.text(f"Lowest SSE(ln g) of any follower whose time gap (g - g_min)/v stays within 20 % of T whenever it "
                 f"drives faster than 5 m/s: {cv['sse_ln_gap_time_gap_band']:.2f}.")
    gate = cv.get("rl_gate") or {}
    if gate.get("passed") is not None:
        rep.text(f"Quality gate of the calibrated RL model (sumo_rlcf.eval.gate, with the calibrated parameters): "
                 f"{'passed' if gate['passed'] else 'FAILED'}; checks {gate.get('checks')}.")
    if cv.get("rl_params_mismatch"):
        rep.text(f"Warning: the RL model's parameters differ from the calibrated ones: {cv['rl_params_mismatch']}")
    fig = cv_dir / "fig_5_5_crossval.png"
    if fig.is_file():
        shutil.copy(fig, stage / fig.name)
        rep.figure(stage / fig.name, "Fig. IDMvsRL: measured follower, RL and IDM with the calibrated parameters.")
    rep.check("RL SSE(ln g) below IDM's (calibrated parameters)", cv["sse_ln_gap"]["rl"] < cv["sse_ln_gap"]["idm"],
              f"RL {cv['sse_ln_gap']['rl']:.2f}, IDM {cv['sse_ln_gap']['idm']:.2f}", "Table 5: 389.10 vs 418.05")
    rep.check("RL accumulated reward above IDM's (calibrated parameters)",
              cv["accumulated_reward"]["rl"] > cv["accumulated_reward"]["idm"],
              f"RL {cv['accumulated_reward']['rl']:.1f}, IDM {cv['accumulated_reward']['idm']:.1f}", "Table 5: 6.86e3 vs 6.73e3")


