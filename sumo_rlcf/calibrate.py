"""``python -m sumo_rlcf.calibrate --data FILE.csv [--model styled|idm|both] [--out DIR]``: calibration without retraining.

Fits the style parameters (T, g_min, b_comf, v_des, a_max) of the style-conditioned RL model
(``load_model("styled")``, or ``--styled-model``) to the measured first follower by minimising
SSE(ln g), exactly as the IDM is calibrated (paper section 5.5, ``sumo_rlcf.eval.calibration``): the
simulated follower starts at the measured follower's speed and gap and drives behind the measured
leader; the same batched optimiser (differential evolution, then L-BFGS-B from several starts;
``eval.calibration.minimise_sse_ln_gap``) searches each model's admissible box (IDM:
``eval.calibration.DEFAULT_BOUNDS``; the RL model: the ranges it was trained on, the only ones where it
is defined). No training: the fitted RL driver is the shipped policy with other inputs.

Prints and writes ``DIR/calibration.json`` (per model: fitted parameters, SSE(ln g), collisions,
per-start records) and, for the RL model, ``DIR/vtype_styled.add.xml``: a SUMO vType whose tau,
minGap, decel, maxSpeed and accel are the fitted style (``rlcf.policy="styled"``).
``--out`` is checked before the fit starts and written all at once (``sumo_rlcf.util.outputs``);
data the fit cannot use (another time step than 0.1 s, under 10 s of the
follower) is refused up front (``eval.calibration.check_fit_data``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from sumo_rlcf import load_model
from sumo_rlcf.core.data import load_any
from sumo_rlcf.eval.calibrate import COMMAND, LEGACY, MODELS, SEED_MAX, STYLED_DE_RUNS, calibrate_styled, table
from sumo_rlcf.eval.calibration import DE_RUNS, calibrate_idm, check_fit_data, simulate_idm
from sumo_rlcf.model.policy import limit_blas_threads
from sumo_rlcf.model.registry import shipped_models
from sumo_rlcf.sumo.control import vtype_snippet
from sumo_rlcf.util import cli
from sumo_rlcf.util.outputs import OutputDir


def run_calibration(data: Path, out: Path, which: str = "both", styled_model: str = "styled", n_starts: int = 3,
                    maxiter: int = 40, progress=print, generations: int | None = None, seed: int = 0,
                    de_runs: int | None = None, jobs: int = 1) -> dict:
    """Calibrate the chosen models to ``data`` with the same optimiser (``generations`` of differential
    evolution, default ``DE_GENERATIONS``, then ``n_starts`` L-BFGS-B runs; ``seed`` of the evolution and the
    random starts; ``de_runs`` evolutions per model, default 1 for the IDM and ``STYLED_DE_RUNS`` for the styled
    model, up to ``jobs`` at once); write ``calibration.json`` (and the vType) into ``out``, a folder checked
    (``sumo_rlcf.util.outputs``) before anything is fitted, as the data are (``eval.calibration.check_fit_data``)."""

    if which not in MODELS:
        raise ValueError(f"--model must be one of {MODELS}, got {which!r}")
    out = Path(out)
    folder = OutputDir(out, COMMAND, LEGACY)
    limit_blas_threads(1)
    pl = load_any(data)
    check_fit_data(pl, data)
    result: dict = {"data": str(data), "platoon": pl.name, "steps": int(pl.time.size), "seed": int(seed), "models": {}}
    model = None
    if which in ("styled", "both"):
        model = load_model(styled_model)
        if not getattr(model, "style", None):
            raise ValueError(f"{styled_model} is not a style-conditioned model (load_model('styled'))")
    if which in ("idm", "both"):
        t0 = time.time()
        progress(f"calibrating IDM to {pl.name} ({pl.time.size} steps)")
        cal = calibrate_idm(pl, n_starts=n_starts, maxiter=maxiter, seed=seed, progress=progress, generations=generations,
                            de_runs=DE_RUNS if de_runs is None else de_runs, jobs=jobs)
        x = np.array([[getattr(cal.params, k) for k in ("T", "g_min", "a_max", "b_comf", "v_des")]])
        crashed = bool(
            (
                simulate_idm(x, pl.leader_pos, pl.leader_speed, float(pl.speed[1, 0]), float(pl.gap[0, 0]), pl.dt).gap
                <= 0
            ).any()
        )
        result["models"]["idm"] = {"params": cal.params.to_dict(), "sse_ln_gap": cal.sse_ln_gap, "collision": crashed,
                                   "starts": cal.starts, "wall_s": time.time() - t0}
    if model is not None:
        t0 = time.time()
        progress(
            f"calibrating the styled RL model {styled_model!r} to {pl.name} (trained range: {model.trained_range()})"
        )
        res = calibrate_styled(pl, model, n_starts=n_starts, maxiter=maxiter, seed=seed, progress=progress,
                               generations=generations, de_runs=STYLED_DE_RUNS if de_runs is None else de_runs,
                               jobs=jobs)
        result["models"]["styled"] = {**res, "model": styled_model, "wall_s": time.time() - t0}
    with folder.writing() as tmp:
        if "styled" in result["models"]:
            # a shipped name stays a name; a file becomes an absolute path (SUMO resolves relative ones from the .sumocfg)

            ref = styled_model if styled_model in shipped_models() else str(Path(styled_model).resolve())
            snippet = vtype_snippet(result["models"]["styled"]["params"], policy=ref)
            (tmp / "vtype_styled.add.xml").write_text(snippet)
            result["models"]["styled"]["vtype_file"] = str(out / "vtype_styled.add.xml")
        (tmp / "calibration.json").write_text(json.dumps(result, indent=2))
    return result


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(
        prog="python -m sumo_rlcf.calibrate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--data", required=True, type=Path, help="measured leader-follower file (canonical CSV, OpenACC, NGSIM chain)"
    )
    ap.add_argument("--model", default="both", choices=MODELS, help="which model to calibrate (default both)")
    ap.add_argument("--out", type=Path, default=Path("calibration"), help="output directory (default ./calibration)")
    ap.add_argument(
        "--styled-model", default="styled", help="the style-conditioned model (shipped name or path; default styled)"
    )
    ap.add_argument("--generations", type=cli.integer(ge=0), default=None,
                    help="differential-evolution generations before L-BFGS-B, one batched simulation each "
                         "(default: 60 for the IDM, 150 for the styled model, whose objective is rippled; "
                         "0: L-BFGS-B from random starts only)")
    ap.add_argument("--starts", type=cli.integer(ge=1), default=3,
                    help="L-BFGS-B starts per model: the first from the evolution's best, the others from the best of "
                         "48 random points (default 3)")
    ap.add_argument("--maxiter", type=cli.integer(ge=1), default=40, help="L-BFGS-B iterations per start (default 40)")
    ap.add_argument("--seed", type=cli.integer(ge=0, le=SEED_MAX, what="a seed"), default=0, help="seed of the first differential evolution and of the random "
                    "starts (default 0)")
    ap.add_argument("--de-runs", type=cli.integer(ge=1), metavar="K", help="differential evolutions per model, from seeds SEED .. "
                    "SEED+K-1, L-BFGS-B from the best (default: 1 for the IDM, 3 for the styled model, whose rippled "
                    "objective makes one evolution's end depend on its path)")
    ap.add_argument("--jobs", type=cli.integer(ge=1), default=os.cpu_count() or 1,
                    help="evolutions run at once, in forked processes (default: the CPU count)")
    args = ap.parse_args(argv)
    log = lambda m: print(m, file=sys.stderr, flush=True)
    try:
        if not args.data.is_file():
            raise ValueError(f"data file {args.data} does not exist")
        res = run_calibration(args.data, args.out, args.model, args.styled_model, args.starts, args.maxiter, log,
                              args.generations, args.seed, args.de_runs, args.jobs)
    except ValueError as exc:
        return cli.error(str(exc))
    except KeyboardInterrupt:
        return cli.interrupted(f"the calibration to {args.data} (python -m sumo_rlcf.calibrate)", cli.kept(args.out))
    print(table(res))
    print(
        f"wrote {args.out / 'calibration.json'}"
        + (f" and {args.out / 'vtype_styled.add.xml'}" if "styled" in res["models"] else "")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
