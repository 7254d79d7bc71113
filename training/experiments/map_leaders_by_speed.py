"""Why a time-gap map should meet drivers with shifted leaders: the time gap a styled model's policy keeps, per speed
band, behind the NGSIM lead cars and behind the map's smooth leaders under either scheme.

``python training/experiments/map_leaders_by_speed.py [--model styled] [--data DIR]``: for drivers T 0.6 s with
g_min 1 and 5 m at v_des 10 and 35 m/s, the car-following policy fed T inputs 0.43, 0.6 and 0.8 s (and v_des in the
follow band, without the map), the mean following time gap (g - g_min) / v (v > 5 m/s, leader slower than 0.9
v_des) over the steps whose follower speed lies in each band, behind the 48 NGSIM lead cars (``styled_check``'s),
behind the map's leaders met ``"scaled"`` (speeds times v_des / 15: the first styled model's map) and met
``"shifted"`` (``eval.time_gap_fit.MAP_LEADERS``, the shipped map). In brackets: hundreds of steps; "-" where a band has fewer than 100.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
from _styled_experiment import styled_model_and_ngsim

from sumo_rlcf.core.rollout import follow
from sumo_rlcf.eval.metrics import following_regime
from sumo_rlcf.eval.time_gap_fit import FOLLOW_V_DES_BAND, map_leader_runs

BANDS_MPS = (5.0, 8.0, 11.0, 14.0, 18.0, 24.0, 40.0)
T_INPUTS = (0.6 - 1.9 / 11, 0.6, 0.8)


def band_sums(tr, lv, g_min, v_des, out) -> None:
    """Add ``(sum of time gaps, steps)`` per row and speed band of the following-regime steps of ``tr`` to ``out``
    ``(n, bands, 2)``; ``g_min``, ``v_des`` ``(n,)``."""
    sel = following_regime(tr.speed, lv, v_des[:, None])
    tg = (tr.gap - g_min[:, None]) / np.where(sel, tr.speed, 1.0)
    for b, (lo, hi) in enumerate(zip(BANDS_MPS[:-1], BANDS_MPS[1:])):
        m = sel & (tr.speed >= lo) & (tr.speed < hi)
        out[:, b, 0] += np.where(m, tg, 0.0).sum(axis=1)
        out[:, b, 1] += m.sum(axis=1)


def main(argv=None) -> int:
    _, model, ngsim = styled_model_and_ngsim(argparse.ArgumentParser(description=__doc__), argv)
    cases = [(g, v, t) for g in (1.0, 5.0) for v in (10.0, 35.0) for t in T_INPUTS]
    n = len(cases)
    drv = model.style_params(None, T=np.full(n, 0.6), g_min=np.array([c[0] for c in cases]),
                             v_des=np.array([c[1] for c in cases]))
    fed = replace(drv, v_des=np.clip(drv.v_des, *FOLLOW_V_DES_BAND), T=np.array([c[2] for c in cases]))
    sums = {k: np.zeros((n, len(BANDS_MPS) - 1, 2)) for k in ("NGSIM", "scaled", "shifted")}
    fn = model.accel_fn_fed(drv, fed)
    for pl in ngsim:
        lx, lv = np.tile(pl.leader_pos, (n, 1)), np.tile(pl.leader_speed, (n, 1))
        band_sums(follow(fn, lx, lv, lv[:, 0], drv.g_min + fed.T * lv[:, 0], 0.0, pl.dt), lv, drv.g_min, drv.v_des,
                  sums["NGSIM"])
    for scheme in ("scaled", "shifted"):
        row, _, lv, tr, d = map_leader_runs(model, drv, fed, leaders=scheme)
        acc = np.zeros((row.size, len(BANDS_MPS) - 1, 2))
        band_sums(tr, lv, d.g_min, d.v_des, acc)
        np.add.at(sums[scheme], row, acc)
    print("mean following time gap s (hundreds of steps) per follower speed band, m/s: "
          + "  ".join(f"{lo:g}-{hi:g}" for lo, hi in zip(BANDS_MPS[:-1], BANDS_MPS[1:])))
    for i, (g, v, t) in enumerate(cases):
        for k, a in sums.items():
            cells = " ".join(f"{a[i, b, 0] / a[i, b, 1]:5.2f}({int(a[i, b, 1] // 100):3d})" if a[i, b, 1] >= 100 else f"{'-':>10s}"
                             for b in range(len(BANDS_MPS) - 1))
            label = f"T 0.6, g_min {g:g}, v_des {v:g}, fed {t:.2f}" if k == "NGSIM" else ""
            print(f"{label:34s} {k:8s} {cells}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
