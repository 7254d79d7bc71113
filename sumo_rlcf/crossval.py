"""``python -m sumo_rlcf.crossval --data FILE.csv [--out DIR]``: the paper's section 5.5 (Tables 4 and 5).

1. Calibrate the IDM (T, g_min, a_max, b_comf, v_des) to the measured first follower by minimising SSE(ln g)
   (``sumo_rlcf.eval.calibration``).
2. Train an RL agent (free and car-following policies, the core trainer) whose reward uses the same five
   parameters; the other reward parameters keep the paper's Table 3 values. The training leaders must cover
   the data's speed range, which the paper's OU clip of 16.6 m/s does not (the AstaZero leaders drive up to
   28 m/s): the OU mean ``mu`` is set to the data leader's mean speed while moving and the upper clip
   ``v_max`` to 1.1 times its maximum speed (theta and sigma as in the paper). Or pass ``--policy`` to
   evaluate an already trained calibrated model, or a style-conditioned one (``styled``: trained with a range
   of reward parameters), which then drives with the calibrated parameters as its style, without training;
   a calibrated value outside its trained range is an error.
3. Drive both followers behind the measured leader from the measured follower's initial speed and gap and
   report both objective functions for both models: SSE(ln g) against the measured gap and the
   accumulated reward (eq. rt2 summed over steps) with the calibrated parameters.

Writes ``crossval.json`` (keys ``idm_params``, ``sse_ln_gap``, ``accumulated_reward``, each objective as
``{rl, idm}``; ``sse_ln_gap_reward_optimum``: SSE(ln g) of the reward's optimum gap g_min + v T at the measured
follower's speed: how far the reward's own gap target lies from the measured gaps; ``sse_ln_gap_time_gap_band``:
the lowest SSE(ln g) of any follower whose time gap stays within 20 % of T above 5 m/s), ``fig_5_5_crossval.png``
and, when training, the runs under ``DIR/train`` and ``training``: each policy's steps, wall time and the step and
wall time of its gate's first pass. Training takes ``--steps`` environment steps per policy (default: the shipped
configs' 500k/300k, about 10-20 CPU minutes; with ``--fast`` the benchmark's caps, 300k/200k, each training stopping
one evaluation after its gate first passed).
``--out`` and the data are checked before anything is fitted (``sumo_rlcf.util.outputs``,
``eval.calibration.check_fit_data``: 0.1 s steps, at least 10 s of the follower); the folder is written all at
once, so an interrupted or failed run, training included, leaves nothing and an earlier output untouched.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sumo_rlcf.eval.crossval import table
from sumo_rlcf.training.crossval import SEED_MAX, run_crossval
from sumo_rlcf.util import cli


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(prog="python -m sumo_rlcf.crossval", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, type=Path, help="measured leader-follower file (canonical CSV, OpenACC, NGSIM chain)")
    ap.add_argument("--out", type=Path, default=Path("crossval"), help="output directory (default ./crossval)")
    ap.add_argument("--policy", help="evaluate this calibrated model instead of training one; a style-conditioned "
                    "model (such as 'styled') drives with the calibrated parameters as its style, no training")
    ap.add_argument("--steps", type=cli.integer(ge=1), help="environment steps of the follow training (default: the config's)")
    ap.add_argument("--free-steps", type=cli.integer(ge=1), help="environment steps of the free training (default: the config's)")
    ap.add_argument("--starts", type=cli.integer(ge=1), default=3, help="L-BFGS-B starts of the calibration, the first from its "
                    "differential evolution's best (default 3)")
    ap.add_argument("--free-policy", type=Path, help="reuse this free policy (trained with the same parameters) instead of training one")
    ap.add_argument("--seed", type=cli.integer(ge=0, le=SEED_MAX, what="a seed"), help="override the training configs' seeds")
    ap.add_argument("--fast", action="store_true", help="train with the benchmark's trainer settings (training/"
                    "benchmark_follow.toml, benchmark_free.toml: a population of agents, rest starts, their step caps, "
                    "each training stopping one evaluation after its gate first passed; minutes instead of tens of "
                    "minutes)")
    ap.add_argument("--smooth-frac", type=cli.number(ge=0, le=1, what="a share"), metavar="F", help="share of the training leaders lagged by 2 s "
                    "(default: the config's 0.5; 1 = no raw OU profile)")
    args = ap.parse_args(argv)
    log = lambda m: print(m, file=sys.stderr, flush=True)
    try:
        if not args.data.is_file():
            raise ValueError(f"data file {args.data} does not exist")
        if args.free_policy is not None and not args.free_policy.is_file():
            raise ValueError(f"free policy {args.free_policy} does not exist")
        cv = run_crossval(args.data, args.out, args.policy, args.steps, args.free_steps, args.starts, log, args.free_policy,
                          args.seed, args.fast, args.smooth_frac)
    except ValueError as exc:
        return cli.error(str(exc))
    except KeyboardInterrupt:
        return cli.interrupted(f"the cross-validation on {args.data} (python -m sumo_rlcf.crossval)", cli.kept(args.out))
    print("IDM parameters: " + ", ".join(f"{k}={v:.3f}" for k, v in cv["idm_params"].items()))
    print(table(cv))
    print(f"wrote {args.out}/crossval.json and fig_5_5_crossval.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
