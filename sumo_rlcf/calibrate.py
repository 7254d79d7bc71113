"""``python -m sumo_rlcf.calibrate --data FILE.csv [--model styled|idm|both] [--out DIR]``: calibration without retraining.

Fits the style parameters (T, g_min, b_comf, v_des, a_max) of the style-conditioned RL model
(``load_model("styled")``, or ``--styled-model``) to the measured first follower by minimising
SSE(ln g), exactly as the IDM is calibrated (paper section 5.5, ``sumo_rlcf.calibration``): the
simulated follower starts at the measured follower's speed and gap and drives behind the measured
leader; the same batched optimiser (differential evolution, then L-BFGS-B from several starts;
``calibration.minimise_sse_ln_gap``) searches each model's admissible box (IDM:
``calibration.DEFAULT_BOUNDS``; the RL model: the ranges it was trained on, the only ones where it
is defined). No training: the fitted RL driver is the shipped policy with other inputs.

Prints and writes ``DIR/calibration.json`` (per model: fitted parameters, SSE(ln g), collisions,
per-start records) and, for the RL model, ``DIR/vtype_styled.add.xml``: a SUMO vType whose tau,
minGap, decel, maxSpeed and accel are the fitted style (``rlcf.policy="styled"``).
``--out`` is checked before the fit starts and written all at once (``sumo_rlcf.outputs``);
data the fit cannot use (another time step than 0.1 s, under 10 s of the
follower) is refused up front (``calibration.check_fit_data``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from sumo_rlcf import cli
from sumo_rlcf.outputs import Legacy, OutputDir
from sumo_rlcf.sumo.control import STYLE_ATTRS

MODELS = ("styled", "idm", "both")
COMMAND = "calibrate"
LEGACY = Legacy("calibration.json", ("calibration.json", "vtype_styled.add.xml"))
"""An output folder from before the marker: ``calibration.json`` and at most the vType beside it."""
SEED_MAX = 2**32 - 1
"""The optimisers' seeds are numpy seeds."""
STYLED_DE_GENERATIONS = 150
"""Differential-evolution generations of the styled fit (the IDM's: ``calibration.DE_GENERATIONS``, 60). The
policy's SSE(ln g) over its styles is rippled: on the human-driven OpenACC follower, 60 generations left the
first styled model at 439.53 and 150 reached 416.97 before L-BFGS-B (README); the IDM's smooth objective ends at the
same 433.36 from every start."""
STYLED_DE_RUNS = 3
"""Differential evolutions of the styled fit, from seeds ``seed`` .. ``seed + 2`` (the IDM's:
``calibration.DE_RUNS``, 1); L-BFGS-B polishes the best. Where one evolution ends depends on its path: with the
map's T inputs extended above the trained range (which leaves the objective unchanged wherever the fit is
decided) the first styled model's evolution of seed 0 ends at 445.84 on the human-driven OpenACC follower (the map
within the trained range: 416.97), those of seeds 1 and 2 at 416.38 and 416.76, next to the earlier optimum
(README)."""
VTYPE_ATTRS = {k: attrs[-1] for k, attrs in STYLE_ATTRS.items() if attrs}
"""Style parameter -> the SUMO vType attribute written for it: the last of those ``sumo_rlcf.sumo.control`` reads
(``maxSpeed`` for v_des); a style parameter without one is written as its ``rlcf.*`` param."""


def calibrate_styled(
    platoon, model, n_starts: int = 3, n_screen: int = 48, maxiter: int = 40, seed: int = 0, progress=None,
    generations: int | None = None, de_runs: int = STYLED_DE_RUNS, jobs: int = 1,
) -> dict:  # fmt: skip
    """Fit the style of a ``StyledModel`` to the measured first follower of ``platoon``: SSE(ln g), with the
    optimiser of the IDM calibration (``calibration.minimise_sse_ln_gap``; ``generations`` None:
    ``STYLED_DE_GENERATIONS``)."""
    from sumo_rlcf.calibration import measured_gap, minimise_sse_ln_gap

    data_gap = measured_gap(platoon)
    names = model.style.names
    bounds = {k: model.style.bounds(k) for k in names}

    def simulate_rows(x: np.ndarray) -> np.ndarray:
        # L-BFGS-B stays in the box; clip the last ulp so the model's range check never trips
        return replay_styled(platoon, model, {k: np.clip(x[:, i], *bounds[k]) for i, k in enumerate(names)}, x.shape[0])

    best, sse, starts = minimise_sse_ln_gap(
        simulate_rows, data_gap, names, bounds, n_starts, n_screen, maxiter, seed, progress,
        STYLED_DE_GENERATIONS if generations is None else generations, de_runs, jobs,
    )
    best = {k: float(np.clip(v, *bounds[k])) for k, v in best.items()}
    crashed = bool((simulate_rows(np.array([[best[k] for k in names]]))[0] <= 0).any())
    return {
        "params": best,
        "sse_ln_gap": sse,
        "collision": crashed,
        "bounds": bounds,
        "starts": starts,
        "n_steps": int(data_gap.size),
    }


def replay_styled(platoon, model, style: dict, n: int = 1) -> np.ndarray:
    """Gaps ``(n, steps)`` of ``n`` followers with ``style`` (scalars or ``(n,)`` arrays) behind the measured leader of
    ``platoon``, each starting at the measured first follower's speed and gap (as the calibration simulates it)."""
    return replay_styled_trajectory(platoon, model, style, n).gap


def replay_styled_trajectory(platoon, model, style: dict, n: int = 1):
    """The whole ``simulate.Trajectory`` of ``replay_styled``'s followers."""
    from sumo_rlcf.simulate import follow

    lx, lv = platoon.leader_pos, platoon.leader_speed
    v0, g0 = float(platoon.speed[1, 0]), float(platoon.gap[0, 0])
    return follow(model.with_style(**style), np.tile(lx, (n, 1)), np.tile(lv, (n, 1)), np.full(n, v0), np.full(n, g0), 0.0,
                  platoon.dt)  # fmt: skip


def vtype_snippet(style: dict[str, float], vtype_id: str = "rlcf_calibrated", policy: str = "styled") -> str:
    """A SUMO ``<vType>`` that drives with the styled policy and the given style."""
    attrib = {"id": vtype_id, **{VTYPE_ATTRS[k]: f"{v:.4g}" for k, v in style.items() if k in VTYPE_ATTRS}}
    el = ET.Element("vType", attrib)
    ET.SubElement(el, "param", {"key": "rlcf.policy", "value": policy})
    for k, v in style.items():  # style inputs without a SUMO attribute (the gap tolerance): rlcf.* params
        if k not in VTYPE_ATTRS:
            ET.SubElement(el, "param", {"key": f"rlcf.{k}", "value": f"{v:.4g}"})
    root = ET.Element("additional")
    root.append(el)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


def run_calibration(data: Path, out: Path, which: str = "both", styled_model: str = "styled", n_starts: int = 3,
                    maxiter: int = 40, progress=print, generations: int | None = None, seed: int = 0,
                    de_runs: int | None = None, jobs: int = 1) -> dict:  # fmt: skip
    """Calibrate the chosen models to ``data`` with the same optimiser (``generations`` of differential
    evolution, default ``DE_GENERATIONS``, then ``n_starts`` L-BFGS-B runs; ``seed`` of the evolution and the
    random starts; ``de_runs`` evolutions per model, default 1 for the IDM and ``STYLED_DE_RUNS`` for the styled
    model, up to ``jobs`` at once); write ``calibration.json`` (and the vType) into ``out``, a folder checked
    (``sumo_rlcf.outputs``) before anything is fitted, as the data are (``calibration.check_fit_data``)."""
    from sumo_rlcf import load_model
    from sumo_rlcf.calibration import DE_RUNS, calibrate_idm, check_fit_data, simulate_idm
    from sumo_rlcf.data import load_any
    from sumo_rlcf.policy import limit_blas_threads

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
                            de_runs=DE_RUNS if de_runs is None else de_runs, jobs=jobs)  # fmt: skip
        x = np.array([[getattr(cal.params, k) for k in ("T", "g_min", "a_max", "b_comf", "v_des")]])
        crashed = bool(
            (
                simulate_idm(x, pl.leader_pos, pl.leader_speed, float(pl.speed[1, 0]), float(pl.gap[0, 0]), pl.dt).gap
                <= 0
            ).any()
        )
        result["models"]["idm"] = {"params": cal.params.to_dict(), "sse_ln_gap": cal.sse_ln_gap, "collision": crashed,
                                   "starts": cal.starts, "wall_s": time.time() - t0}  # fmt: skip
    if model is not None:
        t0 = time.time()
        progress(
            f"calibrating the styled RL model {styled_model!r} to {pl.name} (trained range: {model.trained_range()})"
        )
        res = calibrate_styled(pl, model, n_starts=n_starts, maxiter=maxiter, seed=seed, progress=progress,
                               generations=generations, de_runs=STYLED_DE_RUNS if de_runs is None else de_runs,
                               jobs=jobs)  # fmt: skip
        result["models"]["styled"] = {**res, "model": styled_model, "wall_s": time.time() - t0}
    with folder.writing() as tmp:
        if "styled" in result["models"]:
            # a shipped name stays a name; a file becomes an absolute path (SUMO resolves relative ones from the .sumocfg)
            from sumo_rlcf.policy import shipped_models

            ref = styled_model if styled_model in shipped_models() else str(Path(styled_model).resolve())
            snippet = vtype_snippet(result["models"]["styled"]["params"], policy=ref)
            (tmp / "vtype_styled.add.xml").write_text(snippet)
            result["models"]["styled"]["vtype_file"] = str(out / "vtype_styled.add.xml")
        (tmp / "calibration.json").write_text(json.dumps(result, indent=2))
    return result


def table(result: dict) -> str:
    lines = [
        f"calibrated to {result['platoon']} ({result['steps']} steps)",
        f"{'model':8s} {'SSE(ln g)':>10s}  parameters",
    ]
    for name, r in result["models"].items():
        pars = ", ".join(f"{k}={v:.3f}" for k, v in r["params"].items())
        lines.append(f"{name:8s} {r['sse_ln_gap']:10.2f}  {pars}{'  (collides)' if r['collision'] else ''}")
    return "\n".join(lines)


def report_calibration(rep, result: dict, path: Path) -> dict:
    """Add a ``calibration.json`` to a validation report (``sumo_rlcf.validate --calibration``); returns the summary."""
    models = result.get("models", {})
    rep.text(f"From `{path}`: both models calibrated to {result['platoon']} ({result['steps']} steps) by minimising SSE(ln g) "
             f"with the same optimiser (differential evolution, then L-BFGS-B); the RL model is the style-conditioned policy "
             f"`{models.get('styled', {}).get('model', '-')}` with fitted style inputs, not retrained (`python -m sumo_rlcf.calibrate`).")  # fmt: skip
    names = ("T", "g_min", "b_comf", "v_des", "a_max")
    rep.table(["model", "SSE(ln g)", *names, "collision"],
              [[m, r["sse_ln_gap"], *(r["params"].get(k) for k in names), r["collision"]] for m, r in models.items()])  # fmt: skip
    if "styled" in models and "idm" in models:
        rl, idm = models["styled"]["sse_ln_gap"], models["idm"]["sse_ln_gap"]
        rep.check("styled RL SSE(ln g) below IDM's, each calibrated to the same follower", rl < idm and not models["styled"]["collision"],
                  f"RL {rl:.2f}, IDM {idm:.2f}", "paper Table 5 (retrained RL): 389.10 vs 418.05")  # fmt: skip
    else:
        rep.check("styled RL SSE(ln g) below IDM's", None, "needs --model both")
    return {m: {"sse_ln_gap": r["sse_ln_gap"], "params": r["params"]} for m, r in models.items()}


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
                         "48 random points (default 3)")  # fmt: skip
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
                              args.generations, args.seed, args.de_runs, args.jobs)  # fmt: skip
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
