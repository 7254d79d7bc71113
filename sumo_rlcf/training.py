"""Library side of the ``train`` and ``pack`` commands: gates wired to policies, runs written to disk."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sumo_rlcf.config import TrainConfig
from sumo_rlcf.gate import GateLimits, GateResult, evaluate_free_gate, evaluate_gate
from sumo_rlcf.observation import follow_observation, free_observation
from sumo_rlcf.policy import Model, Policy, load_model, load_policy

KIND_WORDS = {"free": "free-driving", "follow": "car-following"}


def load_kind_policy(path: str | Path, kind: str) -> Policy:
    """A policy of ``kind`` (``"free"`` or ``"follow"``) from a policy file or from that half of a model (file or
    shipped name)."""
    p = Path(path)
    if p.is_file():
        try:
            pol = load_policy(p)
        except ValueError:
            return getattr(load_model(p), kind)
        if pol.kind != kind:
            raise ValueError(f"{p} holds a {pol.kind} policy, not a {KIND_WORDS[kind]} one")
        return pol
    return getattr(load_model(str(path)), kind)


def load_free_policy(path: str | Path) -> Policy:
    """A free-driving policy from a policy file or from the free half of a model (file or shipped name)."""
    return load_kind_policy(path, "free")


def arbitrated(free: Policy | None, follow: Policy):
    """``accel_fn(speed, accel, leader_speed, gap)`` of min(free, follow), or follow alone."""

    def fn(v, a, vl, g):
        acc = follow.accel(follow_observation(v, a, vl, g, follow.params))
        if free is not None:
            acc = np.minimum(acc, free.accel(free_observation(v, a, free.params)))
        return acc

    return fn


def make_gate(cfg: TrainConfig, free: Policy | None = None):
    """The gate evaluated during training: free policies settle at v_des; follow policies pass ``evaluate_gate``
    (style-conditioned ones: ``sumo_rlcf.styled.make_styled_gate``)."""
    if cfg.style:
        from sumo_rlcf.styled import make_styled_gate

        return make_styled_gate(cfg, free)
    if cfg.kind == "free":
        return lambda pol: evaluate_free_gate(lambda v, a: pol.accel(free_observation(v, a, pol.params)), cfg.reward)
    limits = GateLimits(n_episodes=cfg.eval_episodes)
    return lambda pol: evaluate_gate(arbitrated(free, pol), cfg.reward, limits, check_free=free is not None)


def run_training(cfg: TrainConfig, out: Path, progress: bool = True):
    """Train, keep the best checkpoint, write ``policy.safetensors``, ``train_log.json``, ``learning_curve.png``."""
    from sumo_rlcf.agents.td3 import save_run, train

    free = load_free_policy(cfg.free_policy) if (cfg.kind == "follow" and cfg.free_policy) else None
    result = train(cfg, make_gate(cfg, free), progress=progress)
    save_run(result, Path(out))
    return result


def reselect(run_dir: str | Path, free: Policy, limits: GateLimits = GateLimits()) -> tuple[Policy, GateResult, int]:
    """Choose a follow run's best checkpoint again, gated with the given free policy.

    The follow policy trains without the free one; only the gate arbitrates
    them, so the final choice is made with the free policy it will ship with.
    Key as in training (GateResult.key).
    """
    files = sorted((Path(run_dir) / "checkpoints").glob("step_*.safetensors"))
    if not files:
        raise ValueError(f"{run_dir} has no checkpoints/step_*.safetensors to choose from")
    best = None
    for f in files:
        pol = load_policy(f)
        if pol.style:
            from sumo_rlcf.styled import styled_follow_gate

            g = styled_follow_gate(pol, free, pol.params, limits.n_episodes)
        else:
            g = evaluate_gate(arbitrated(free, pol), pol.params, limits, check_free=True)
        key = g.key()
        if best is None or key > best[0]:
            best = (key, pol, g, int(f.stem.split("_")[1]))
    return best[1], best[2], best[3]


def model_gate(model: Model, limits: GateLimits = GateLimits()) -> GateResult:
    """The synthetic gate on a full arbitrated model (a style-conditioned one: ``styled_follow_gate`` of the model as
    it drives, its policy fed through its time-gap map and follow v_des band)."""
    if model.follow.style:
        from sumo_rlcf.styled import styled_follow_gate

        return styled_follow_gate(model.follow, model.free, model.params, limits.n_episodes, fed=model.policy_inputs)
    return evaluate_gate(model.acceleration, model.params, limits, check_free=True)


def pack(free_path: str | Path, follow_path: str | Path, name: str, out: str | Path, time_gap_map: bool = True,
         follow_v_des: tuple[float, float] | None | str = "default", map_seed: int | None = None,
         map_t_above: int | None = None, map_t_below: int | None = None, map_leaders: str | None = None) -> tuple[Model, GateResult]:  # fmt: skip
    """Combine a free and a follow policy into a model file, with the gate's verdict in its metadata.

    ``follow_path`` may be a training run directory: its best checkpoint under
    this free policy is chosen (:func:`reselect`). A styled pair whose follow policy takes v_des feeds it
    v_des clipped into ``follow_v_des`` (``"default"``: ``time_gap_map.FOLLOW_V_DES_BAND``; None: each driver's
    own), and one that takes T gets its time-gap map fitted (``sumo_rlcf.time_gap_map``, behind smooth leaders of
    ``map_seed``, default ``MAP_SEED``, with ``map_t_above`` T-input nodes above the trained range, default
    ``MAP_T_ABOVE``, and ``map_t_below`` below it, default as far down as training drew T: the ``t_below_drawn``
    nodes and the lowest T drawn, ``t_floor_drawn``;
    ``map_leaders``: ``MAP_LEADERS`` by default) unless
    ``time_gap_map`` is False.
    """
    free = load_free_policy(free_path)
    if Path(follow_path).is_dir():
        follow, _, _ = reselect(follow_path, free)
    else:
        follow = load_policy(follow_path)
    if follow.kind != "follow":
        raise ValueError(f"{follow_path} holds a {follow.kind} policy, not a car-following one")
    if follow.style:
        from sumo_rlcf.styled import StyledModel
        from sumo_rlcf.time_gap_map import (FOLLOW_V_DES_BAND, MAP_GRID, MAP_LEADERS, MAP_SEED, MAP_T_ABOVE,
                                            fit_time_gap_map, t_below_drawn, t_floor_drawn)  # fmt: skip

        model = StyledModel(free, follow, name=name)
        if follow_v_des == "default":
            follow_v_des = FOLLOW_V_DES_BAND if "v_des" in follow.style.input_names else None
        model = model.with_follow_v_des(follow_v_des)
        if time_gap_map and "T" in follow.style.input_names:
            above = MAP_T_ABOVE if map_t_above is None else map_t_above
            if map_t_below is None:  # as far down as training drew T
                below, floor = t_below_drawn(follow.style, MAP_GRID["T"]), t_floor_drawn(follow.style, MAP_GRID["T"])
            else:
                below, floor = map_t_below, None
            model = model.with_time_gap_map(fit_time_gap_map(model, seed=MAP_SEED if map_seed is None else map_seed,
                                                             t_above=above, t_below=below,
                                                             leaders=map_leaders or MAP_LEADERS, t_floor=floor))  # fmt: skip
    else:
        model = Model(free, follow, name=name)
    g = model_gate(model)
    model.meta["gate"] = g.to_dict()
    model.save(out)
    return model, g
