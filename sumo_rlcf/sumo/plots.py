"""PNG figures of SUMO runs (``sumo_rlcf.util.plotting``: matplotlib imported lazily, Agg backend).

Each function takes the ``series`` (and ``metrics``) a run returns and writes
one file; the comparison functions put the RL and the IDM run side by side on
shared axes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sumo_rlcf.util.plotting import pyplot

ROLE_STYLE = {"profile": {"color": "k", "lw": 1.6, "ls": "--"}, "rl": {"lw": 1.1}, "idm": {"lw": 1.1}}
VARIANCE_MAX_VEHICLES = 40
"""Above this many observed vehicles there is no single platoon to draw bars for."""


def _platoon_axes(axes, series: dict, title: str, measured: list[dict] = ()) -> None:
    """Speed, gap, acceleration per vehicle; ``measured`` followers dotted in the colour of the k-th RL follower."""
    vehicles = series.get("vehicles", {})
    noisy = _noisy_leader([series])
    k = 0
    for n, (vid, s) in enumerate(vehicles.items()):
        style = dict(ROLE_STYLE.get(s["role"], {}))
        if s["role"] != "profile":
            style["color"] = f"C{n % 10}"
            if k < len(measured):
                m = measured[k]
                kw = {"color": style["color"], "ls": ":", "lw": 1.0}
                axes[0].plot(m["time"], m["speed"], label=f"measured follower {k + 1}", **kw)
                axes[1].plot(m["time"], m["gap"], **kw)
            k += 1
        label = f"{vid} ({s['role']})"
        axes[0].plot(s["time"], s["speed"], label=label, **style)
        gap = np.where(np.isfinite(s["gap"]), s["gap"], np.nan)
        if np.isfinite(gap).any() and s["role"] != "profile":
            axes[1].plot(s["time"], gap, **style)
        if s["role"] == "profile" and noisy:  # a scripted OU leader's acceleration is noise: background
            style = {**style, "lw": 0.6, "alpha": 0.35}
        axes[2].plot(s["time"], s["accel"], **style)
    axes[0].set_ylabel("speed (m/s)")
    axes[1].set_ylabel("gap to leader (m)")
    axes[2].set_ylabel("acceleration (m/s²)")
    axes[2].set_xlabel("time (s)")
    axes[0].set_title(title)
    if vehicles:
        axes[0].legend(fontsize=7, ncol=2, loc="best")
    for ax in axes:
        ax.grid(alpha=0.3)


def platoon(series: dict, path: Path, title: str, measured: list[dict] = ()) -> Path:
    """Speed, gap and acceleration over time of the first vehicles to depart (the platoon)."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    _platoon_axes(axes, series, title, measured)
    _gap_limits([axes[1]], [series])
    _accel_limits([axes[2]], [series])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _spans(all_series: list[dict]) -> tuple[tuple[float, float] | None, float]:
    """Followers' acceleration range (m/s^2) and the scripted leaders' span."""
    acc = [s["accel"] for ser in all_series for s in ser.get("vehicles", {}).values() if s["role"] != "profile"]
    lead = [s["accel"] for ser in all_series for s in ser.get("vehicles", {}).values() if s["role"] == "profile"]
    rng = (float(min(a.min() for a in acc)), float(max(a.max() for a in acc))) if acc else None
    span = max((float(a.max() - a.min()) for a in lead), default=0.0)
    return rng, span


def _noisy_leader(all_series: list[dict]) -> bool:
    """A scripted OU leader's acceleration (std ~12 m/s^2 at 0.1 s) spans far more than its followers'."""
    rng, span = _spans(all_series)
    return rng is not None and span > 3.0 * (rng[1] - rng[0] + 0.5)


def _accel_limits(axes, all_series: list[dict]) -> None:
    """Clip the acceleration axis to the followers' range when a noisy leader would hide them."""
    if _noisy_leader(all_series):
        (lo, hi), _ = _spans(all_series)
        pad = 0.1 * (hi - lo) + 0.2
        for ax in axes:
            ax.set_ylim(lo - pad, hi + pad)


def _gap_limits(axes, all_series: list[dict]) -> None:
    """Gaps of 200 m (free road) would flatten the plot: clip the axis at the following range."""
    gaps = [
        s["gap"][np.isfinite(s["gap"])]
        for ser in all_series
        for s in ser.get("vehicles", {}).values()
        if s["role"] != "profile"
    ]
    gaps = np.concatenate(gaps) if gaps else np.zeros(0)
    if gaps.size:
        top = min(float(np.percentile(gaps, 99)) * 1.1 + 1.0, float(gaps.max()) + 1.0)
        for ax in axes:
            ax.set_ylim(min(0.0, float(gaps.min()) - 1.0), top)


def accel_variance(metrics: dict, order: list[str], path: Path, title: str) -> Path | None:
    """Acceleration variance per position in the platoon (departure order), as the paper's Fig. VarAccComp."""
    rows = [(vid, metrics["vehicles"][vid]) for vid in order if metrics["vehicles"][vid].get("steps")]
    if not rows or len(rows) > VARIANCE_MAX_VEHICLES:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(5, 0.45 * len(rows) + 2), 4))
    var = [m["accel_std"] ** 2 for _, m in rows]
    colors = ["k" if m["role"] == "profile" else "C0" for _, m in rows]
    ax.bar(range(len(rows)), var, color=colors)
    _log_if_wide(ax, var)
    ax.set_xticks(range(len(rows)), [vid for vid, _ in rows], rotation=60 if len(rows) > 8 else 0, fontsize=8)
    ax.set_ylabel("acceleration variance (m²/s⁴)")
    ax.set_xlabel("vehicle (departure order; black: scripted leader)")
    ax.set_title(title)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _log_if_wide(ax, values: list[float]) -> None:
    """Log scale when the bars span more than a factor of 30 (a scripted leader against smooth followers)."""
    pos = [v for v in values if v > 0]
    if pos and max(pos) > 30 * min(pos):
        ax.set_yscale("log")


def speed_spread(series: dict, path: Path, title: str) -> Path | None:
    """Mean and standard deviation of speed across the observed vehicles: stop-and-go waves show as a growing std."""
    sp = series.get("spread")
    if sp is None:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.plot(sp["time"], sp["mean"], label="mean speed")
    ax.plot(sp["time"], sp["std"], label="std of speed across vehicles")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("m/s")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _flow_axes(ax, flows: dict, label_prefix: str = "", ls: str = "-") -> None:
    """Flow per road section (all its lanes' loops); dotted: the section's sustained flow."""
    for n, (sec, f) in enumerate(sorted(flows.items())):
        q = np.asarray(f["flow_series_vph"])
        if q.size == 0:
            continue
        t = (np.arange(q.size) + 0.5) * f["bin_s"]
        label = f"{label_prefix}{sec} ({', '.join(f['loops'])})"
        ax.step(t, q, where="mid", color=f"C{n}", ls=ls, lw=1.2, label=label)
        if f.get("sustained_flow_vph") is not None:
            ax.axhline(f["sustained_flow_vph"], color=f"C{n}", ls=":", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("flow (veh/h, 1-min bins)")
    ax.grid(alpha=0.3)


def flow(series: dict, path: Path, title: str) -> Path | None:
    """Flow over time per road section with induction loops (dotted: its sustained flow)."""
    flows = series.get("flows") or {}
    if not flows:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 4))
    _flow_axes(ax, flows)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def comparison(rl: dict, idm: dict, folder: Path, title: str, measured: list[dict] = ()) -> list[Path]:
    """Side-by-side figures of the RL and the IDM run; returns the files written."""
    plt = pyplot()
    out = []
    fig, axes = plt.subplots(3, 2, figsize=(14, 8), sharex=True, sharey="row")
    _platoon_axes(axes[:, 0], rl["series"], f"{title}: RL", measured)
    _platoon_axes(axes[:, 1], idm["series"], f"{title}: IDM (same parameters)", measured)
    _gap_limits(axes[1, :], [rl["series"], idm["series"]])
    _accel_limits(axes[2, :], [rl["series"], idm["series"]])
    fig.tight_layout()
    out.append(folder / "comparison_platoon.png")
    fig.savefig(out[-1], dpi=100)
    plt.close(fig)

    order = rl["series"]["order"]
    rows = [vid for vid in order if rl["metrics"]["vehicles"][vid].get("steps") and vid in idm["metrics"]["vehicles"]]
    if rows and len(rows) <= VARIANCE_MAX_VEHICLES:
        fig, ax = plt.subplots(figsize=(max(6, 0.6 * len(rows) + 2), 4))
        x = np.arange(len(rows))
        all_var: list[float] = []
        for off, (name, res) in zip((-0.2, 0.2), (("RL", rl), ("IDM", idm))):
            var = [(res["metrics"]["vehicles"][v].get("accel_std") or 0.0) ** 2 for v in rows]
            ax.bar(x + off, var, width=0.4, label=name)
            all_var += var
        _log_if_wide(ax, all_var)
        ax.set_xticks(x, rows, rotation=60 if len(rows) > 8 else 0, fontsize=8)
        ax.set_ylabel("acceleration variance (m²/s⁴)")
        ax.set_title(f"{title}: acceleration variance along the platoon")
        ax.legend()
        ax.grid(alpha=0.3, axis="y")
        fig.tight_layout()
        out.append(folder / "comparison_accel_variance.png")
        fig.savefig(out[-1], dpi=110)
        plt.close(fig)

    spreads = [r["series"].get("spread") for r in (rl, idm)]
    if all(sp is not None and sp["n"].max() >= 10 for sp in spreads):
        fig, ax = plt.subplots(figsize=(10, 4))
        for name, res, ls in (("RL", rl, "-"), ("IDM", idm, "--")):
            sp = res["series"]["spread"]
            ax.plot(sp["time"], sp["std"], ls=ls, label=f"{name}: std of speed across vehicles")
            ax.plot(sp["time"], sp["mean"], ls=ls, alpha=0.6, label=f"{name}: mean speed")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("m/s")
        ax.set_title(f"{title}: speed across all vehicles (stop-and-go waves widen the spread)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        out.append(folder / "comparison_speed_spread.png")
        fig.savefig(out[-1], dpi=110)
        plt.close(fig)

    if rl["series"].get("flows"):
        fig, ax = plt.subplots(figsize=(10, 4))
        _flow_axes(ax, rl["series"]["flows"], "RL ", "-")
        _flow_axes(ax, idm["series"]["flows"], "IDM ", "--")
        ax.set_title(f"{title}: flow at the induction loops")
        ax.legend(fontsize=8, ncol=2)
        fig.tight_layout()
        out.append(folder / "comparison_flow.png")
        fig.savefig(out[-1], dpi=110)
        plt.close(fig)
    return out
