"""The gates wired to training: the checkpoint gate of a run, re-choosing a run's checkpoint under the free policy
it will ship with, the gate of a packed model, and a training run written to disk."""

from __future__ import annotations

from pathlib import Path

from sumo_rlcf.core.observation import follow_observation, free_observation
from sumo_rlcf.eval.gate import (
    GateLimits,
    GateResult,
    driver_limits,
    evaluate_free_gate,
    evaluate_gate,
    free_driver_limits,
)
from sumo_rlcf.eval.styled_gate import styled_follow_gate, styled_free_gate
from sumo_rlcf.model.policy import Model, Policy, arbitrate, load_policy
from sumo_rlcf.model.registry import load_free_policy
from sumo_rlcf.training.config import TrainConfig
from sumo_rlcf.training.teacher import Teacher


def arbitrated(free: Policy | None, follow: Policy):
    """``accel_fn(speed, accel, leader_speed, gap)`` of min(free, follow), or follow alone."""

    def fn(v, a, vl, g):
        acc = follow.accel(follow_observation(v, a, vl, g, follow.params))
        if free is not None:
            acc = arbitrate(free.accel(free_observation(v, a, free.params)), acc)
        return acc

    return fn


class BeatsTeacher:
    """A gate that also asks a checkpoint to score above the run's teacher on the same episodes (check
    ``beats_teacher``; figure ``teacher_score``): with a teacher, the gate's other checks may pass on a clone of the
    teacher alone, and the policy trained from it must be better at its reward than the teacher it started from."""

    def __init__(self, gate, teacher_score: float) -> None:
        self.gate, self.teacher_score = gate, float(teacher_score)

    def __call__(self, pol: Policy) -> GateResult:
        g = self.gate(pol)
        ok = g.figures.get("score", float("-inf")) > self.teacher_score
        g.checks["beats_teacher"] = bool(ok)
        g.figures["teacher_score"] = self.teacher_score
        g.passed = bool(g.passed and ok)
        return g


def make_gate(cfg: TrainConfig, free: Policy | None = None):
    """The gate evaluated during training: free policies settle at v_des; follow policies pass ``evaluate_gate``
    (style-conditioned ones: ``sumo_rlcf.training.gates.make_styled_gate``). With a teacher, every checkpoint must
    also score above the teacher (``BeatsTeacher``)."""
    gate = _make_gate(cfg, free)
    if not cfg.teacher:
        return gate
    teacher = Teacher(cfg.kind, cfg.reward)
    if cfg.kind == "free":
        g = evaluate_free_gate(_gated_accel(cfg, None, teacher), cfg.reward, free_driver_limits(cfg.reward))
    else:  # the checks' figures only: the teacher's advisories are not needed
        g = evaluate_gate(_gated_accel(cfg, free, teacher), cfg.reward, _follow_limits(cfg), check_free=free is not None,
                          with_advisories=False)
    return BeatsTeacher(gate, g.figures["score"])


def _gated_accel(cfg: TrainConfig, free: Policy | None, pol):
    """``accel_fn`` the gate of ``cfg`` runs for a policy (anything with ``accel`` and ``params``): a free one alone,
    a follow one arbitrated with ``free``."""
    if cfg.kind == "free":
        return lambda v, a: pol.accel(free_observation(v, a, pol.params))
    return arbitrated(free, pol)


def _follow_limits(cfg: TrainConfig) -> GateLimits:
    return driver_limits(cfg.reward, GateLimits(n_episodes=cfg.eval_episodes))


def _make_gate(cfg: TrainConfig, free: Policy | None = None):
    if cfg.style:
        return make_styled_gate(cfg, free)
    if cfg.kind == "free":
        limits = free_driver_limits(cfg.reward)
        return lambda pol: evaluate_free_gate(_gated_accel(cfg, None, pol), cfg.reward, limits)
    limits = _follow_limits(cfg)
    if cfg.population > 1:
        return lambda pol: staged_gate(_gated_accel(cfg, free, pol), cfg.reward, limits, free is not None)
    return lambda pol: evaluate_gate(_gated_accel(cfg, free, pol), cfg.reward, limits, check_free=free is not None)


def staged_gate(accel_fn, params, limits: GateLimits, check_free: bool) -> GateResult:
    """The gate's checks first, the advisories only for a checkpoint that passes them: a population's many
    checkpoints are judged at a third of the cost, and every passing one has its complete gate record."""
    g = evaluate_gate(accel_fn, params, limits, check_free=check_free, with_advisories=False)
    return evaluate_gate(accel_fn, params, limits, check_free=check_free) if g.passed else g


def run_training(cfg: TrainConfig, out: Path, progress: bool = True):
    """Train, keep the best checkpoint, write ``policy.safetensors``, ``train_log.json``, ``learning_curve.png``."""
    from sumo_rlcf.training.td3 import save_run, train  # torch: loaded only when training

    free = load_free_policy(cfg.free_policy) if (cfg.kind == "follow" and cfg.free_policy) else None
    result = train(cfg, make_gate(cfg, free), progress=progress)
    save_run(result, Path(out))
    return result


def reselect(run_dir: str | Path, free: Policy, limits: GateLimits | None = None) -> tuple[Policy, GateResult, int]:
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
            g = styled_follow_gate(pol, free, pol.params, (limits or GateLimits()).n_episodes)
        else:
            lim = driver_limits(pol.params) if limits is None else limits
            g = evaluate_gate(arbitrated(free, pol), pol.params, lim, check_free=True)
        key = g.key()
        if best is None or key > best[0]:
            best = (key, pol, g, int(f.stem.split("_")[1]))
    return best[1], best[2], best[3]


def model_gate(model: Model, limits: GateLimits | None = None) -> GateResult:
    """The synthetic gate on a full arbitrated model, its limits scaled to the model's driver (``driver_limits``) unless
    given (a style-conditioned one: ``styled_follow_gate`` of the model as it drives, its policy fed through its
    time-gap map and follow v_des band)."""
    limits = driver_limits(model.params) if limits is None else limits
    if model.follow.style:
        return styled_follow_gate(model.follow, model.free, model.params, limits.n_episodes, fed=model.policy_inputs)
    return evaluate_gate(model.acceleration, model.params, limits, check_free=True)


def make_styled_gate(cfg, free: Policy | None = None):
    """The gate evaluated every ``eval_every`` steps of a styled training run."""
    if cfg.kind == "free":
        return lambda pol: styled_free_gate(pol, cfg.reward)
    return lambda pol: styled_follow_gate(pol, free, cfg.reward, cfg.eval_episodes)
