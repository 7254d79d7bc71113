"""Where a calibrated styled model's SSE(ln g) comes from: per speed band of the measured follower.

    python training/experiments/calibration_by_speed.py MODEL CALIBRATION_JSON [MODEL CALIBRATION_JSON ...]
        [--data ../shared/data/openacc_astazero/ASta_040719_platoon3_new.csv]

MODEL: a shipped name or a .safetensors path; CALIBRATION_JSON: what ``python -m sumo_rlcf.calibrate`` wrote for
it. Replays the fitted style behind the measured leader (as the calibration does) and prints, per speed band,
the steps, the SSE(ln g) and the mean ln(g_sim / g_data) (the bias).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from sumo_rlcf.core.data import load_any
from sumo_rlcf.eval.calibrate import replay_styled
from sumo_rlcf.eval.calibration import MIN_GAP_FOR_LOG_M, measured_gap, sse_ln_gap
from sumo_rlcf.model.registry import load_model

BANDS_MPS = (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 40.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pairs", nargs="+", help="MODEL CALIBRATION_JSON, repeated")
    ap.add_argument("--data", default="../shared/data/openacc_astazero/ASta_040719_platoon3_new.csv")
    args = ap.parse_args(argv)
    if len(args.pairs) % 2:
        ap.error("give MODEL CALIBRATION_JSON pairs")
    pl = load_any(args.data)
    data_gap = measured_gap(pl)
    speed = pl.speed[1]
    band = np.digitize(speed, BANDS_MPS)
    for model_name, cal in zip(args.pairs[::2], args.pairs[1::2]):
        params = json.load(open(cal))["models"]["styled"]["params"]
        gap = replay_styled(pl, load_model(model_name), params)[0]
        err = np.log(np.maximum(gap, MIN_GAP_FOR_LOG_M)) - np.log(data_gap)
        print(f"{model_name}: SSE(ln g) {float(sse_ln_gap(gap[None], data_gap)[0]):.2f} with {params}")
        for b in range(1, len(BANDS_MPS)):
            sel = band == b
            if sel.any():
                print(f"  follower at {BANDS_MPS[b - 1]:g}-{BANDS_MPS[b]:g} m/s: {sel.sum():6d} steps, "
                      f"SSE {np.sum(err[sel] ** 2):7.1f}, mean ln(g_sim/g_data) {err[sel].mean():+.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
