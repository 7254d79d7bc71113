"""The figures of the evaluation and of training: the section 5.1 scenario, the learning curve, the validation
experiments, the styled check (matplotlib imported lazily through ``sumo_rlcf.util.plotting``; Agg backend)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from sumo_rlcf.core.dynamics import DT_S
from sumo_rlcf.util.plotting import pyplot, save_figure

FOLLOWER_COLORS = ["C0", "C1", "C2", "C3", "C4", "C5"]


def platoon_timeseries(speeds: np.ndarray, gaps: np.ndarray, accels: np.ndarray, valid: np.ndarray, path: Path,
                       title: str, measured_speed: np.ndarray | None = None, accel_ylim: float | None = None) -> None:
    """Fig. AR1Kolonne / PunzoKolonne: speed, gap and acceleration of the leader and each follower.

    ``speeds`` (n_pos, T) leader first, ``gaps`` (n_followers, T), ``accels`` (n_pos, T-1);
    ``measured_speed`` (n_measured, T) drawn dashed where the data has followers."""
    plt = pyplot()
    n_t = int(valid.sum())
    t = np.arange(n_t) * DT_S
    fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    axs[0].plot(t, speeds[0, :n_t], color="k", lw=1.2, label="leader")
    for k in range(1, speeds.shape[0]):
        axs[0].plot(t, speeds[k, :n_t], color=FOLLOWER_COLORS[(k - 1) % 6], lw=1, label=f"RL follower {k}")
    if measured_speed is not None:
        for k in range(min(3, measured_speed.shape[0])):
            axs[0].plot(t, measured_speed[k, :n_t], color=FOLLOWER_COLORS[k], lw=0.8, ls="--",
                        label=f"measured follower {k + 1}")
    axs[0].set_ylabel("speed (m/s)")
    axs[0].legend(fontsize=7, ncol=3, loc="best")
    for k in range(gaps.shape[0]):
        axs[1].plot(t, gaps[k, :n_t], color=FOLLOWER_COLORS[k % 6], lw=1)
    axs[1].set_ylabel("gap (m)")
    axs[2].plot(t[1:], accels[0, : n_t - 1], color="0.6", lw=0.6, label="leader")
    for k in range(1, accels.shape[0]):
        axs[2].plot(t[1:], accels[k, : n_t - 1], color=FOLLOWER_COLORS[(k - 1) % 6], lw=1)
    if accel_ylim:
        axs[2].set_ylim(-accel_ylim, accel_ylim)
        axs[2].text(0.01, 0.02, f"axis clipped at $\\pm${accel_ylim:g} m/s$^2$ (leader exceeds it)",
                    transform=axs[2].transAxes, fontsize=7)
    axs[2].set_ylabel("accel. (m/s$^2$)")
    axs[2].set_xlabel("time (s)")
    for ax in axs:
        ax.grid(alpha=0.3)
    axs[0].set_title(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def variance_bars(groups: dict[str, np.ndarray], path: Path, ylabel: str = "acceleration variance ((m/s$^2$)$^2$)") -> None:
    """Fig. VarAccComp: mean acceleration variance per platoon position, one bar colour per leader kind."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 4.5))
    colors = ["C0", "C3", "C1", "0.5", "C2", "C4", "C9", "C6"]
    width = 0.8 / max(len(groups), 1)
    for i, (name, vals) in enumerate(groups.items()):
        x = np.arange(len(vals)) + (i - (len(groups) - 1) / 2) * width
        ax.bar(x, vals, width, color=colors[i % len(colors)], label=name)
    n_pos = max(len(v) for v in groups.values())
    ax.set_xticks(range(n_pos), ["leader"] + [f"follower {k}" for k in range(1, n_pos)])
    ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    ax.set_title("acceleration variance along the platoon (log scale)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def ratio_boxes(ratios: dict[str, np.ndarray], path: Path, ylabel: str) -> None:
    """Ratios of follower k+1 to follower k (k = 0: leader), one box per (model, leader kind) and k."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 4.5))
    names = list(ratios)
    n_k = max(r.shape[0] for r in ratios.values())
    width = 0.8 / len(names)
    for i, name in enumerate(names):
        r = ratios[name]
        pos = np.arange(r.shape[0]) + (i - (len(names) - 1) / 2) * width
        data = [row[np.isfinite(row)] for row in r]
        bp = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True, showfliers=True,
                        flierprops={"markersize": 2})
        for b in bp["boxes"]:
            b.set_facecolor(f"C{i}")
            b.set_alpha(0.6)
        ax.plot([], [], color=f"C{i}", lw=6, alpha=0.6, label=name)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xticks(range(n_k), [("F1/leader" if k == 0 else f"F{k + 1}/F{k}") for k in range(n_k)])
    ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    save_figure(fig, path)


def gain_plot(responses: dict[str, object], path: Path) -> None:
    """|G(f)| of the follower speed to a sinusoidal leader speed, per model and base speed."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    styles = ["-", "--", ":"]
    for i, (name, fr) in enumerate(responses.items()):
        for j, v0 in enumerate(fr.base_speed_mps):
            ax.semilogx(fr.freq_hz, fr.gain[j], color=f"C{i}", ls=styles[j % 3], marker="o", ms=3,
                        label=f"{name}, $v_0$ = {v0:g} m/s")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("leader speed oscillation frequency (Hz)")
    ax.set_ylabel("|G| = follower / leader speed amplitude")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    save_figure(fig, path)


def styles_plot(t: np.ndarray, leader_speed: np.ndarray, runs: dict[str, tuple], path: Path, title: str) -> None:
    """Fig. differentT: speed, gap, acceleration and actual time gap (g - g_min)/v of each style.

    ``runs``: name -> (speed, gap, accel, time_gap, T)."""
    plt = pyplot()
    fig, axs = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    axs[0].plot(t, leader_speed, color="k", lw=1.2, label="leader")
    for i, (name, (v, g, a, tg, T)) in enumerate(runs.items()):
        c = f"C{i}"
        axs[0].plot(t, v, color=c, lw=1, label=name)
        axs[1].plot(t, g, color=c, lw=1)
        axs[2].plot(t[1:], a[1:], color=c, lw=1)
        axs[3].plot(t, tg, color=c, lw=1)
        axs[3].axhline(T, color=c, ls=":", lw=1)
    axs[0].set_ylabel("speed (m/s)")
    axs[0].legend(fontsize=8)
    axs[1].set_ylabel("gap (m)")
    axs[2].set_ylabel("accel. (m/s$^2$)")
    axs[3].set_ylabel("$(g - g_{min})/v$ (s)")
    axs[3].set_ylim(0, 4)
    axs[3].set_xlabel("time (s)")
    axs[3].text(0.01, 0.9, "dotted: each style's T; shown where v > 1 m/s", transform=axs[3].transAxes, fontsize=7)
    for ax in axs:
        ax.grid(alpha=0.3)
    axs[0].set_title(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def ttc_histogram(ttc: dict[str, np.ndarray], path: Path, t_max: float = 30.0) -> None:
    """Fig. DistributionTTC: TTC at every closing step, per model (values above ``t_max`` not drawn)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    bins = np.linspace(0.0, t_max, 61)
    for i, (name, x) in enumerate(ttc.items()):
        x = x[np.isfinite(x)]
        ax.hist(x[x <= t_max], bins=bins, alpha=0.55, color=f"C{i}", label=f"{name}: min {x.min():.2f} s" if x.size else name)
    ax.set_yscale("log")
    ax.set_xlabel("time-to-collision (s)")
    ax.set_ylabel("steps")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def ttc_case(t: np.ndarray, leader_speed: np.ndarray, runs: dict[str, tuple], path: Path, title: str,
             mark_below_s: float = 2.5) -> None:
    """Fig. TTC_CaseStudy: speed, gap and TTC of each model behind one leader; steps with the IDM's
    (else the first model's) TTC below ``mark_below_s`` shaded green. ``runs``: name -> (speed, gap, ttc)."""
    plt = pyplot()
    fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    axs[0].plot(t, leader_speed, color="k", lw=1.2, label="leader")
    for i, (name, (v, g, ttc)) in enumerate(runs.items()):
        axs[0].plot(t, v, color=f"C{i}", lw=1, label=name)
        axs[1].plot(t, g, color=f"C{i}", lw=1)
        axs[2].plot(t, np.where(np.isfinite(ttc), ttc, np.nan), color=f"C{i}", lw=1, marker=".", ms=2)
    mark = next((r for n, r in runs.items() if "IDM" in n), next(iter(runs.values())))[2] < mark_below_s
    for ax in axs:
        ax.fill_between(t, 0, 1, where=mark, color="C2", alpha=0.25, transform=ax.get_xaxis_transform(), lw=0)
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("speed (m/s)")
    axs[0].legend(fontsize=8)
    axs[1].set_ylabel("gap (m)")
    axs[2].set_ylabel("TTC (s)")
    axs[2].set_ylim(0, 15)
    axs[2].set_xlabel("time (s)")
    axs[0].set_title(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def crossval_plot(t: np.ndarray, leader_speed: np.ndarray, data_speed: np.ndarray, data_gap: np.ndarray,
                  runs: dict[str, tuple], path: Path, title: str) -> None:
    """Fig. IDMvsRL: measured follower against the calibrated models. ``runs``: name -> (speed, gap)."""
    plt = pyplot()
    fig, axs = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    axs[0].plot(t, leader_speed, color="k", lw=1, label="leader")
    axs[0].plot(t, data_speed, color="0.5", lw=1, label="measured follower")
    axs[1].plot(t, data_gap, color="0.5", lw=1, label="measured follower")
    for i, (name, (v, g)) in enumerate(runs.items()):
        axs[0].plot(t, v, color=f"C{i}", lw=0.9, label=name)
        axs[1].plot(t, g, color=f"C{i}", lw=0.9, label=name)
    axs[0].set_ylabel("speed (m/s)")
    axs[1].set_ylabel("gap (m)")
    axs[1].set_yscale("log")
    axs[1].set_xlabel("time (s)")
    axs[0].legend(fontsize=8)
    for ax in axs:
        ax.grid(alpha=0.3)
    axs[0].set_title(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def trailing_mean(x: np.ndarray, window: int = 30) -> np.ndarray:
    """Asymmetric (trailing) moving average: mean of the last ``window`` values up to each point."""
    x = np.asarray(x, dtype=float)
    c = np.concatenate([[0.0], np.cumsum(x)])
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def learning_curve(episode_returns: list[float], path: Path, window: int = 30) -> None:
    """Episode returns and their trailing 30-episode average (as the paper's Fig. TrainingReward)."""
    plt = pyplot()
    r = np.asarray(episode_returns, dtype=float)
    fig, ax = plt.subplots(figsize=(8, 4))
    if r.size:
        ep = np.arange(1, r.size + 1)
        ax.plot(ep, r, color="0.75", lw=0.5, label="episode return")
        ax.plot(ep, trailing_mean(r, window), color="C0", lw=1.5, label=f"mean of last {window} episodes")
        lo, hi = np.percentile(r, [1, 100])
        ax.set_ylim(lo - 0.05 * (hi - lo + 1), hi + 0.05 * (hi - lo + 1))
        ax.legend(loc="lower right")
    else:
        ax.text(0.5, 0.5, "no episode finished", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("training episode")
    ax.set_ylabel("accumulated reward")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = Path(path).with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def external_leader(time_s: np.ndarray, leader_speed: np.ndarray, speed: np.ndarray, gap: np.ndarray,
                    accel: np.ndarray, params, path: Path, title: str = "") -> None:
    """The section 5.1 scenario (Fig. manipulatedLeader): speeds, gap with g_min + vT, acceleration, jerk."""
    plt = pyplot()
    fig, axs = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    axs[0].plot(time_s, leader_speed, color="0.4", label="leader")
    axs[0].plot(time_s, speed, color="C0", label="RL follower")
    axs[0].axhline(params.v_des, color="C2", ls=":", label="$v_{des}$")
    axs[0].set_ylabel("speed (m/s)")
    axs[0].legend(loc="upper left", fontsize=8)
    axs[1].plot(time_s, gap, color="C0", label="gap")
    axs[1].plot(time_s, params.g_min + params.T * speed, color="C1", ls="--", label="$g_{min} + vT$")
    axs[1].set_ylabel("gap (m)")
    axs[1].set_ylim(0, min(float(np.nanmax(gap)) * 1.05, 210))
    axs[1].legend(loc="upper right", fontsize=8)
    axs[2].plot(time_s, accel, color="C0")
    axs[2].axhline(-params.b_comf, color="C3", ls=":", label="$-b_{comf}$")
    axs[2].set_ylabel("accel. (m/s$^2$)")
    axs[2].legend(loc="lower right", fontsize=8)
    jerk = np.concatenate([[0.0], np.diff(accel) / (time_s[1] - time_s[0])])
    axs[3].plot(time_s, jerk, color="C0")
    axs[3].axhspan(-1.5, 1.5, color="C2", alpha=0.15, label="comfortable jerk")
    axs[3].set_ylabel("jerk (m/s$^3$)")
    axs[3].set_xlabel("time (s)")
    axs[3].legend(loc="lower right", fontsize=8)
    for ax in axs:
        ax.grid(alpha=0.3)
    if title:
        axs[0].set_title(title)
    fig.tight_layout()
    save_figure(fig, path)


def time_gap_plot(tgs: list[dict], path: Path) -> None:
    """Requested against realised time gap of each style of a styled model's check."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 5))
    Ts = sorted({t["T"] for t in tgs})
    ax.fill_between(Ts, [0.85 * T for T in Ts], [1.15 * T for T in Ts], color="0.85", label="T +- 15 %")
    ax.plot(Ts, Ts, "k--", lw=1)
    for (g, v), mk in zip(
        itertools.product(sorted({t["g_min"] for t in tgs}), sorted({t["v_des"] for t in tgs})),
        itertools.cycle("osd^v<>"),
    ):
        rows = sorted((t for t in tgs if t["g_min"] == g and t["v_des"] == v), key=lambda t: t["T"])
        ax.plot(
            [t["T"] for t in rows],
            [t["time_gap_s"] for t in rows],
            marker=mk,
            lw=1,
            label=f"g_min {g:g} m, v_des {v:g} m/s",
        )
    ax.set_xlabel("requested T (s)")
    ax.set_ylabel("mean time gap (g - g_min)/v behind measured leaders (s)")
    ax.set_title("Styled model: requested vs realised time gap")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
