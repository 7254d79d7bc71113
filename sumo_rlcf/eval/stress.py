"""The stress suite: families of adversarial leaders (cut-ins, emergency stops, stop-and-go, ...) and what each
model does behind them, beside an oracle that brakes at -9 m/s^2 and the IDM (beyond the paper)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sumo_rlcf.core.dynamics import DT_S
from sumo_rlcf.core.episodes import ou_episodes
from sumo_rlcf.core.leader import OUParams
from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.core.rollout import AccelFn, follow_speed_profile
from sumo_rlcf.core.safety import time_to_collision
from sumo_rlcf.eval.experiments import idm_follower, idm_like
from sumo_rlcf.util.outputs import Legacy

COMMAND = "stress"
LEGACY = Legacy("stress.json", ("stress.json",))
"""An output folder from before the marker: ``stress.json`` alone."""


A_BRAKE = -9.0
CLEAR_MARGIN_M = 1.0
"""A scenario is *clearly* avoidable when the oracle stops at least this far behind the leader, m."""


@dataclass
class Family:
    name: str
    leader_speed: np.ndarray
    """(n, T+1) m/s."""
    speed0: np.ndarray
    gap0: np.ndarray
    latency_steps: int
    """Steps before the danger is visible to any causal follower (for the oracle)."""
    labels: list[str]


def _braking(v0: np.ndarray, decel: np.ndarray, steps: int, start_step: int = 0) -> np.ndarray:
    k = np.maximum(np.arange(steps + 1) - start_step, 0)
    return np.maximum(v0[:, None] - decel[:, None] * k[None] * DT_S, 0.0)


def emergency_family(params: RewardParams, quick: bool = False) -> Family:
    """Leader and follower at the same speed, 0.25-1.5 x the equilibrium gap apart; the leader brakes at -9 m/s^2."""
    p = params
    speeds = np.arange(0.5, p.v_des + 1e-9, 0.5) if not quick else np.array([5.0, p.v_des])
    factors = np.array([0.25, 0.5, 0.75, 1.0, 1.5]) if not quick else np.array([0.5, 1.0])
    v, f = (a.ravel() for a in np.meshgrid(speeds, factors, indexing="ij"))
    g = f * (p.g_min + p.T * v)
    return Family("emergency", _braking(v, np.full(v.size, -A_BRAKE), 150), v, g, 1,
                  [f"v={a:g} m/s, gap {b:g} x equilibrium" for a, b in zip(v, f)])


def scenario_families(params: RewardParams, quick: bool = False, seed: int = 0) -> list[Family]:
    p = params
    fams = [emergency_family(p, quick)]

    vf_axis = np.arange(1.0, p.v_des + 1e-9, 1.0) if not quick else np.array([5.0, p.v_des])
    g_axis = np.arange(1.0, 20.01, 1.0) if not quick else np.array([2.0, 8.0])
    frac_axis = np.array([0.0, 0.25, 0.5, 0.75, 1.0]) if not quick else np.array([0.0, 0.5])
    dec_axis = np.array([0.0, 3.0])
    vf, g0, fr, dec = (a.ravel() for a in np.meshgrid(vf_axis, g_axis, frac_axis, dec_axis, indexing="ij"))
    fams.append(Family("cut_in", _braking(fr * vf, dec, 200), vf, g0, 0,
                       [f"v={a:g} m/s, gap {b:g} m, leader at {c:.0%} braking {d:g} m/s^2" for a, b, c, d in zip(vf, g0, fr, dec)]))

    d = np.arange(5.0, 200.01, 5.0) if not quick else np.array([10.0, 50.0, 150.0])
    vs = np.array([p.v_des, 1.2 * p.v_des])
    v, d = (a.ravel() for a in np.meshgrid(vs, d, indexing="ij"))
    fams.append(Family("standing", np.zeros((v.size, 400)), v, d, 0, [f"v={a:g} m/s, standing leader {b:g} m ahead" for a, b in zip(v, d)]))

    n = 500 if not quick else 20
    for mult in (1.5, 2.0, 3.0):
        ou = OUParams(sigma=OUParams().sigma * mult)
        lv, v0, g0 = ou_episodes(n, p, seed + int(mult * 10), ou=ou)
        fams.append(Family(f"ou_sigma_x{mult:g}", lv, v0, g0, 0, [f"OU sigma x{mult:g} #{i}" for i in range(n)]))
    return fams


def _oracle(latency_steps: int) -> AccelFn:
    calls = {"n": 0}

    def fn(v, a, vl, g):
        calls["n"] += 1
        return np.zeros_like(v) if calls["n"] <= latency_steps else np.full_like(v, A_BRAKE)

    return fn


@dataclass
class FamilyResult:
    family: str
    model: str
    n: int
    collisions: int
    avoidable: int
    collisions_avoidable: int
    collisions_clear: int
    """Collisions where the oracle keeps at least ``CLEAR_MARGIN_M``."""
    min_gap_m: float
    min_ttc_s: float
    worst: str


def evaluate_family(fam: Family, name: str, accel_fn: AccelFn) -> FamilyResult:
    tr = follow_speed_profile(accel_fn, fam.leader_speed, fam.speed0, fam.gap0)
    oracle = follow_speed_profile(_oracle(fam.latency_steps), fam.leader_speed, fam.speed0, fam.gap0)
    avoidable = ~oracle.collided
    crashed = tr.collided
    ttc = time_to_collision(tr.gap, tr.speed, fam.leader_speed)
    alive = np.cumprod(tr.gap > 0, axis=1).astype(bool)
    min_gap = tr.gap.min(axis=1)
    worst = int(np.argmin(np.where(avoidable, min_gap, np.inf))) if avoidable.any() else int(np.argmin(min_gap))
    return FamilyResult(fam.name, name, int(crashed.size), int(crashed.sum()), int(avoidable.sum()),
                        int((crashed & avoidable).sum()), int((crashed & (oracle.gap.min(axis=1) >= CLEAR_MARGIN_M)).sum()),
                        float(min_gap[avoidable].min()) if avoidable.any() else float("nan"),
                        float(np.where(alive, ttc, np.inf)[avoidable].min()) if avoidable.any() else float("nan"),
                        f"{fam.labels[worst]} (min gap {min_gap[worst]:.2f} m)")


def run_stress(model, quick: bool = False, include_idm: bool = True) -> list[FamilyResult]:
    """Every family for the model ("RL"; with its emergency brake unless the model was built without), the
    two policies alone ("RL-policies", the paper's arbitration, for reference) and the same-parameter IDM."""

    fns = {"RL": model.acceleration}
    if getattr(model, "emergency_brake", False):
        fns["RL-policies"] = model.policies_only().acceleration
    if include_idm:
        fns["IDM"] = idm_follower(idm_like(model.params))
    out = []
    for fam in scenario_families(model.params, quick):
        for name, fn in fns.items():
            out.append(evaluate_family(fam, name, fn))
    return out


