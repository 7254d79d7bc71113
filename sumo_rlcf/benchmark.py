"""``python -m sumo_rlcf.benchmark [--config training/benchmark_follow.toml] [--seeds 1-10] [--steps N] [--out DIR]``.

Trains the policy of a config from scratch once per seed, one seed after the
other, evaluating the quality gate every ``eval_every`` steps, and stops each
training one evaluation after the gate first passed. Prints per seed the wall
time and the environment steps (of one population member) to the first pass,
and the median and worst wall time over the seeds (a seed that never passed
counts as worst). With ``--out`` it writes ``DIR/benchmark.json`` and, per seed,
``DIR/seed_N/`` (the run as ``train`` writes it) with ``model.safetensors``: the
first passing checkpoint as a complete model (a follow policy with the config's
free policy, a free policy with the shipped default's follow policy), loadable
with ``load_model``; a free policy of a driver whose v_des, a_min or a_max the
default's follow policy does not share is kept alone instead
(``first_pass_policy.safetensors``, ``load_policy``), and a follow config whose
free policy is another driver's is refused before training. A benchmark, not a test: it takes minutes per seed.
"""

from __future__ import annotations

import contextlib
import json
import statistics
import sys
import time
from pathlib import Path

from sumo_rlcf.model.policy import Model, halves_disagree
from sumo_rlcf.model.registry import load_free_policy, load_model
from sumo_rlcf.training.config import SEED_MAX, TRAINING_DIR, load_config
from sumo_rlcf.training.gates import BeatsTeacher, make_gate
from sumo_rlcf.util import cli
from sumo_rlcf.util.cli import parse_seeds
from sumo_rlcf.util.outputs import Legacy, OutputDir

PAPER_FOLLOW_STEPS = 8900 * 500
COMMAND = "benchmark"
LEGACY = Legacy("benchmark.json", ("benchmark.json",))


def summarize(runs: list[dict]) -> dict:
    """Pass count, median and worst wall time to the first pass; a seed that never passed counts as slowest (a
    median or worst that falls on such a seed is None)."""
    walls = [float("inf") if r["first_pass_wall_s"] is None else r["first_pass_wall_s"] for r in runs]
    med, worst = statistics.median(walls), max(walls)
    return {"seeds": len(runs), "passed": sum(r["passed"] for r in runs),
            "median_first_pass_wall_s": None if med == float("inf") else round(med, 1),
            "worst_first_pass_wall_s": None if worst == float("inf") else worst}


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(prog="python -m sumo_rlcf.benchmark", description=__doc__)
    ap.add_argument("--config", type=Path, default=TRAINING_DIR / "benchmark_follow.toml",
                    help="training TOML (default: the repository's training/benchmark_follow.toml)")
    ap.add_argument("--seeds", help="seeds to train, e.g. 1-10 or 1,3,5 (default: the config's seed)")
    ap.add_argument("--seed", type=cli.integer(ge=0, le=SEED_MAX, what="a seed"), help="one seed (as --seeds N)")
    ap.add_argument("--steps", type=cli.integer(), help="cap on environment steps (default: the config's total_steps)")
    ap.add_argument("--out", type=Path, help="write benchmark.json and each seed's run and model here")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)

    try:
        if args.seeds is not None and args.seed is not None:
            raise ValueError("give --seeds or --seed, not both")
        folder = OutputDir(args.out, COMMAND, LEGACY) if args.out else None
        cfg0 = load_config(args.config, total_steps=args.steps)
        seeds = parse_seeds(args.seeds) if args.seeds is not None else [cfg0.seed if args.seed is None else args.seed]
        configs = [load_config(args.config, seed=s, total_steps=args.steps, stop_after_pass=1) for s in seeds]
        free = load_free_policy(cfg0.free_policy) if (cfg0.kind == "follow" and cfg0.free_policy) else None
        partner = free if cfg0.kind == "follow" else load_model("default").follow
        if partner is None:
            raise ValueError(f"{args.config} names no free_policy: a follow benchmark gates the arbitrated model")
        problem = halves_disagree(*((partner.params, cfg0.reward) if cfg0.kind == "follow" else (cfg0.reward, partner.params)))
        if problem and cfg0.kind == "follow":
            raise ValueError(f"{args.config}: its free_policy {cfg0.free_policy!r} is another driver's ({problem}, free "
                             "vs this config): the gate would arbitrate the two; name a free policy trained for this driver")
        if problem:
            print(f"note: the shipped default's follow policy is another driver's ({problem}, this config vs it), so "
                  "each seed's first passing free policy is kept alone (first_pass_policy.safetensors, load_policy); "
                  "pack it with a follow policy of this driver by python -m sumo_rlcf.pack")
    except ValueError as exc:
        return cli.error(str(exc))
    from sumo_rlcf.training.td3 import TORCH_VERSION, save_run, train  # torch: loaded only to train

    print(f"benchmark: {cfg0.kind} policy from {args.config}, seeds {args.seeds or seeds[0]}, population "
          f"{cfg0.population}, torch {TORCH_VERSION} (one intra-op thread), gate every {cfg0.eval_every} steps")
    runs = []
    try:
        with (folder.writing() if folder is not None else contextlib.nullcontext()) as tmp:
            for cfg in configs:
                t_setup = time.perf_counter()
                gate = make_gate(cfg, free)  # with a teacher, this scores the teacher: counted in the wall times
                setup_s = time.perf_counter() - t_setup
                res = train(cfg, gate, progress=not args.no_progress, log=None)
                res.wall_s += setup_s
                if res.first_pass_wall_s is not None:
                    res.first_pass_wall_s += setup_s
                run = {
                    "seed": cfg.seed,
                    "passed": res.first_pass_step is not None,
                    **res.times(),
                    "first_pass_score": None if res.first_pass_gate is None else res.first_pass_gate["figures"].get("score"),
                    **({"teacher_score": gate.teacher_score} if isinstance(gate, BeatsTeacher) else {}),
                    "first_pass_member": None if res.first_pass_policy is None
                    else res.first_pass_policy.meta.get("population_member"),
                    "env_steps_per_s": round(res.env_steps_per_s),
                    "policy": None,
                }
                if tmp is not None:
                    save_run(res, tmp / f"seed_{cfg.seed}")
                    if res.first_pass_policy is not None and problem:
                        res.first_pass_policy.meta["gate"] = res.first_pass_gate
                        res.first_pass_policy.save(tmp / f"seed_{cfg.seed}" / "first_pass_policy.safetensors")
                        run["policy"] = str(args.out / f"seed_{cfg.seed}" / "first_pass_policy.safetensors")
                    elif res.first_pass_policy is not None:
                        halves = (partner, res.first_pass_policy) if cfg.kind == "follow" else (res.first_pass_policy, partner)
                        model = Model(*halves, name=f"benchmark-seed{cfg.seed}", meta={"gate": res.first_pass_gate})
                        model.save(tmp / f"seed_{cfg.seed}" / "model.safetensors")
                        run["policy"] = str(args.out / f"seed_{cfg.seed}" / "model.safetensors")
                runs.append(run)
                print(_row(run), flush=True)
            report = {"config": str(args.config), "kind": cfg0.kind, "population": cfg0.population,
                      "torch": TORCH_VERSION, "paper_steps": PAPER_FOLLOW_STEPS, **summarize(runs), "runs": runs}
            if tmp is not None:
                (tmp / "benchmark.json").write_text(json.dumps(report, indent=1) + "\n")
    except KeyboardInterrupt:
        return cli.interrupted("the benchmark training (python -m sumo_rlcf.benchmark)", cli.kept(args.out))
    print(f"passed {report['passed']} of {report['seeds']}; wall time to the first pass: median "
          f"{_s(report['median_first_pass_wall_s'])}, worst {_s(report['worst_first_pass_wall_s'])}")
    return 0 if report["passed"] == report["seeds"] else 1


def _s(wall) -> str:
    return "never" if wall is None else f"{wall:.1f} s"


def _row(run: dict) -> str:
    where = (f"passed at {run['first_pass_step']} steps, {run['first_pass_wall_s']:.1f} s" if run["passed"]
             else f"not passed in {run['env_steps']} steps, {run['wall_s']:.1f} s")
    member = "" if run["first_pass_member"] is None else f" (member {run['first_pass_member']})"
    return f"seed {run['seed']}: {where}{member}; {run['env_steps_per_s']} env steps/s"


if __name__ == "__main__":
    sys.exit(main())
