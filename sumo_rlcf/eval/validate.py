"""The paper's section 5 on a model, with the report it writes: every experiment, its figures and its
PASS/FAIL per target (the ``validate`` command's library)."""

from __future__ import annotations

import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

from sumo_rlcf.core.data import default_data_dir, measured_leaders
from sumo_rlcf.core.rollout import follow
from sumo_rlcf.eval import experiments as ex
from sumo_rlcf.eval import figures as fg
from sumo_rlcf.eval.calibrate import report_calibration
from sumo_rlcf.eval.calibration import calibrate_idm
from sumo_rlcf.eval.crossval import (
    CALIBRATED,
    cross_compare,
    outside_trained_range,
    report_crossval,
    reward_optimum_sse,
    scoring_params,
    time_gap_band_sse,
)
from sumo_rlcf.eval.figures import external_leader
from sumo_rlcf.eval.gate import GateLimits, driver_limits, evaluate_gate, gate_external_run, string_gain
from sumo_rlcf.eval.metrics import time_gap_within
from sumo_rlcf.eval.report import Report
from sumo_rlcf.eval.stress import CLEAR_MARGIN_M, run_stress
from sumo_rlcf.model.policy import limit_blas_threads
from sumo_rlcf.model.registry import parse_model_spec
from sumo_rlcf.model.styled import FixedStyle, StyledModel
from sumo_rlcf.util.outputs import Legacy, OutputDir

HUMAN_DRIVEN_OPENACC = ("ASta_040719_platoon3_new", "ASta_040719_platoon10_new")
"""OpenACC laps with a human-driven follower (see ../shared/data/README.md)."""
TTC_TARGET_S = 1.5
RUNTIME_TARGET_S = 600.0
COMMAND = "validate"
LEGACY = Legacy("summary.json", ("summary.json", "report.md", "report.html", "*.png"))
"""An output folder from before the marker: ``summary.json`` beside the report and figures, nothing else."""
ATTRIBUTION = "OpenACC data: European Commission, Joint Research Centre, Open ACC Database (CC BY 4.0). NGSIM I-80: US DOT NGSIM program."


class Progress:
    def __init__(self, enabled: bool = True) -> None:
        self.t0 = time.time()
        self.enabled = enabled

    def __call__(self, msg: str) -> None:
        if self.enabled:
            print(f"[{time.time() - self.t0:6.1f} s] {msg}", file=sys.stderr, flush=True)


def run_validation(policy: str, data_dir: Path | None, out: Path, quick: bool = False,
                   styles: tuple[str, str, str] | None = None, crossval_json: Path | None = None,
                   progress: Progress | None = None, calibration_json: Path | None = None) -> dict:
    """Run everything into ``out`` (staged, moved at the end); returns the summary dict.

    ``policy`` and ``styles``: model specs (``model.registry.parse_model_spec``: a name or path, optionally with a style,
    ``styled:T=1.0``); ``styles`` the three driver-style models of section 5.4 ("" = ``policy``), default
    :func:`default_styles`."""

    log = progress or Progress(False)
    t_start = time.time()
    folder = OutputDir(out, COMMAND, LEGACY)
    limit_blas_threads(1)
    model = parse_model_spec(policy)
    style_models = {}
    for spec in styles if styles is not None else default_styles(policy, model):
        m = model if spec == "" else parse_model_spec(spec)
        style_models[f"T{m.params.T:g} ({m.name})"] = m
    p = model.params
    idm_p = ex.idm_like(p)
    rl, idm = model.acceleration, ex.idm_follower(idm_p)
    if data_dir is not None and not Path(data_dir).is_dir():
        raise ValueError(f"data directory {data_dir} does not exist")
    root = Path(data_dir) if data_dir is not None else default_data_dir()
    platoons, skipped = measured_leaders(root) if root.is_dir() else ([], [f"no data directory {root}"])
    if crossval_json is not None and not Path(crossval_json).is_file():
        raise ValueError(f"crossval file {crossval_json} does not exist")
    if calibration_json is not None and not Path(calibration_json).is_file():
        raise ValueError(f"calibration file {calibration_json} does not exist")

    with folder.writing() as stage:
        return _run(model, p, idm_p, rl, idm, platoons, skipped, root, stage, quick, style_models, crossval_json, log,
                    t_start, ex, fg, Report, evaluate_gate, GateLimits, external_leader, follow, calibration_json)


def _run(model, p, idm_p, rl, idm, platoons, skipped, root, stage, quick, style_models, crossval_json, log, t_start,
         ex, fg, Report, evaluate_gate, GateLimits, external_leader, follow, calibration_json=None) -> dict:
    rep = Report(f"Validation of model '{model.name}' against section 5 of the paper")
    fig = lambda name: stage / name
    summary: dict = {"model": model.name, "params": p.to_dict(), "idm_params": idm_p.to_dict(), "quick": quick}
    collisions: dict[str, int] = {}
    rep.text(
        f"Model `{model.name}` (T = {p.T} s, g_min = {p.g_min} m, v_des = {p.v_des} m/s, b_comf = {p.b_comf} m/s^2). "
        f"IDM comparison: IDM with the same driver parameters {idm_p.to_dict()}, its acceleration clipped to "
        f"[-9, a_max] m/s^2. Every platoon first drives {ex.WARMUP_S:g} s behind its leader holding its initial speed, each "
        f"follower started at speed v_l(0), gap g_min + T v_l(0), acceleration 0, so that the profile finds each follower "
        f"settled in its own equilibrium (no model keeps g_min + T v exactly); the warm-up is not part of any statistic. "
        f"Followers are simulated with the training kinematics (0.1 s steps). Statistics cover each profile from its "
        f"first step (no start transient to drop) to its last, the same window for every vehicle, so a follower's "
        f"response to the leader's last seconds is partly cut off."
        + (" QUICK MODE: reduced sizes, numbers not representative." if quick else "")
    )
    rep.text(f"Data: {root}. {ATTRIBUTION}")
    if skipped:
        rep.text("Files not used: " + "; ".join(skipped))

    # ---- 5.1 external leader ---------------------------------------------------------------------------------
    log("5.1 external leader profile")
    rep.heading("5.1 Response to an external leading vehicle speed profile (paper Fig. manipulatedLeader)")
    lim = driver_limits(p, GateLimits(n_episodes=30 if quick else 300))  # as training and pack judge this driver
    gate = evaluate_gate(rl, p, lim, check_free=True)
    t, lv, ext, _ = gate_external_run(rl, p, lim)
    external_leader(t, lv, ext.speed[0], ext.gap[0], ext.accel[0], p, fig("fig_5_1_external_leader.png"),
                    title=f"{model.name}: external leader (paper Fig. manipulatedLeader)")
    rep.figure(fig("fig_5_1_external_leader.png"), "Follower behind the section 5.1 leader profile: speed, gap with g_min + vT, acceleration, jerk.")
    f = gate.figures
    rep.table(["quantity", "measured", "paper / target"], [
        ["peak deceleration approaching the standing leader (m/s^2)", f["approach_peak_decel"], f"~ b_comf = {p.b_comf:g} (gate <= {lim.approach_decel_max:.3g})"],
        ["standstill gap (m)", f["standstill_gap_m"], f"~ g_min = {p.g_min:g} (gate +- {lim.standstill_gap_tol_m:g})"],
        ["peak deceleration in the -9 m/s^2 emergency stop (m/s^2)", f["emergency_peak_decel"], f"~ 5 (gate <= {lim.emergency_decel_max:.3g})"],
        ["minimum gap (m)", f["external_min_gap_m"], "> 0"],
        ["max |v - v_des| with the leader faster than v_des (m/s)", f["fast_leader_speed_err"], f"0 (gate <= {lim.v_des_tol_mps:g})"],
        ["max |v - v_des| with no leader at all, once settled (m/s)", f["no_leader_speed_err"], f"0 (gate <= {lim.v_des_tol_mps:g})"],
        [f"collisions in {gate.limits['n_episodes']} training-like OU episodes", f["ou_collisions"], "0"],
    ])
    for k, name, detail in (
        ("approach_comfortable", "approach of the standing leader comfortable", f"peak deceleration {f['approach_peak_decel']:.2f} m/s^2 (<= {lim.approach_decel_max:.3g})"),
        ("standstill_gap", "standstill gap g_min +- 1 m", f"{f['standstill_gap_m']:.2f} m"),
        ("emergency_stop", f"emergency stop without collision, peak deceleration <= {lim.emergency_decel_max:.3g} m/s^2", f"min gap {f['external_min_gap_m']:.2f} m, peak deceleration {f['emergency_peak_decel']:.2f} m/s^2 (paper ~5)"),
        ("v_des_when_leader_fast", "v_des kept when the leader is faster", f"max |v - v_des| {f['fast_leader_speed_err']:.3f} m/s (<= {lim.v_des_tol_mps:g})"),
        ("v_des_without_leader", "v_des reached with no leader at all", f"max |v - v_des| {f['no_leader_speed_err']:.3f} m/s (<= {lim.v_des_tol_mps:g})"),
    ):
        rep.check(f"5.1 {name}", gate.checks[k], detail, "Fig. manipulatedLeader")
    collisions["5.1 external leader"] = int(f["external_min_gap_m"] <= 0)
    collisions["OU gate episodes"] = int(f["ou_collisions"])
    summary["external"] = f

    # ---- leader sets ------------------------------------------------------------------------------------------
    ou = ex.ou_leaders(10 if quick else 200, 300 if quick else 1200, seed=7)
    ngsim = ex.ngsim_leaders(platoons)
    oacc = ex.openacc_leaders(platoons, p.v_des, max_windows=4 if quick else None)
    if quick:
        ngsim = ex.LeaderSet(ngsim.name, ngsim.speed[:6], ngsim.valid[:6], ngsim.labels[:6], ngsim.measured_speed[:6], ngsim.shift_mps[:6])
    sets = {"OU": ou}
    for ls in (ngsim, oacc):
        if ls.speed.shape[0]:
            sets[ls.name] = ls
    log(f"platoons of 5 RL and 5 IDM followers behind {', '.join(f'{len(s.labels)} {k}' for k, s in sets.items())} leaders")
    runs = {(k, m): ex.run_platoon(fn, s, prm) for k, s in sets.items() for m, fn, prm in (("RL", rl, p), ("IDM", idm, idm_p))}
    for (k, m), r in runs.items():
        collisions[f"platoon {m} behind {k}"] = r.n_collisions
    var = {key: ex.accel_variance(r) for key, r in runs.items()}
    sstd = {key: ex.speed_std(r) for key, r in runs.items()}

    # ---- 5.2 / 5.3 string stability ---------------------------------------------------------------------------
    rep.heading("5.2 String stability behind OU leaders (paper Fig. AR1Kolonne, blue bars of Fig. VarAccComp)")
    r0 = runs[("OU", "RL")]
    fg.platoon_timeseries(r0.speeds()[:, 0], np.stack([tr.gap[0] for tr in r0.followers]), r0.accel()[:, 0], ou.valid[0],
                          fig("fig_5_2_ou_platoon.png"), f"{model.name}: five RL followers behind an OU leader (paper Fig. AR1Kolonne)",
                          accel_ylim=4.0)
    rep.figure(fig("fig_5_2_ou_platoon.png"), "Five RL followers behind a training-like OU leader (sigma = 3.847 m/s^1.5, clipped to [0, 16.6] m/s).")
    rep.heading("5.3 Response to real leader trajectories (paper Fig. PunzoKolonne, red bars of Fig. VarAccComp)", 2)
    rep.text(
        "Real leaders: NGSIM I-80 chains (the lead car of each six-car chain, 20-25 s, measured followers 2-6 beside the RL ones) "
        "and the OpenACC AstaZero leaders cut into 120 s windows. The AstaZero leaders drive 16-28 m/s, above the model's "
        f"v_des = {p.v_des} m/s, where a follower simply drives free at v_des and falls behind; each window is therefore shifted "
        f"down by a constant speed so that its maximum is {ex.SHIFT_TO_FRACTION_OF_V_DES} v_des. The shift keeps the leader's "
        "accelerations exactly, which is what string stability and TTC depend on, except where the shifted speed would be "
        "negative: it is clipped at 0, so in windows whose speed range exceeds that maximum the shifted leader stops and "
        "waits where the measured one slowed down. The measured followers are shifted alike."
    )
    if "NGSIM I-80" in sets:
        nl = sets["NGSIM I-80"]
        i = int(np.argmin([nl.speed[j][nl.valid[j]].min() for j in range(len(nl.labels))]))
        r = runs[("NGSIM I-80", "RL")]
        fg.platoon_timeseries(r.speeds()[:, i], np.stack([tr.gap[i] for tr in r.followers]), r.accel()[:, i], nl.valid[i],
                              fig("fig_5_3_ngsim_platoon.png"), f"{model.name}: RL platoon behind NGSIM lead car {nl.labels[i]}\n(dashed: measured followers; paper Fig. PunzoKolonne)", measured_speed=nl.measured_speed[i])
        rep.figure(fig("fig_5_3_ngsim_platoon.png"), f"Five RL followers behind the measured NGSIM lead car {nl.labels[i]} (the chain with the slowest leader); dashed: the first three measured followers.")
    oname = next((k for k in sets if k.startswith("OpenACC")), None)
    if oname:
        ol = sets[oname]
        i = int(np.argmax([np.std(ol.speed[j]) for j in range(len(ol.labels))]))
        r = runs[(oname, "RL")]
        fg.platoon_timeseries(r.speeds()[:, i], np.stack([tr.gap[i] for tr in r.followers]), r.accel()[:, i], ol.valid[i],
                              fig("fig_5_3_openacc_platoon.png"), f"{model.name}: OpenACC leader {ol.labels[i]}, shifted by -{ol.shift_mps[i]:.1f} m/s\n(dashed: measured follower, shifted alike)",
                              measured_speed=ol.measured_speed[i])
        rep.figure(fig("fig_5_3_openacc_platoon.png"), f"Five RL followers behind the OpenACC window with the most speed variation ({ol.labels[i]}).")

    groups = {f"RL behind {k}": np.nanmean(var[(k, "RL")], axis=1) for k in sets}
    meas = {k: ex.measured_accel_variance(s) for k, s in sets.items() if s.measured_speed}
    for k, mv in meas.items():
        if mv:
            n_pos = min(len(x) for x in mv)
            groups[f"measured, {k}"] = np.mean([x[:n_pos] for x in mv], axis=0)
    groups.update({f"IDM behind {k}": np.nanmean(var[(k, "IDM")], axis=1) for k in sets if k != "OU"})
    fg.variance_bars(groups, fig("fig_5_2_var_acc_comp.png"))
    rep.figure(fig("fig_5_2_var_acc_comp.png"), "Fig. VarAccComp: mean acceleration variance per platoon position (log scale). Measured: the real followers of the data (NGSIM: 5, OpenACC: 1).")
    rows = []
    for name, vals in groups.items():
        rows.append([name] + [f"{v:.3g}" for v in vals] + [""] * (6 - len(vals)))
    rep.table(["acceleration variance (m/s^2)^2", "leader", "F1", "F2", "F3", "F4", "F5"], rows)
    for k in sets:
        for m in ("RL", "IDM"):
            dec = ex.strictly_decreasing(var[(k, m)])
            summary.setdefault("variance_decreasing", {})[f"{m} {k}"] = [int(dec.sum()), int(dec.size)]
            worst = np.nanmax(np.diff(var[(k, m)], axis=0) / var[(k, m)][:-1], axis=0)
            j = int(np.argmax(worst))
            detail = (f"{dec.sum()}/{dec.size} platoons strictly decreasing; worst relative change from one position to the next "
                      f"{worst[j]:+.3f} ({sets[k].labels[j]})")
            if m == "RL":
                rep.check(f"acceleration variance strictly decreasing along every RL platoon behind {k}", bool(dec.all()), detail, "Fig. VarAccComp")
            else:
                rep.text(f"IDM, {k}: {detail}.")
    for k, mv in meas.items():
        if k == "OU" or not mv:
            continue
        m_first = np.array([x[1] for x in mv])
        rl_first = var[(k, "RL")][1]
        rep.text(f"{k}: first follower acceleration variance, RL {np.nanmean(rl_first):.3g} vs measured {m_first.mean():.3g} (m/s^2)^2 "
                 f"(RL lower in {(rl_first < m_first).sum()}/{m_first.size} platoons); the paper: RL followers drive more comfortably than the real drivers.")
        summary.setdefault("first_follower_variance", {})[k] = {"rl": float(np.nanmean(rl_first)), "measured": float(m_first.mean())}

    # ---- beyond: ratios -----------------------------------------------------------------------------------------
    rep.heading("Beyond the paper: string stability measured", 2)
    acc_ratio = {f"{m} {k}": np.sqrt(var[(k, m)][1:] / var[(k, m)][:-1]) for k in sets for m in ("RL", "IDM")}
    spd_ratio = {f"{m} {k}": sstd[(k, m)][1:] / sstd[(k, m)][:-1] for k in sets for m in ("RL", "IDM")}
    fg.ratio_boxes(acc_ratio, fig("fig_beyond_accel_std_ratio.png"), "std(a) of follower k+1 / follower k")
    fg.ratio_boxes(spd_ratio, fig("fig_beyond_speed_std_ratio.png"), "speed perturbation std, k+1 / k")
    rep.figure(fig("fig_beyond_accel_std_ratio.png"), "Ratio of acceleration std of follower k+1 to follower k (k = 0: the leader), over all platoons; below 1: attenuated.")
    rep.figure(fig("fig_beyond_speed_std_ratio.png"), "Ratio of the speed-perturbation amplitude (std of speed about its mean) of follower k+1 to follower k.")
    rows = []
    for name, a in acc_ratio.items():
        s = spd_ratio[name]
        rows.append([name] + [f"{np.nanmedian(a[k]):.3f} / {np.nanmax(a[k]):.3f}" for k in range(a.shape[0])]
                    + [f"{np.nanmax(s):.3f}"])
    rep.table(["model, leaders", "F1/L median/max", "F2/F1", "F3/F2", "F4/F3", "F5/F4", "speed ratio max (all k)"], rows)
    summary["accel_std_ratio_max"] = {n: float(np.nanmax(a)) for n, a in acc_ratio.items()}
    summary["speed_std_ratio_max"] = {n: float(np.nanmax(s)) for n, s in spd_ratio.items()}
    rl_spd = max(float(np.nanmax(s)) for n, s in spd_ratio.items() if n.startswith("RL"))
    rep.check("(beyond) speed-perturbation amplitude ratio <= 1 for every k and every RL platoon", rl_spd <= 1.0,
              f"max ratio {rl_spd:.3f}")

    log("frequency response |G(f)|")
    freqs = np.geomspace(0.01, 0.5, 5 if quick else 14)
    fr = {"RL": ex.frequency_response(rl, p, freqs), "IDM": ex.frequency_response(idm, idm_p, freqs)}
    fg.gain_plot(fr, fig("fig_beyond_gain.png"))
    rep.figure(fig("fig_beyond_gain.png"), "|G(f)|: amplitude of the follower's speed over that of a sinusoidal leader speed v0 + 1 m/s sin(2 pi f t), after 60 s of transient.")
    rep.table(["frequency (Hz)"] + [f"{x:.3g}" for x in freqs],
              [[f"{m}, v0={v0:g}"] + [f"{g:.3f}" for g in r.gain[j]] for m, r in fr.items() for j, v0 in enumerate(r.base_speed_mps)])
    for m, r in fr.items():
        collisions[f"frequency response {m}"] = r.collisions
    summary["gain_max"] = {m: float(r.gain.max()) for m, r in fr.items()}
    rep.check("(beyond) RL |G(f)| <= 1 at every tested frequency (string stable)", float(fr["RL"].gain.max()) <= 1.0,
              f"max |G| RL {fr['RL'].gain.max():.3f} at {freqs[np.argmax(fr['RL'].gain.max(axis=0))]:.3g} Hz; IDM {fr['IDM'].gain.max():.3f}")

    log("steady following behind constant-speed leaders")
    speeds = np.arange(1.0, 0.95 * p.v_des, 1.0 if not quick else 4.0)
    ss = {"RL": ex.steady_following(rl, p, speeds), "IDM": ex.steady_following(idm, idm_p, speeds)}
    rep.text("Steady following: one follower behind a leader at constant speed, started at g_min + T v; after 60 s the "
             "acceleration should be constant (std 0) and the gap at the model's equilibrium. A non-zero std is a "
             "self-sustained oscillation (limit cycle), which no leader causes.")
    rep.table(["leader speed (m/s)"] + [f"{v:g}" for v in speeds],
              [[f"{m} accel. std (m/s^2)"] + [f"{x:.3f}" for x in r.accel_std] for m, r in ss.items()]
              + [[f"{m} mean gap (m)"] + [f"{x:.1f}" for x in r.mean_gap_m] for m, r in ss.items()])
    for m, r in ss.items():
        collisions[f"steady following {m}"] = r.collisions
    osc = ss["RL"].accel_std > 0.05
    rep.check("(beyond) RL settles behind every constant-speed leader (accel. std < 0.05 m/s^2 after 60 s)", not osc.any(),
              (f"self-sustained oscillation at {', '.join(f'{v:g}' for v in speeds[osc])} m/s (accel. std up to "
               f"{ss['RL'].accel_std.max():.2f} m/s^2)") if osc.any() else f"max accel. std {ss['RL'].accel_std.max():.3f} m/s^2")
    summary["steady_accel_std_max"] = {m: float(r.accel_std.max()) for m, r in ss.items()}

    # ---- 5.4 styles ---------------------------------------------------------------------------------------------
    log("5.4 driver styles")
    rep.heading("5.4 Response of different driver characteristics (paper Fig. differentT)", 2)
    real = [k for k in sets if k != "OU"]
    if not real:
        rep.check("5.4 driver styles keep their T", None, "skipped: no real leader data", "Fig. differentT")
    else:
        ls = sets[real[-1]]
        i = int(np.argmax([np.std(ls.speed[j]) for j in range(len(ls.labels))]))
        n_t = int(ls.valid[i].sum())
        lx = np.concatenate([[0.0], np.cumsum(0.5 * (ls.speed[i, 1:n_t] + ls.speed[i, : n_t - 1]) * p.dt)])
        curves, rows = {}, []
        for name, m in style_models.items():
            mp = m.params
            tr = follow(m.acceleration, lx[None], ls.speed[i : i + 1, :n_t], ls.speed[i, :1], mp.g_min + mp.T * ls.speed[i, :1])
            curves[name] = (tr.speed[0], tr.gap[0], tr.accel[0], ex.actual_time_gap(tr, 0, mp), mp.T)
            pooled = {k: ex.pooled_time_gap(ex.run_platoon(m.acceleration, sets[k], mp, 1), mp) for k in real}
            tg_all = np.nanmean(list(pooled.values()))
            rows.append([name, mp.T] + [f"{v:.3f}" for v in pooled.values()] + [f"{np.var(tr.accel[0, 20:]):.3g}"])
            rep.check(f"5.4 {name}: mean time gap behind real leaders within 20 % of T", time_gap_within(tg_all, mp.T, 0.2),
                      f"{', '.join(f'{k} {v:.3f} s' for k, v in pooled.items())} (T = {mp.T} s)", "Fig. differentT")
        fg.styles_plot(np.arange(n_t) * p.dt, ls.speed[i, :n_t], curves, fig("fig_5_4_styles.png"),
                       f"driver styles behind {ls.labels[i]} (paper Fig. differentT)")
        rep.figure(fig("fig_5_4_styles.png"), f"The three styles behind the same real leader ({ls.labels[i]}), each from its own equilibrium; bottom: actual time gap (g - g_min)/v.")
        rep.table(["style", "T (s)"] + [f"mean (g-g_min)/v, {k}" for k in real] + ["accel. variance, this leader"], rows)
        # the time gap each style settles at behind a constant-speed leader, per speed (the means above pool speeds)
        v_ss = np.array([3.0, 5.0, 7.0, 9.0, 11.0, 13.0])
        steady = {name: ex.steady_following(m.acceleration, m.params, v_ss[v_ss < m.params.v_des], settle_s=120.0, measure_s=30.0)
                  for name, m in style_models.items()}
        rep.text("Equilibrium time gap (g - g_min)/v of each style behind a leader at constant speed (after 120 s, "
                 "from g_min + T v): the policies hold T at some speeds and not at others.")
        rep.table(["style", "T (s)"] + [f"v = {v:g} m/s" for v in v_ss],
                  [[name, m.params.T, *(f"{(g - m.params.g_min) / v:.2f}" for v, g in zip(st.speed_mps, st.mean_gap_m)),
                    *["-"] * (v_ss.size - st.speed_mps.size)]  # speeds at or above the style's v_des
                   for (name, m), st in zip(style_models.items(), steady.values())])
        for name, st in steady.items():
            collisions[f"steady following {name}"] = st.collisions
        summary["style_steady_time_gap"] = {name: dict(zip(map(float, st.speed_mps), map(float, (st.mean_gap_m - m.params.g_min) / st.speed_mps)))
                                            for (name, m), st in zip(style_models.items(), steady.values())}
        # the paper (abstract): string stable for every parameterisation of the reward; the gate's measure
        # (gate.string_gain: its base speeds) over this report's frequencies

        gain_lim = GateLimits()
        gain_v0 = gain_lim.gain_speeds_mps
        gains = {name: string_gain(m.acceleration, m.params, gain_lim, freqs) for name, m in style_models.items()}
        rep.table(["style"] + [f"max |G|, v0 = {v:g} m/s" for v in gain_v0] + ["at f (Hz)"],
                  [[name, *(f"{x:.3f}" for x in fr.gain.max(axis=1)), *["-"] * (len(gain_v0) - fr.base_speed_mps.size),
                    f"{freqs[np.argmax(fr.gain.max(axis=0))]:.3g}"]
                   for name, fr in gains.items()])
        for name, fr in gains.items():
            collisions[f"frequency response {name}"] = fr.collisions
        summary["style_gain_max"] = {name: float(fr.gain.max()) for name, fr in gains.items()}
        all_stable = all(fr.gain.max() <= 1.0 for fr in gains.values())
        rep.check(f"5.4 every driver style string stable: |G(f)| <= 1 (0.01-0.5 Hz, v0 {'/'.join(f'{v:g}' for v in gain_v0)} m/s)", all_stable,
                  "max |G| " + ", ".join(f"{name} {fr.gain.max():.3f}" for name, fr in gains.items()), "abstract")
        # platoons of the three styles in every order (the paper: accelerations decrease along the platoon)
        if len(style_models) < 3:
            rep.check("5.4 mixed-style platoons (all 6 orders): acceleration variance strictly decreasing", None,
                      f"skipped: only {len(style_models)} distinct style model(s)", "section 5.4 text")
            style_models = {}
        ok, total = 0, 0
        crashes = 0
        for order in itertools.permutations(style_models.values()) if style_models else ():
            for k in real:
                r = ex.run_mixed_platoon([(m.acceleration, m.params) for m in order], sets[k])
                crashes += r.n_collisions
                dec = ex.strictly_decreasing(ex.accel_variance(r))
                ok, total = ok + int(dec.sum()), total + dec.size
        if style_models:
            collisions["style platoons (all orders)"] = crashes
            rep.check("5.4 mixed-style platoons (all 6 orders): acceleration variance strictly decreasing", ok == total,
                      f"{ok}/{total} platoons", "section 5.4 text")

    # ---- 5.6 TTC ----------------------------------------------------------------------------------------------
    log("5.6 time-to-collision")
    rep.heading("5.6 Time-to-collision comparison with the IDM (paper Figs. DistributionTTC, TTC_CaseStudy)", 2)
    if real:
        ttc = {m: np.concatenate([runs[(k, m)].ttc(1).ravel() for k in real]) for m in ("RL", "IDM")}
        n_leaders = sum(len(sets[k].labels) for k in real)
        fg.ttc_histogram({f"{m} ({model.name if m == 'RL' else 'default-parameter IDM'})": x for m, x in ttc.items()}, fig("fig_5_6_ttc_distribution.png"))
        rep.figure(fig("fig_5_6_ttc_distribution.png"), f"Distribution of TTC at every closing step of the first follower behind {n_leaders} real leaders (paper: 15 Napoli leaders).")
        mins = {m: float(np.min(x)) for m, x in ttc.items()}
        all_pos = {m: min(float(runs[(k, m)].ttc(j).min()) for k in real for j in range(1, 6)) for m in ("RL", "IDM")}
        rep.table(["", "RL", "IDM", "paper RL / IDM"], [
            ["min TTC, first follower (s)", mins["RL"], mins["IDM"], "1.99 / 2.04"],
            ["min TTC, any of the 5 followers (s)", all_pos["RL"], all_pos["IDM"], ""],
            ["share of closing steps with TTC < 4 s", float(np.mean(ttc["RL"][np.isfinite(ttc["RL"])] < 4)),
             float(np.mean(ttc["IDM"][np.isfinite(ttc["IDM"])] < 4)), ""],
        ])
        rep.check(f"RL minimum TTC >= {TTC_TARGET_S} s on the real leaders", mins["RL"] >= TTC_TARGET_S,
                  f"RL {mins['RL']:.2f} s, IDM {mins['IDM']:.2f} s over {n_leaders} leaders", "paper: 1.99 s")
        summary["min_ttc_s"] = mins
        # case study: the leader with the RL's lowest TTC
        best = min((float(runs[(k, "RL")].ttc(1)[j].min()), k, j) for k in real for j in range(len(sets[k].labels)))
        _, k, j = best
        s = sets[k]
        n_t = int(s.valid[j].sum())
        case = {}
        for m in ("RL", "IDM"):
            tr = runs[(k, m)].followers[0]
            case[f"{m}"] = (tr.speed[j, :n_t], tr.gap[j, :n_t], runs[(k, m)].ttc(1)[j, :n_t])
        fg.ttc_case(np.arange(n_t) * p.dt, s.speed[j, :n_t], case, fig("fig_5_6_ttc_case.png"),
                    f"lowest-TTC case of the RL follower: {s.labels[j]} (green: IDM TTC < 2.5 s)")
        lead_dec = float(-np.min(np.diff(s.speed[j, :n_t])) / p.dt)
        rep.figure(fig("fig_5_6_ttc_case.png"), f"Case study: the real leader with the RL follower's lowest TTC ({s.labels[j]}; leader's peak deceleration {lead_dec:.1f} m/s^2).")
    else:
        rep.check(f"RL minimum TTC >= {TTC_TARGET_S} s on the real leaders", None, f"skipped: no real leader data under {root}", "paper: 1.99 s")

    # ---- 5.5 cross validation -----------------------------------------------------------------------------------
    rep.heading("5.5 Cross validation with the IDM (paper Tables 4 and 5, Fig. IDMvsRL)", 2)
    _crossval_section(rep, platoons, crossval_json, quick, log, stage, summary, model)
    if calibration_json is not None:
        rep.heading("Beyond the paper: calibration without retraining (style-conditioned RL model vs IDM)", 2)
        summary["calibration"] = report_calibration(rep, json.loads(Path(calibration_json).read_text()), Path(calibration_json))

    # ---- stress suite ---------------------------------------------------------------------------------------------
    log("safety stress suite")

    rep.heading("Beyond the paper: safety stress suite (`python -m sumo_rlcf.stress`)", 2)
    rep.text("Adversarial leaders: emergency stops at -9 m/s^2 from every speed and 0.25-1.5 x the equilibrium gap, cut-ins "
             "1-20 m ahead at 0-100 % of the follower's speed (holding speed or braking at -3 m/s^2), a standing leader "
             "approached at v_des and 1.2 v_des, OU leaders with 1.5-3 x the training sigma. Avoidable: an oracle braking at "
             f"-9 m/s^2 from the first step the danger is visible does not collide; clearly avoidable: it keeps >= {CLEAR_MARGIN_M:g} m. "
             "RL is the model as shipped, with the emergency brake (beyond the paper, `sumo_rlcf.core.safety.emergency_brake`: "
             "-9 m/s^2 once the deceleration required to stop 0.5 m short reaches 7 m/s^2); RL-policies the paper's two policies alone.")
    st = run_stress(model, quick)
    rep.table(["family", "model", "scenarios", "collisions", "avoidable", "coll. avoidable", "coll. clearly avoidable",
               "min gap (m, avoidable)", "min TTC (s, avoidable)", "worst avoidable case"],
              [[r.family, r.model, r.n, r.collisions, r.avoidable, r.collisions_avoidable, r.collisions_clear, r.min_gap_m,
                r.min_ttc_s, r.worst] for r in st])
    n_rl = sum(r.n for r in st if r.model == "RL")
    bad = sum(r.collisions_avoidable for r in st if r.model == "RL")
    rep.check("(stress) no RL collision where -9 m/s^2 braking avoids it", bad == 0, f"{bad} avoidable collisions in {n_rl} scenarios "
              f"({sum(r.collisions_clear for r in st if r.model == 'RL')} clearly avoidable; the policies alone: "
              f"{sum(r.collisions_avoidable for r in st if r.model == 'RL-policies')})")
    summary["stress"] = [vars(r) for r in st]

    # ---- totals -------------------------------------------------------------------------------------------------
    rep.heading("Collisions in every experiment", 2)
    rep.table(["experiment", "collisions"], [[k, v] for k, v in collisions.items()])
    rl_coll = sum(v for k, v in collisions.items() if "IDM" not in k)
    rep.check("crash-free everywhere (RL)", rl_coll == 0, f"{rl_coll} RL collisions in the {len(collisions)} experiments above (IDM rows for reference; the stress suite has its own target)")
    summary["collisions"] = collisions
    elapsed = time.time() - t_start
    rep.check(f"whole validation within {RUNTIME_TARGET_S:.0f} s", elapsed <= RUNTIME_TARGET_S, f"{elapsed:.0f} s on this machine" + (" (quick mode)" if quick else ""))
    summary["elapsed_s"] = elapsed
    summary["checks"] = {c.name: c.mark for c in rep.checks}
    rep.write(stage)
    (stage / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    log(f"done in {elapsed:.0f} s")
    return summary


def _crossval_section(rep, platoons, crossval_json, quick, log, stage, summary, model=None) -> None:
    """Section 5.5: from a crossval.json if given; else calibrate the IDM to each human-driven OpenACC follower and
    report, per lap, the reward optimum's SSE(ln g) (``eval.crossval.reward_optimum_sse``) and, for a style-conditioned
    ``model``, Table 5 with the model driving with the calibrated parameters as its style (``eval.crossval.cross_compare``)."""

    if crossval_json is not None:
        cv = json.loads(Path(crossval_json).read_text())

        report_crossval(rep, cv, Path(crossval_json).parent, stage)
        summary["crossval"] = cv
        return
    human = sorted((pl for pl in platoons if pl.name in HUMAN_DRIVEN_OPENACC), key=lambda pl: HUMAN_DRIVEN_OPENACC.index(pl.name))
    if not human:
        rep.check("IDM calibration to the human-driven OpenACC follower", None, "skipped: human-driven OpenACC files absent")
        return
    styled = model.model if isinstance(model, FixedStyle) else model if isinstance(model, StyledModel) else None
    laps = [human[0].window(0.0, 200.0)] if quick else human
    rows, cals, compared, reasons, figs = [], {}, {}, [], []
    for pl in laps:
        log(f"calibrating IDM to {pl.name} ({pl.time.size} steps)")
        cal = calibrate_idm(pl, n_starts=1 if quick else 2, n_screen=16 if quick else 48, maxiter=5 if quick else 30,
                            progress=log, generations=0 if quick else None)
        sp = scoring_params(cal.params)
        cals[pl.name] = {**cal.to_dict(), "sse_ln_gap_reward_optimum": reward_optimum_sse(sp, pl),
                         "sse_ln_gap_time_gap_band": time_gap_band_sse(sp, pl)}
        row = [pl.name, *(getattr(cal.params, k) for k in CALIBRATED), cal.sse_ln_gap,
               cals[pl.name]["sse_ln_gap_reward_optimum"], cals[pl.name]["sse_ln_gap_time_gap_band"]]
        if styled is not None:
            outside = outside_trained_range(styled, cal.params)
            if outside:
                reasons.append(f"{pl.name}: {', '.join(outside)} (the model's trained range)")
                row += [", ".join(outside), "-", "-"]
            else:
                res = cross_compare(styled, cal.params, pl)
                trs = res.pop("_trajectories")
                compared[pl.name] = res
                figs.append((pl, trs))
                row += [res["sse_ln_gap"]["rl"], res["accumulated_reward"]["rl"], res["accumulated_reward"]["idm"]]
        rows.append(row)
    rep.text("IDM calibrated to the human-driven follower of each lap by minimising SSE(ln g), "
             + ("L-BFGS-B from the best of a random screen (quick mode: first 200 s of the first lap only, 5 iterations)." if quick
                else "differential evolution, then L-BFGS-B from its best and the best of a random screen.")
             + " The reward optimum is a follower that always keeps the gap the paper's reward pays most for, g_min + v T "
             "with the calibrated parameters, at the measured follower's speed. It is a reference, not a bound: an agent "
             "that does what its reward asks keeps gaps near it, one that misses its reward can land anywhere; where it "
             "lies far above the IDM's SSE(ln g), earning more of that reward moves an agent away from the measured gaps. "
             "The last column is a bound: the lowest SSE(ln g) any follower can score while its time gap (g - g_min)/v stays "
             "within 20 % of T (the gate's tolerance) at every step the measured follower drives faster than 5 m/s "
             "(`crossval.time_gap_band_sse`: each measured gap clipped into that band).")
    head = ["lap", "T (s)", "g_min (m)", "a_max (m/s^2)", "b_comf (m/s^2)", "v_des (m/s)", "IDM SSE(ln g)", "reward optimum SSE(ln g)",
            "lowest SSE(ln g), time gap T +- 20 %"]
    if styled is not None:
        head += [f"{styled.name} SSE(ln g)", f"{styled.name} accumulated reward", "IDM accumulated reward"]
    rep.table(head, rows)
    rep.text("Paper (Napoli): T 0.83 s, g_min 4.90 m, a_max 4.32, b_comf 2.34 m/s^2, v_des 33.73 m/s; Table 5: SSE(ln g) "
             "RL 389.10 vs IDM 418.05, accumulated reward 6.86e3 vs 6.73e3.")
    first = next(iter(cals.values()))
    summary["idm_calibration"] = first
    summary["idm_calibrations"] = cals
    if styled is None:
        rep.check("RL SSE(ln g) below IDM's and RL accumulated reward above IDM's (calibrated parameters)", None,
                  "not evaluated here: needs an RL agent trained with the calibrated parameters; run "
                  f"`python -m sumo_rlcf.crossval --data {laps[0].meta.get('source', laps[0].name)} --out runs/crossval` and pass "
                  "`--crossval runs/crossval/crossval.json`", "Table 5: 389.10 vs 418.05")
        return
    summary["crossval_styled"] = compared

    for pl, trs in figs:
        name = f"fig_5_5_crossval_{pl.name}.png"
        fg.crossval_plot(pl.time - pl.time[0], pl.leader_speed, pl.speed[1], pl.gap[0],
                         {f"{styled.name} (calibrated parameters as its style)": (trs["rl"].speed[0], trs["rl"].gap[0]),
                          "IDM (calibrated)": (trs["idm"].speed[0], trs["idm"].gap[0])},
                         stage / name, f"{pl.name}: {styled.name} and IDM with the calibrated parameters vs the measured follower (paper Fig. IDMvsRL)")
        rep.figure(stage / name, f"Fig. IDMvsRL on {pl.name}: measured follower, {styled.name} and IDM with the calibrated parameters.")
    for name, key, better in (("RL SSE(ln g) below IDM's", "sse_ln_gap", lambda r, i: r < i),
                              ("RL accumulated reward above IDM's", "accumulated_reward", lambda r, i: r > i)):
        label = f"{name} (calibrated parameters as the style of {styled.name})"
        if not compared:
            rep.check(label, None, "skipped: " + "; ".join(reasons), "Table 5")
            continue
        ok = all(better(r[key]["rl"], r[key]["idm"]) for r in compared.values())
        detail = "; ".join(f"{lap}: RL {r[key]['rl']:.2f}, IDM {r[key]['idm']:.2f}" for lap, r in compared.items())
        rep.check(label, ok, detail + ("" if not reasons else "; not evaluated: " + "; ".join(reasons)), "Table 5")


def default_styles(policy: str, model) -> tuple[str, str, str]:
    """The section 5.4 styles when none are given: for a style-conditioned model the same model at T = 1.0 and
    2.0 s (beside ``policy`` itself), else the shipped fixed-parameter ``T1.0`` and ``T2.0``."""

    if isinstance(model, (StyledModel, FixedStyle)):
        base = policy.split(":", 1)[0]
        fixed = model.style if isinstance(model, FixedStyle) else {}
        rest = "".join(f":{k}={v:g}" for k, v in fixed.items() if k != "T")
        return (f"{base}{rest}:T=1.0", "", f"{base}{rest}:T=2.0")
    return ("T1.0", "", "T2.0")


