"""What a styled model's T 0.6, g_min 1 drivers keep when its car-following policy is fed other inputs.

``python training/experiments/styled_fed_inputs.py [--model M] [--leaders scaled|shifted] [--data DIR]`` (for the
first styled policy, ``--model`` a file packed from its step-480 k checkpoint, with the first map's leaders,
``--leaders scaled``, the default): for the drivers T 0.6 s, g_min 1 m at v_des
10, 20 and 35 m/s (the three misses of the styled model's time-gap target), the mean following time gap (g - g_min) / v
behind the 48 NGSIM lead cars (``styled_check``'s measurement) and behind the time-gap map's smooth leaders
(``eval.time_gap_fit.fit_time_gap_map``'s, met as ``--leaders`` says), with the follow policy fed
v_des 20 and 25 m/s and T inputs from 0.6 s down to 0.25 s, below the range it was trained on. Reads
``../shared/data`` (or ``--data``).
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
from _styled_experiment import styled_model_and_ngsim

from sumo_rlcf.eval.styled_check import time_gaps_behind
from sumo_rlcf.eval.time_gap_fit import smooth_leader_time_gaps

T_INPUTS = (0.6, 0.5, 0.43, 0.35, 0.25)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--leaders", choices=["scaled", "shifted"], default="scaled",
                    help="how the map's smooth leaders meet the drivers (time_gap_map.MAP_LEADERS; default scaled, as "
                         "the first styled model's map)")
    args, model, ngsim = styled_model_and_ngsim(ap, argv)
    cases = [(v, vf, t) for v in (10.0, 20.0, 35.0) for vf in (20.0, 25.0) for t in T_INPUTS]
    n = len(cases)
    driver = model.style_params(None, T=np.full(n, 0.6), g_min=np.full(n, 1.0), v_des=np.array([c[0] for c in cases]))
    fed = replace(driver, v_des=np.array([c[1] for c in cases]), T=np.array([c[2] for c in cases]))
    behind_ngsim, _, _ = time_gaps_behind(model.accel_fn_fed(driver, fed), driver, ngsim)
    behind_map = smooth_leader_time_gaps(model, driver, fed, leaders=args.leaders)
    print("driver v_des | fed v_des | fed T | time gap behind NGSIM | behind the map's leaders  (requested 0.6 s)")
    for (v, vf, t), tn, tm in zip(cases, behind_ngsim, behind_map):
        print(f"{v:12g} | {vf:9g} | {t:5.2f} | {tn:21.3f} | {tm:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
