"""``python -m sumo_rlcf.peer_benchmark [--config training/benchmark_follow_scratch.toml] [--seeds 1-3] [--wall S] [--out F]``.

Trains stable-baselines3's TD3 (``pip install -e ".[peer]"``) on the project's gymnasium environment with the
config's reward, leaders, networks and TD3 settings, one seed after the other, each for at most ``--wall`` seconds
(default 120) or until the gate first passes, gated exactly as ``python -m sumo_rlcf.benchmark`` gates its own
trainer. Prints env steps/s and the pass per seed; ``--out F`` writes them as JSON. A benchmark, not a test.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

from sumo_rlcf.model.registry import load_free_policy
from sumo_rlcf.training.config import TRAINING_DIR, load_config
from sumo_rlcf.training.gates import make_gate
from sumo_rlcf.util import cli
from sumo_rlcf.util.cli import parse_seeds
from sumo_rlcf.util.outputs import OutputFile


def _own(path: Path) -> bool:
    try:
        return json.loads(path.read_text()).get("command") == "peer_benchmark"
    except (OSError, ValueError, AttributeError):
        return False


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(prog="python -m sumo_rlcf.peer_benchmark", description=__doc__)
    ap.add_argument("--config", type=Path, default=TRAINING_DIR / "benchmark_follow_scratch.toml",
                    help="training TOML (default: the follow benchmark from scratch, as stable-baselines3 trains)")
    ap.add_argument("--seeds", default="1-3", help="seeds, e.g. 1-3 or 1,5 (default 1-3)")
    ap.add_argument("--wall", type=cli.number(gt=0, what="seconds"), default=120.0,
                    help="wall-time budget per seed, s (default 120)")
    ap.add_argument("--out", type=Path, help="write the results to this JSON file")
    args = ap.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        out = OutputFile(args.out, "peer_benchmark", _own) if args.out else None
        cfg0 = load_config(args.config)
        if cfg0.teacher:
            raise ValueError(f"{args.config} sets teacher = {cfg0.teacher!r}: stable-baselines3 trains from scratch, so "
                             "compare with a config without one (training/benchmark_follow_scratch.toml)")
        free = load_free_policy(cfg0.free_policy) if (cfg0.kind == "follow" and cfg0.free_policy) else None
        if importlib.util.find_spec("stable_baselines3") is None:
            raise ValueError('stable-baselines3 is not installed: pip install -e ".[peer]"')
    except ValueError as exc:
        return cli.error(str(exc))
    from sumo_rlcf.training.peer import train_sb3  # loads stable-baselines3 and torch: only for this comparison

    runs = []
    try:
        for seed in seeds:
            cfg = load_config(args.config, seed=seed)
            r = {"seed": seed, **train_sb3(cfg, make_gate(cfg, free), args.wall)}
            runs.append(r)
            where = f"passed at {r['first_pass_step']} steps, {r['first_pass_wall_s']:.1f} s" if r["passed"] else "not passed"
            print(f"seed {seed}: {where}; {r['env_steps']} env steps in {r['wall_s']:.1f} s, "
                  f"{r['env_steps_per_s']:.0f} env steps/s", flush=True)
    except KeyboardInterrupt:
        return cli.interrupted("the stable-baselines3 comparison", "nothing was written")
    report = {"command": "peer_benchmark", "trainer": "stable-baselines3 TD3", "config": str(args.config),
              "wall_budget_s": args.wall, "passed": sum(r["passed"] for r in runs), "seeds": len(runs), "runs": runs}
    if out is not None:
        with out.writing() as tmp:
            tmp.write_text(json.dumps(report, indent=1) + "\n")
    print(f"stable-baselines3 TD3: passed {report['passed']} of {report['seeds']} within {args.wall:g} s each")
    return 0


if __name__ == "__main__":
    sys.exit(main())
