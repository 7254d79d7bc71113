"""The gates of a style-conditioned policy, evaluated during its training (checkpoint choice) and on the packed
model: the plain gate's checks at a set of styles drawn from or spread over the trained ranges."""

from __future__ import annotations

import numpy as np

from sumo_rlcf.core.episodes import EnvConfig, draw_styles, ou_leaders, style_params
from sumo_rlcf.core.leader import OUParams, smooth_leaders
from sumo_rlcf.core.observation import StyleRanges
from sumo_rlcf.core.reward import RewardParams, params_rows
from sumo_rlcf.core.rollout import follow_speed_profile
from sumo_rlcf.eval.gate import FreeGateLimits, GateResult, evaluate_free_gate, settle_time_s
from sumo_rlcf.eval.metrics import episode_return, external_leader_run, following_time_gap
from sumo_rlcf.model.policy import Policy
from sumo_rlcf.model.styled import styled_accel_fn

FREE_GATE_STYLES = ((10.0, 1.0), (10.0, 4.0), (15.0, 2.0), (22.5, 3.0), (35.0, 1.25), (35.0, 4.0))
"""(v_des m/s, a_max m/s^2) at which the free gate checks settling at v_des (clipped into the trained ranges)."""


TIME_GAP_STYLES = ((0.6, 15.0), (1.0, 15.0), (1.5, 15.0), (2.0, 15.0), (2.5, 15.0), (1.0, 30.0), (2.0, 30.0))
"""(T s, v_des m/s) at which the follow gate checks the time gap behind smooth leaders (scaled by v_des / 15)."""


TIME_GAP_REL_TOL = 0.15
"""The styled model's target: mean following time gap within 15 % of T."""


def _clip_style(style: StyleRanges, name: str, value: float, base: RewardParams) -> float:
    if name not in style.names:
        return float(getattr(base, name))
    lo, hi = style.bounds(name)
    return float(np.clip(value, lo, hi))


def styled_free_gate(pol: Policy, base: RewardParams):
    """``evaluate_free_gate`` at each of ``FREE_GATE_STYLES``: settles within 0.3 m/s of v_des; score: mean return."""

    checks, figures, scores = {}, {}, []
    for v_des, a_max in FREE_GATE_STYLES:
        p = style_params(base, {"v_des": _clip_style(pol.style, "v_des", v_des, base),
                                "a_max": _clip_style(pol.style, "a_max", a_max, base)})
        # from rest, reaching v_des takes v_des / a_max: settle after that plus 10 s (at most 45 s of the 50)
        # each style's settling is checked, its score only averaged (the style-conditioned gate's own rule)
        limits = FreeGateLimits(settle_s=settle_time_s(p), n_episodes=100, idm_score_frac=0.0)
        g = evaluate_free_gate(lambda v, a, p=p: pol.drive(v, a, params=p), p, limits)
        tag = f"v{p.v_des:g}_a{p.a_max:g}"
        checks[f"settles_{tag}"] = g.passed
        figures[f"speed_err_{tag}"] = g.figures["settled_speed_err"]
        scores.append(g.figures["score"])
    figures["score"] = float(np.mean(scores))
    return GateResult(all(checks.values()), checks, figures, {"styles": FREE_GATE_STYLES})


def styled_follow_gate(follow: Policy, free: Policy | None, base: RewardParams, n_episodes: int = 300, seed: int = 12345,
                       ou: OUParams = OUParams(), fed=None):
    """The training gate of a style-conditioned follow policy.

    Checks: no collision in ``n_episodes`` OU episodes with styles uniform over the trained ranges (the
    paper's unlagged process, scaled by v_des); the section 5.1 scenario at Table 3 without a collision;
    the mean following time gap behind smooth leaders within 15 % of T at each of ``TIME_GAP_STYLES``.
    Advisory: the 5.1 standstill gap within 1 m of g_min. Score: mean OU return.

    ``fed(params) -> params``: what the car-following policy is fed for the requested styles (a packed model's
    ``StyledModel.policy_inputs``: its time-gap map and follow v_des band); default the request itself, as in
    training, where no map exists yet.
    """
    feed = (lambda q: q) if fed is None else fed

    rng = np.random.default_rng(seed)
    checks, figures, adv = {}, {}, {}
    p = draw_styles(rng, follow.style, base, n_episodes)
    prof, v0 = ou_leaders(rng, p, ou, EnvConfig().episode_steps)
    tr = follow_speed_profile(
        styled_accel_fn(follow, free, p, feed(p)), prof, v0, np.full(n_episodes, EnvConfig().init_gap_m), 0.0, base.dt
    )
    figures["ou_collisions"] = float(tr.collided.sum())
    figures["ou_min_gap_m"] = float(tr.gap.min())
    figures["score"] = figures["ou_mean_return"] = float(episode_return(tr, prof, params_rows(p)).mean())
    checks["ou_no_collision"] = figures["ou_collisions"] == 0

    t, _, ext = external_leader_run(styled_accel_fn(follow, free, base, feed(base)), base.dt, base.v_des)
    figures["external_min_gap_m"] = float(ext.gap.min())
    figures["standstill_gap_m"] = float(ext.gap[0, np.searchsorted(t, 29.95)])
    checks["external_no_collision"] = figures["external_min_gap_m"] > 0
    adv["standstill_gap"] = abs(figures["standstill_gap_m"] - base.g_min) <= 1.0

    smooth = smooth_leaders(base.dt, seed + 1)
    for T, v_des in TIME_GAP_STYLES:
        T, v_des = _clip_style(follow.style, "T", T, base), _clip_style(follow.style, "v_des", v_des, base)
        ps = style_params(base, {"T": T, "v_des": v_des})
        lv_s = smooth * v_des / base.v_des
        start = lv_s[:, 0]
        fn = styled_accel_fn(follow, free, ps, feed(ps))
        tr_s = follow_speed_profile(fn, lv_s, start, ps.g_min + T * start, 0.0, base.dt)
        tg, _ = following_time_gap(tr_s, lv_s, ps)
        tag = f"T{T:g}_v{v_des:g}"
        figures[f"time_gap_{tag}"] = tg
        checks[f"time_gap_{tag}"] = bool(
            np.isfinite(tg) and abs(tg - T) <= TIME_GAP_REL_TOL * T and not tr_s.collided.any()
        )
    return GateResult(
        all(checks.values()), checks, figures, {"n_episodes": n_episodes, "time_gap_rel_tol": TIME_GAP_REL_TOL}, adv
    )
