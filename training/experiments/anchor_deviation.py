"""How far continued car-following policies drive from a reference model's, where a calibration decides.

    python training/experiments/anchor_deviation.py REFERENCE_MODEL CALIBRATION_JSON POLICY [POLICY ...]
        [--data ../shared/data/openacc_astazero/ASta_040719_platoon3_new.csv]

REFERENCE_MODEL: a styled model (shipped name or .safetensors path); CALIBRATION_JSON: what ``python -m
sumo_rlcf.calibrate`` wrote for it; POLICY: car-following policy files (e.g. runs' ``policy.safetensors``). The
reference drives the fitted style behind the measured leader (as the calibration replays it); along that trajectory
each policy is fed the same inputs (the reference's time-gap map and v_des band), and the mean, 95th percentile and
largest |difference| of its car-following acceleration from the reference policy's is printed, m/s^2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from sumo_rlcf.core.data import load_any
from sumo_rlcf.eval.calibrate import replay_styled_trajectory
from sumo_rlcf.model.policy import load_policy
from sumo_rlcf.model.registry import load_model


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reference")
    ap.add_argument("calibration")
    ap.add_argument("policies", nargs="+")
    ap.add_argument("--data", default="../shared/data/openacc_astazero/ASta_040719_platoon3_new.csv")
    args = ap.parse_args(argv)
    pl = load_any(args.data)
    ref = load_model(args.reference)
    style = json.loads(Path(args.calibration).read_text())["models"]["styled"]["params"]
    tr = replay_styled_trajectory(pl, ref, style)
    v, a, g = tr.speed[0], tr.accel[0], tr.gap[0]
    vl = np.asarray(pl.leader_speed)[: v.size]
    fed = ref.policy_inputs(ref.style_params(None, **style))
    base = ref.follow.drive(v, a, vl, g, params=fed)
    print(f"reference {args.reference} at {style}, {v.size} steps behind the measured leader of {args.data}")
    for path in args.policies:
        d = np.abs(load_policy(path).drive(v, a, vl, g, params=fed) - base)
        print(f"{path}: |difference| mean {d.mean():.4f}, 95th percentile {np.percentile(d, 95):.4f}, max {d.max():.4f} m/s^2")
    return 0


if __name__ == "__main__":
    sys.exit(main())
