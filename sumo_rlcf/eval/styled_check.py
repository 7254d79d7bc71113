"""The targets of a style-conditioned model over a grid of styles: collisions, time gaps behind measured
leaders, the reward against the dedicated models, string stability, standstill starts (the ``styled_check``
command's library)."""

from __future__ import annotations

import itertools
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from sumo_rlcf import load_model
from sumo_rlcf.core.data import default_data_dir, ngsim_leaders
from sumo_rlcf.core.episodes import EnvConfig, ou_episodes, ou_leaders
from sumo_rlcf.core.leader import OUParams
from sumo_rlcf.core.reward import params_rows
from sumo_rlcf.core.rollout import follow, follow_speed_profile
from sumo_rlcf.eval.experiments import sinusoid_gain
from sumo_rlcf.eval.figures import time_gap_plot
from sumo_rlcf.eval.gate import GateLimits
from sumo_rlcf.eval.metrics import episode_return, following_time_gap_rows
from sumo_rlcf.model.policy import Model, limit_blas_threads, load_policy
from sumo_rlcf.util.outputs import Legacy, OutputDir

COMMAND = "styled_check"
LEGACY = Legacy("styled_check.json", ("styled_check.json", "styled_check.md", "styled_time_gap.png"))
"""An output folder from before the marker: the check's three files, nothing else."""

GRID_T = (0.6, 1.0, 1.5, 2.0, 2.5)
GRID_G_MIN = (1.0, 2.5, 5.0)
GRID_V_DES = (10.0, 20.0, 35.0)
DEDICATED = {1.0: "T1.0", 1.5: "default", 2.0: "T2.0"}
"""Dedicated per-style references: shipped models (or a follow policy file, paired with the default free policy)."""
REWARD_RATIO_TARGET = 0.95
GAIN_SPEED_FRACTIONS = (0.35, 0.7)
"""Base speeds of the string-stability test, as fractions of each style's v_des."""


def grid_styles(model) -> list[dict[str, float]]:
    """The style grid, clipped to what the model was trained on."""
    out = []
    for T, g_min, v_des in itertools.product(GRID_T, GRID_G_MIN, GRID_V_DES):
        s = {"T": T, "g_min": g_min, "v_des": v_des}
        out.append({k: float(np.clip(v, *model.style.bounds(k))) for k, v in s.items()})
    return out


def _rows_fn(model, styles: list[dict[str, float]], reps: int):
    """accel_fn over ``len(styles) * reps`` rows, style ``i`` on rows ``i*reps .. (i+1)*reps - 1``."""
    arrays = {k: np.repeat([s[k] for s in styles], reps) for k in styles[0]}
    return model.with_style(**arrays), arrays


def ou_collisions(model, styles, episodes: int, seed: int = 12345) -> list[dict]:
    """Per style: collisions and minimum gap in ``episodes`` fresh scaled-OU episodes."""

    out = []
    rng = np.random.default_rng(seed)
    steps = EnvConfig().episode_steps
    for s in styles:  # one style at a time keeps memory small (episodes x 501 per array)
        p = model.style_params(episodes, **{k: np.full(episodes, v) for k, v in s.items()})
        prof, v0 = ou_leaders(rng, p, OUParams(), steps)
        fn = model.with_style(**s)
        tr = follow_speed_profile(fn, prof, v0, np.full(episodes, EnvConfig().init_gap_m), 0.0, p.dt)
        out.append({**s, "collisions": int(tr.collided.sum()), "min_gap_m": float(tr.gap.min()),
                    "mean_return": float(episode_return(tr, prof, params_rows(p)).mean())})
    return out


def measured_time_gaps(model, styles, platoons) -> list[dict]:
    """Per style: pooled following-regime time gap behind every measured leader (batched over styles)."""
    fn, arrays = _rows_fn(model, styles, 1)
    tgs, cnt, crashes = time_gaps_behind(fn, model.style_params(None, **arrays), platoons)
    out = []
    for i, s in enumerate(styles):
        tg = tgs[i] if cnt[i] else float("nan")
        out.append({**s, "time_gap_s": float(tg), "steps": int(cnt[i]), "collisions": int(crashes[i]),
                    "rel_err": float(abs(tg - s["T"]) / s["T"]) if cnt[i] else float("nan")})
    return out


def time_gaps_behind(fn, drivers, platoons) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(time gap s, following-regime steps, collisions)``, each ``(n,)``, of ``fn`` (``accel_fn`` over ``n`` rows)
    for the drivers ``drivers`` (``RewardParams``, fields scalars or ``(n,)``: the regime's v_des, g_min of the time
    gap) behind every measured leader of ``platoons``, each started at ``g_min + T v_l(0)``; the time gap
    ``(g - g_min) / v`` pooled over all leaders' following-regime steps (NaN for a row without any)."""

    T, g_min = np.broadcast_arrays(np.asarray(drivers.T, dtype=float), np.asarray(drivers.g_min, dtype=float))
    n = T.size
    rows = params_rows(replace(drivers, **{k: np.broadcast_to(getattr(drivers, k), (n,)) for k in ("T", "g_min", "v_des")}))
    num, cnt, crashes = np.zeros(n), np.zeros(n), np.zeros(n, dtype=int)
    for pl in platoons:
        lx, lv = np.tile(pl.leader_pos, (n, 1)), np.tile(pl.leader_speed, (n, 1))
        v0 = lv[:, 0]
        tr = follow(fn, lx, lv, v0, g_min + T * v0, 0.0, pl.dt)
        crashes += tr.collided
        tg, k = following_time_gap_rows(tr, lv, rows)
        num += np.where(k > 0, tg, 0.0) * k
        cnt += k
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, num / cnt, np.nan), cnt, crashes


STANDSTILL_GAPS_M = (30.0, 100.0, 200.0, np.inf)
"""Standing starts: a leader at rest this far ahead (inf: none), the follower at rest."""


def string_stability(model, styles) -> list[dict]:
    """Per style: ``max |G(f)|`` over the gate's frequencies at v0 = ``GAIN_SPEED_FRACTIONS`` x v_des (<= 1: string
    stable); one batched rollout, a row per style, base speed and frequency."""

    freqs = np.array(GateLimits().gain_freqs_hz)
    per_style = len(GAIN_SPEED_FRACTIONS) * freqs.size
    base = np.array([c * s["v_des"] for s in styles for c in GAIN_SPEED_FRACTIONS for _ in freqs])
    fn, arrays = _rows_fn(model, styles, per_style)
    gain, collided = sinusoid_gain(fn, model.style_params(None, **arrays), base, np.tile(freqs, len(styles) * len(GAIN_SPEED_FRACTIONS)))
    gain = gain.reshape(len(styles), len(GAIN_SPEED_FRACTIONS), freqs.size)
    collided = collided.reshape(len(styles), per_style)
    return [{**s, "gain_max": float(gain[i].max()), "gain_max_freq_hz": float(freqs[np.argmax(gain[i].max(axis=0))]),
             "collisions": int(collided[i].sum())} for i, s in enumerate(styles)]


def standstill_starts(model, duration_s: float = 90.0) -> list[dict]:
    """Beyond the targets: from rest behind a standing leader (or none), over the grid x b_comf {1, 2, 3.5}:
    how many styles never move (< 1 m), how many collide, how many end within 1 m of their g_min."""

    styles = [
        {**s, "b_comf": float(np.clip(b, *model.style.bounds("b_comf")))}
        for s in grid_styles(model)
        for b in (1.0, 2.0, 3.5)
    ]
    fn, arrays = _rows_fn(model, styles, 1)
    n, steps = len(styles), round(duration_s / 0.1)
    out = []
    for g0 in STANDSTILL_GAPS_M:
        far = 1e5 if not np.isfinite(g0) else g0  # 'no leader': one 100 km ahead, far beyond g_max
        tr = follow_speed_profile(fn, np.zeros((n, steps + 1)), np.zeros(n), np.full(n, far))
        moved = tr.pos[:, -1] - tr.pos[:, 0]
        crashed = tr.collided
        out.append({"gap0_m": None if not np.isfinite(g0) else g0, "styles": n, "not_started": int((moved < 1.0).sum()),
                    "collisions": int(crashed.sum()),
                    "collided_styles": [styles[i] for i in np.flatnonzero(crashed)],
                    "closed_to_g_min": None if not np.isfinite(g0) else int((np.abs(tr.gap[:, -1] - arrays["g_min"]) <= 1.0).sum())})
    return out


def dedicated_comparison(model, episodes: int = 1000, seed: int = 12345) -> list[dict]:
    """Styled vs dedicated accumulated reward on the same paper-OU episodes at T = 1.0, 1.5, 2.0."""

    out = []
    for T, ref in DEDICATED.items():
        try:
            if ref.endswith(".safetensors"):
                ded = Model(load_model("default").free, load_policy(ref), name=ref)
            else:
                ded = load_model(ref)
        except ValueError as exc:
            out.append({"T": T, "dedicated": ref, "error": str(exc)})
            continue
        if not model.emergency_brake:  # like with like
            ded = ded.policies_only()
        p = ded.params
        prof, v0, g0 = ou_episodes(episodes, p, seed)
        style = {k: getattr(p, k) for k in model.style.names}
        r_ded = episode_return(follow_speed_profile(ded.acceleration, prof, v0, g0, 0.0, p.dt), prof, p)
        tr = follow_speed_profile(model.with_style(**style), prof, v0, g0, 0.0, p.dt)
        r_sty = episode_return(tr, prof, p)
        out.append({"T": T, "dedicated": ref, "dedicated_return": float(r_ded.mean()), "styled_return": float(r_sty.mean()),
                    "ratio": float(r_sty.mean() / r_ded.mean()), "styled_collisions": int(tr.collided.sum())})
    return out


def run_check(model_name: str, out: Path, episodes: int = 1000, data_dir: Path | None = None, progress=print,
              seed: int = 12345, policies_only: bool = False) -> dict:

    folder = OutputDir(out, COMMAND, LEGACY)
    limit_blas_threads(1)
    t0 = time.time()
    model = load_model(model_name)
    if not getattr(model, "style", None):
        raise ValueError(f"{model_name} is not a style-conditioned model")
    if policies_only:  # the two policies' own arbitration, without the emergency brake
        model = model.policies_only()
    styles = grid_styles(model)
    progress(f"{len(styles)} styles x {episodes} OU episodes")
    coll = ou_collisions(model, styles, episodes, seed)
    root = default_data_dir() if data_dir is None else data_dir
    # NGSIM only, as gate.full_gate: the OpenACC leaders drive 16-28 m/s, faster than most styles' v_des, so their
    # followers drive free, fall kilometres behind, and the 'following regime' (v > 5, v_l < 0.9 v_des) picks
    # up those free-driving steps whenever the leader slows (time gaps of 150 s for v_des 10)
    platoons = ngsim_leaders(root)
    progress(f"time gaps behind {len(platoons)} measured NGSIM lead cars from {root}")
    tgs = measured_time_gaps(model, styles, platoons) if platoons else []
    progress("dedicated-policy comparison")
    ded = dedicated_comparison(model)
    starts = standstill_starts(model)
    progress("string stability |G(f)| per style")
    gains = string_stability(model, styles)
    res = {
        "model": model_name,
        "emergency_brake": model.emergency_brake,
        "trained_range": model.trained_range(),
        "episodes_per_style": episodes,
        "seed": seed,
        "measured_leaders": len(platoons),
        "time_gap_map": model.time_gap_map.leaders if model.time_gap_map is not None else None,
        "follow_v_des": list(model.follow_v_des) if model.follow_v_des is not None else None,
        "grid": [
            {**c, "policy_T": float(model.policy_inputs(model.style_params(None, **s)).T),
             **{f"measured_{k}": v for k, v in t.items() if k not in c}, "gain_max": g["gain_max"],
             "gain_max_freq_hz": g["gain_max_freq_hz"]}
            for s, c, t, g in itertools.zip_longest(styles, coll, tgs, gains, fillvalue={})
        ],
        "dedicated": ded,
        "standstill_starts": starts,
        "wall_s": time.time() - t0,
    }
    res["summary"] = {
        "styles": len(styles),
        "styles_with_collisions": sum(c["collisions"] > 0 for c in coll),
        "total_collisions": sum(c["collisions"] for c in coll),
        "time_gap_within_15pct": sum(bool(t["rel_err"] <= 0.15) for t in tgs),
        "max_time_gap_rel_err": max((t["rel_err"] for t in tgs), default=float("nan")),
        "measured_collisions": sum(t["collisions"] for t in tgs),
        "min_reward_ratio": min((d["ratio"] for d in ded if "ratio" in d), default=float("nan")),
        "string_stable_styles": sum(g["gain_max"] <= 1.0 and g["collisions"] == 0 for g in gains),
        "max_gain": max(g["gain_max"] for g in gains),
    }
    with folder.writing() as tmp:
        (tmp / "styled_check.json").write_text(json.dumps(res, indent=1))
        (tmp / "styled_check.md").write_text(report_md(res))
        if tgs:
            time_gap_plot(tgs, tmp / "styled_time_gap.png")
    return res


def report_md(res: dict) -> str:
    s = res["summary"]
    tgm = res.get("time_gap_map")
    mapped = (f"Time-gap map (the policy is fed the T input that keeps the requested T, measured behind {tgm}): "
              "column T input." if tgm else "No time-gap map: the policy is fed the requested T.")
    if res.get("follow_v_des"):
        lo, hi = res["follow_v_des"]
        mapped += f" The car-following policy is fed each driver's v_des clipped into [{lo:g}, {hi:g}] m/s."
    brake = "" if res.get("emergency_brake", True) else " (the two policies alone, without the emergency brake)"
    lines = [f"# Styled model check: {res['model']}{brake}", "", f"Trained range: {res['trained_range']}.", "", mapped, "",
             (f"* styles: {s['styles']}; with a collision in {res['episodes_per_style']} OU episodes: {s['styles_with_collisions']} "
              f"({s['total_collisions']} collisions)"),
             (f"* measured-leader time gap within 15 % of T: {s['time_gap_within_15pct']} of {s['styles']} styles "
              f"(worst relative error {s['max_time_gap_rel_err']:.3f}); collisions behind measured leaders: {s['measured_collisions']}"),
             f"* reward ratio styled / dedicated (target >= {REWARD_RATIO_TARGET}): min {s['min_reward_ratio']:.3f}",
             (f"* beyond the targets, string stable (max |G(f)| <= 1 at v0 = {' and '.join(f'{c:g}' for c in GAIN_SPEED_FRACTIONS)} v_des): "
              f"{s['string_stable_styles']} of {s['styles']} styles (largest |G| {s['max_gain']:.3f})"), "",
             "| T s | g_min m | v_des m/s | T input s | OU collisions | OU min gap m | measured time gap s | rel. error | steps | max /G/ | at f Hz |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["grid"]:
        lines.append(f"| {r['T']:g} | {r['g_min']:g} | {r['v_des']:g} | {r.get('policy_T', r['T']):.2f} | {r['collisions']} | {r['min_gap_m']:.2f} | "
                     f"{r.get('measured_time_gap_s', float('nan')):.2f} | {r.get('measured_rel_err', float('nan')):.3f} | {r.get('measured_steps', 0)} | "
                     f"{r['gain_max']:.3f} | {r['gain_max_freq_hz']:g} |")
    lines += ["", "| T s | dedicated | dedicated return | styled return | ratio |", "|---|---|---|---|---|"]
    for d in res["dedicated"]:
        if "ratio" in d:
            lines.append(
                f"| {d['T']:g} | {d['dedicated']} | {d['dedicated_return']:.1f} | {d['styled_return']:.1f} | {d['ratio']:.3f} |"
            )
        else:
            lines.append(f"| {d['T']:g} | {d['dedicated']} | - | - | {d['error']} |")
    if res.get("standstill_starts"):
        lines += ["", "Beyond the targets: from rest behind a standing leader (the grid x b_comf {1, 2, 3.5}, 90 s)", "",
                  "| leader at rest ahead | styles | not started | collisions | ended within 1 m of g_min |", "|---|---|---|---|---|"]
        for r in res["standstill_starts"]:
            where = "none" if r["gap0_m"] is None else f"{r['gap0_m']:g} m"
            lines.append(
                f"| {where} | {r['styles']} | {r['not_started']} | {r['collisions']} | {r['closed_to_g_min'] if r['closed_to_g_min'] is not None else '-'} |"
            )
        for r in res["standstill_starts"]:
            for c in r["collided_styles"]:
                lines.append(f"* collision from {r['gap0_m']} m: {c}")
    return "\n".join(lines) + "\n"


