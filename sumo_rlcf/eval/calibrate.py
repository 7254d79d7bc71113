"""Calibration of a style-conditioned model without retraining: its style inputs fitted to a measured follower
by minimising SSE(ln g), exactly as the IDM is calibrated (the ``calibrate`` command's library)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sumo_rlcf.core.rollout import follow
from sumo_rlcf.eval.calibration import measured_gap, minimise_sse_ln_gap
from sumo_rlcf.util.outputs import Legacy

MODELS = ("styled", "idm", "both")
COMMAND = "calibrate"
LEGACY = Legacy("calibration.json", ("calibration.json", "vtype_styled.add.xml"))
"""An output folder from before the marker: ``calibration.json`` and at most the vType beside it."""
SEED_MAX = 2**32 - 1
"""The optimisers' seeds are numpy seeds."""
STYLED_DE_GENERATIONS = 150
"""Differential-evolution generations of the styled fit (the IDM's: ``eval.calibration.DE_GENERATIONS``, 60). The
policy's SSE(ln g) over its styles is rippled: on the human-driven OpenACC follower, 60 generations left the
first styled model at 439.53 and 150 reached 416.97 before L-BFGS-B (README); the IDM's smooth objective ends at the
same 433.36 from every start."""
STYLED_DE_RUNS = 3
"""Differential evolutions of the styled fit, from seeds ``seed`` .. ``seed + 2`` (the IDM's:
``eval.calibration.DE_RUNS``, 1); L-BFGS-B polishes the best. Where one evolution ends depends on its path: with the
map's T inputs extended above the trained range (which leaves the objective unchanged wherever the fit is
decided) the first styled model's evolution of seed 0 ends at 445.84 on the human-driven OpenACC follower (the map
within the trained range: 416.97), those of seeds 1 and 2 at 416.38 and 416.76, next to the earlier optimum
(README)."""


def calibrate_styled(
    platoon, model, n_starts: int = 3, n_screen: int = 48, maxiter: int = 40, seed: int = 0, progress=None,
    generations: int | None = None, de_runs: int = STYLED_DE_RUNS, jobs: int = 1,
) -> dict:
    """Fit the style of a ``StyledModel`` to the measured first follower of ``platoon``: SSE(ln g), with the
    optimiser of the IDM calibration (``eval.calibration.minimise_sse_ln_gap``; ``generations`` None:
    ``STYLED_DE_GENERATIONS``)."""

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
    """The whole ``core.rollout.Trajectory`` of ``replay_styled``'s followers."""

    lx, lv = platoon.leader_pos, platoon.leader_speed
    v0, g0 = float(platoon.speed[1, 0]), float(platoon.gap[0, 0])
    return follow(model.with_style(**style), np.tile(lx, (n, 1)), np.tile(lv, (n, 1)), np.full(n, v0), np.full(n, g0), 0.0,
                  platoon.dt)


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
             f"`{models.get('styled', {}).get('model', '-')}` with fitted style inputs, not retrained (`python -m sumo_rlcf.calibrate`).")
    names = ("T", "g_min", "b_comf", "v_des", "a_max")
    rep.table(["model", "SSE(ln g)", *names, "collision"],
              [[m, r["sse_ln_gap"], *(r["params"].get(k) for k in names), r["collision"]] for m, r in models.items()])
    if "styled" in models and "idm" in models:
        rl, idm = models["styled"]["sse_ln_gap"], models["idm"]["sse_ln_gap"]
        rep.check("styled RL SSE(ln g) below IDM's, each calibrated to the same follower", rl < idm and not models["styled"]["collision"],
                  f"RL {rl:.2f}, IDM {idm:.2f}", "paper Table 5 (retrained RL): 389.10 vs 418.05")
    else:
        rep.check("styled RL SSE(ln g) below IDM's", None, "needs --model both")
    return {m: {"sse_ln_gap": r["sse_ln_gap"], "params": r["params"]} for m, r in models.items()}


