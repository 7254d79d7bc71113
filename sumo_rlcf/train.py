"""``python -m sumo_rlcf.train {free,follow} --config training/NAME.toml --out DIR``.

``--out`` is checked before training starts and written all at once when it ends (``sumo_rlcf.util.outputs``).
"""

from __future__ import annotations

import sys
from pathlib import Path

from sumo_rlcf.training.config import COMMAND, LEGACY, SEED_MAX, load_config, slow_driver_warning
from sumo_rlcf.training.gates import run_training
from sumo_rlcf.util import cli
from sumo_rlcf.util.outputs import OutputDir


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(prog="python -m sumo_rlcf.train", description=__doc__)
    ap.add_argument("kind", choices=["free", "follow"], help="which policy to train")
    ap.add_argument("--config", required=True, type=Path, help="training TOML (see training/)")
    ap.add_argument("--out", required=True, type=Path, help="output directory")
    ap.add_argument("--seed", type=cli.integer(ge=0, le=SEED_MAX, what="a seed"), help="override the config's seed")
    ap.add_argument("--steps", type=cli.integer(), help="override total_steps (environment steps)")
    ap.add_argument("--free-policy", help="free policy/model used in the follow gate (overrides the config)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    try:
        folder = OutputDir(args.out, COMMAND, LEGACY)
        cfg = load_config(args.config, seed=args.seed, total_steps=args.steps, free_policy=args.free_policy)
        if cfg.kind != args.kind:
            raise ValueError(f"{args.config} configures a {cfg.kind!r} policy, but {args.kind!r} was asked for")
        warning = slow_driver_warning(cfg)
        if warning:
            print(f"warning: {args.config}: {warning}", file=sys.stderr, flush=True)

        with folder.writing() as tmp:
            res = run_training(cfg, tmp, progress=not args.no_progress)
    except ValueError as exc:
        return cli.error(str(exc))
    except KeyboardInterrupt:
        return cli.interrupted(f"the training of the {args.kind} policy (python -m sumo_rlcf.train)", cli.kept(args.out))
    g = res.best_gate
    print(f"{res.steps} env steps in {res.wall_s:.1f} s ({res.env_steps_per_s:.0f} steps/s)")
    if res.first_pass_step is not None:
        print(f"gate first passed after {res.first_pass_step} steps, {res.first_pass_wall_s:.1f} s")
    if g is not None:
        print(f"{'last' if cfg.keep == 'last' else 'best'} checkpoint: passed={g['passed']} checks={g['checks']}")
        print("figures: " + ", ".join(f"{k}={v:.3g}" for k, v in g["figures"].items()))
    print(f"wrote {args.out}/policy.safetensors, train_log.json, learning_curve.png")
    return 0 if (g is not None and g["passed"]) else 1


if __name__ == "__main__":
    sys.exit(main())
