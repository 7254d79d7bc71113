"""``python -m sumo_rlcf.benchmark [--config training/benchmark_follow.toml] [--seed N] [--steps N] [--out DIR]``.

Trains the car-following policy of a config from scratch, evaluating the
quality gate every ``eval_every`` steps, and reports the environment steps
per second and the wall time and environment steps until the gate first
passed (against the paper's ~8900 episodes = 4.45 M steps). A benchmark, not
a test: it takes minutes.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from sumo_rlcf.model.registry import load_free_policy
from sumo_rlcf.training.config import COMMAND as TRAIN_COMMAND
from sumo_rlcf.training.config import LEGACY as TRAIN_LEGACY
from sumo_rlcf.training.config import SEED_MAX, TRAINING_DIR, load_config
from sumo_rlcf.training.gates import make_gate
from sumo_rlcf.util import cli
from sumo_rlcf.util.outputs import OutputDir

PAPER_FOLLOW_STEPS = 8900 * 500


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(prog="python -m sumo_rlcf.benchmark", description=__doc__)
    ap.add_argument("--config", type=Path, default=TRAINING_DIR / "benchmark_follow.toml",
                    help="training TOML (default: the repository's training/benchmark_follow.toml)")
    ap.add_argument("--seed", type=cli.integer(ge=0, le=SEED_MAX, what="a seed"), help="override the config's seed")
    ap.add_argument("--steps", type=cli.integer(), help="cap on environment steps (default: the config's total_steps)")
    ap.add_argument("--out", type=Path, help="also write the run (policy, log, learning curve) here, as train does")
    args = ap.parse_args(argv)

    try:
        folder = OutputDir(args.out, TRAIN_COMMAND, TRAIN_LEGACY) if args.out else None
        cfg = load_config(args.config, seed=args.seed, total_steps=args.steps, stop_after_pass=1)
        free = load_free_policy(cfg.free_policy) if (cfg.kind == "follow" and cfg.free_policy) else None
    except ValueError as exc:
        return cli.error(str(exc))
    from sumo_rlcf.training.td3 import TORCH_VERSION, save_run, train  # torch: loaded only to train

    print(f"benchmark: {cfg.kind} policy from {args.config}, seed {cfg.seed}, torch {TORCH_VERSION} "
          f"(one intra-op thread), gate every {cfg.eval_every} steps")
    try:
        res = train(cfg, make_gate(cfg, free), progress=True)
        if folder is not None:
            with folder.writing() as tmp:
                save_run(res, tmp)
    except KeyboardInterrupt:
        return cli.interrupted("the benchmark training (python -m sumo_rlcf.benchmark)", cli.kept(args.out))
    report = {
        "config": str(args.config),
        "seed": cfg.seed,
        "env_steps": res.steps,
        "wall_s": round(res.wall_s, 1),
        "env_steps_per_s": round(res.env_steps_per_s),
        "first_pass_step": res.first_pass_step,
        "first_pass_wall_s": None if res.first_pass_wall_s is None else round(res.first_pass_wall_s, 1),
        "paper_steps": PAPER_FOLLOW_STEPS,
        "steps_ratio_vs_paper": None if res.first_pass_step is None else round(PAPER_FOLLOW_STEPS / res.first_pass_step, 1),
    }
    print(json.dumps(report, indent=1))
    return 0 if res.first_pass_step is not None else 1


if __name__ == "__main__":
    sys.exit(main())
