"""Plots (matplotlib imported lazily, Agg backend: no screen needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def trailing_mean(x: np.ndarray, window: int = 30) -> np.ndarray:
    """Asymmetric (trailing) moving average: mean of the last ``window`` values up to each point."""
    x = np.asarray(x, dtype=float)
    c = np.concatenate([[0.0], np.cumsum(x)])
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def learning_curve(episode_returns: list[float], path: Path, window: int = 30) -> None:
    """Episode returns and their trailing 30-episode average (as the paper's Fig. TrainingReward)."""
    plt = _plt()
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
    plt = _plt()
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
    _save(fig, path)


def _save(fig, path: Path) -> None:
    plt = _plt()
    path = Path(path)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
