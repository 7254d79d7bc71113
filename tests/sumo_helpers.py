"""Helpers for the SUMO tests: a hand-built, deterministic model file and scenario folders."""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np

from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.model.policy import Model, Policy

REPO = Path(__file__).resolve().parents[1]
NETWORKS = REPO / "networks"


def _signed_linear(w: np.ndarray, b: float, hidden: list[int]) -> list[tuple[np.ndarray, np.ndarray]]:
    """ReLU layers that compute ``w . x + b`` exactly (as relu(z) - relu(-z)), then the output layer."""
    layers = []
    dim_in = w.size
    w1 = np.zeros((hidden[0], dim_in))
    b1 = np.zeros(hidden[0])
    w1[0], b1[0], w1[1], b1[1] = w, b, -w, -b
    layers.append((w1, b1))
    for h_prev, h in pairwise(hidden):
        wk = np.zeros((h, h_prev))
        wk[0, 0], wk[0, 1], wk[1, 0], wk[1, 1] = 1.0, -1.0, -1.0, 1.0
        layers.append((wk, np.zeros(h)))
    wo = np.zeros((1, hidden[-1]))
    wo[0, 0], wo[0, 1] = 1.0, -1.0
    layers.append((wo, np.zeros(1)))
    return layers


def linear_model(
    params: RewardParams | None = None, k_gap: float = 2.0, k_dv: float = 3.0, k_free: float = 3.0
) -> Model:
    """A safe, smooth stand-in for a trained model, built from the same layers the trainer ships.

    Follow actor: ``tanh(k_gap (g - g_min - v T)/g_max + k_dv (v_l - v)/v_des)``;
    free actor: ``tanh(k_free (1 - v/v_des))``; both mapped to ``min(9 a, 2)`` and arbitrated by ``min``.
    """
    params = params or RewardParams()
    meta = {"reward_params": params.to_dict()}
    gm, vd = params.g_max, params.v_des
    # follow observation [v/v_des, (a - a_min)/(a_max - a_min), (v_l - v)/v_des, g/g_max]
    w = np.array([-k_gap * params.T * vd / gm, 0.0, k_dv, k_gap])
    follow = Policy("follow", _signed_linear(w, -k_gap * params.g_min / gm, [32, 32]), meta)
    free = Policy("free", _signed_linear(np.array([-k_free, 0.0]), k_free, [16]), meta)
    return Model(free, follow, name="linear-test")


def save_linear_model(path: Path, **kw) -> Path:
    linear_model(**kw).save(path)
    return path


def write_scenario(folder: Path, routes: str, net: str = "straight", end_s: float = 60.0, processing: str = "") -> Path:
    """A scenario folder: ``routes.rou.xml`` (the ``<routes>`` body given) and ``test.sumocfg`` on a repo network."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "routes.rou.xml").write_text(f"<routes>\n{routes}\n</routes>\n")
    cfg = folder / "test.sumocfg"
    cfg.write_text(
        "<configuration>\n"
        f'  <input><net-file value="{NETWORKS / net / (net + ".net.xml")}"/><route-files value="routes.rou.xml"/></input>\n'
        f'  <time><begin value="0"/><end value="{end_s}"/><step-length value="0.1"/></time>\n'
        f'  <processing><step-method.ballistic value="true"/>{processing}</processing>\n'
        "</configuration>\n"
    )
    return cfg


RL_VTYPE = (
    '<vType id="rl" length="5" minGap="{min_gap}" maxSpeed="30" carFollowModel="IDM" accel="2" decel="2" tau="{tau}"{extra}>'
    '<param key="rlcf.policy" value="{policy}"/></vType>'
)


def rl_vtype(policy: Path | str, min_gap: float = 2.0, extra: str = "", tau: float = 1.5) -> str:
    """An RL vType; ``tau`` is only for SUMO's insertion check (a small one lets vehicles start close)."""
    return RL_VTYPE.format(policy=policy, min_gap=min_gap, extra=extra, tau=tau)


def leader_vtype(profile: str, vid: str = "lead") -> str:
    return f'<vType id="{vid}" length="5" minGap="2" maxSpeed="40"><param key="rlcf.speed_profile" value="{profile}"/></vType>'


def rows_of(csv_path: Path, vehicle: str) -> list[dict]:
    import csv

    with csv_path.open() as f:
        return [r for r in csv.DictReader(f) if r["vehicle"] == vehicle]
