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
    ax.set_xlabel("training episode")
    ax.set_ylabel("accumulated reward")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = Path(path).with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
