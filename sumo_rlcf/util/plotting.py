"""matplotlib on the Agg backend (no screen needed) and figures written atomically: what every layer's figures
module draws with."""

from __future__ import annotations

from pathlib import Path


def pyplot():
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib  # about 0.3 s: loaded when a figure is drawn, never on the inference path

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after the backend is chosen

    return plt


def save_figure(fig, path: Path) -> None:
    """Write ``fig`` to ``path`` through a temporary file beside it, and close it."""
    plt = pyplot()
    path = Path(path)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
