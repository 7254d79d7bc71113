"""Typed training configuration, loaded from the TOML files in ``training/``.

A shipped policy carries this whole configuration in its metadata, so the
file alone says how it was made.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from sumo_rlcf.core.episodes import EnvConfig
from sumo_rlcf.core.leader import OUParams
from sumo_rlcf.core.observation import StyleRanges
from sumo_rlcf.core.reward import RewardParams, reject_unknown_fields
from sumo_rlcf.training.teacher import TEACHERS
from sumo_rlcf.util.outputs import Legacy

TRAINING_DIR = Path(__file__).resolve().parents[2] / "training"
"""The repository's ``training/`` configs (present in a clone and an editable install)."""


@dataclass
class AlgoConfig:
    """TD3 hyper-parameters; DDPG is the preset ``n_critics=1, target_noise=0, policy_delay=1``."""

    algorithm: str = "td3"
    """'td3' or 'ddpg' (a preset of the fields below; explicit fields still override)."""
    n_critics: int = 2
    """Critics whose minimum forms the target (1 = DDPG)."""
    target_noise: float = 0.2
    """Std of the target-policy smoothing noise, in actor units [-1, 1] (0 = DDPG)."""
    target_noise_clip: float = 0.5
    """Clip of that noise, actor units."""
    policy_delay: int = 2
    """Critic updates per actor/target update (1 = DDPG)."""
    n_step: int = 1
    """Steps summed into each critic target before bootstrapping (1 = the paper's one-step target)."""
    gamma: float = 0.95
    """Reward discount per 0.1 s step (paper Table 2)."""
    tau: float = 0.005
    """Soft target update rate (paper Table 2: 0.001)."""
    actor_lr: float = 1e-3
    """Actor learning rate (paper: 0.001)."""
    critic_lr: float = 1e-3
    """Critic learning rate (paper: 0.001)."""
    lr_final_frac: float = 1.0
    """Learning rates decay linearly to this fraction of their start (1 = constant, paper), see decay_start."""
    decay_start: float = 0.0
    """Fraction of total_steps after which learning rates and exploration noise start to decay."""
    batch_size: int = 256
    """Minibatch size (paper: 32)."""
    buffer_size: int = 100_000
    """Replay buffer length, transitions (paper: 100000)."""
    actor_hidden: list[int] = field(default_factory=lambda: [32, 32])
    """Actor hidden layer sizes (paper: [16] free, [32, 32] follow)."""
    critic_hidden: list[int] = field(default_factory=lambda: [64, 64])
    """Critic hidden layer sizes (paper: as the actor)."""
    critic_layer_norm: bool = False
    """Layer-normalise the critics' hidden layers (no gain or bias) before each ReLU."""
    reward_features: bool = False
    """Give the critics the step's predicted reward terms as extra inputs (see agents.td3.reward_features)."""
    exploration: str = "ou"
    """'ou' (paper) or 'gaussian' action noise, in actor units."""
    ou_theta: float = 0.15
    """Exploration OU mean reversion, 1/s (paper: 0.15)."""
    ou_sigma: float = 0.2
    """Exploration OU diffusion, 1/s^0.5 (paper: 0.2)."""
    gauss_sigma: float = 0.1
    """Std of Gaussian exploration noise, actor units."""
    noise_final_frac: float = 1.0
    """Exploration noise scale decays linearly to this fraction (1 = constant, paper), see decay_start."""
    saturation_penalty: float = 1.0
    """Weight of the penalty on actor outputs above the a_max kink (see agents.td3)."""
    batched_critics: bool = False
    """Evaluate the critics with one batched matrix product per layer (faster; same mathematics, not the
    same floating-point rounding as the separate evaluation the shipped policies were trained with)."""
    fused_adam: bool = False
    """PyTorch's fused Adam kernel (faster; rounding differs from the default foreach Adam)."""


@dataclass
class TrainConfig:
    kind: str = "follow"
    """'free' or 'follow'."""
    seed: int = 0
    """Seed of everything random (env, networks, noise, sampling)."""
    total_steps: int = 400_000
    """Environment steps (summed over vectorised envs)."""
    n_envs: int = 8
    """Vectorised environments stepped together (per member of a population)."""
    population: int = 1
    """Agents trained at once as one batched network, each with its own initial weights, environments, noise and
    replay slice (``training.td3.PopulationTD3``); the gate judges every member's checkpoints. 1: one agent."""
    exploit_every: int = 0
    """Population-based training's exploit step, every this many evaluations: the member whose checkpoints passed
    the fewest gate checks over the last ``exploit_every`` finished evaluations takes over the actor, critics, target
    networks and optimiser moments of the member that passed the most, if that one passed at least one more check
    per evaluation; it keeps its own environments, noise and replay slice. The trainer waits for those evaluations,
    so a run stays reproducible from its seed. 0: never."""
    learning_starts: int = 5_000
    """Random-action steps before learning."""
    updates_per_step: float = 1.0
    """Gradient updates per vectorised step (one step = n_envs transitions)."""
    eval_every: int = 10_000
    """Environment steps between gate evaluations."""
    eval_episodes: int = 1000
    """OU episodes per gate evaluation."""
    stop_after_pass: int = 0
    """Stop this many evaluations after the gate first passed (0: run total_steps)."""
    keep: str = "best"
    """Which checkpoint becomes the run's ``policy.safetensors``: ``"best"``, the passing one with the highest gate
    return (or the one passing most checks); ``"last"``, the final one whatever its gate says (a continuation whose
    time gaps a time-gap map sets, which the training gate, feeding T unmapped, cannot judge)."""
    free_policy: str = ""
    """Free-driving policy (policy or model file) arbitrated with the follow policy in the gate."""
    init_policy: str = ""
    """Start the actor (and its target) from this trained policy of the same kind, inputs and layer sizes (a policy
    file, or a model file / shipped name for its half of that kind): a fine-tune. Empty: random weights."""
    init_agent: str = ""
    """Continue an earlier run: actor, critics, their targets and both optimisers from an agent state that run wrote
    beside a checkpoint (``checkpoints/step_N.agent.pt``), on a fresh replay buffer; kind, style inputs and layer
    sizes must match, the learning rates are this config's. Unlike ``init_policy`` the critics keep what they
    learned. Empty: nothing loaded."""
    anchor_policy: str = ""
    """Keep the actor near this trained policy (same kind, style inputs and layer sizes; a policy file, or a model
    file / shipped name for its half of that kind): the actor loss adds ``anchor_weight * mean|Q| * mean(w (a -
    a_anchor)^2)`` over the realized actions of the sampled states (see ``training.td3.TD3.anchor_loss``), so a
    continuation can change some styles (``anchor_T``) and leave the others as they were. Empty: no anchor."""
    anchor_weight: float = 0.0
    """Weight of the anchor term (relative to the critic's mean magnitude); > 0 with ``anchor_policy``."""
    anchor_T: list[float] = field(default_factory=list)
    """``[T0, T1]``: the anchor holds rows whose style T is at least T1, not those at most T0, linearly between
    (a style-conditioned run with a T input). Empty: every row."""
    actor_warmup_steps: int = 0
    """Environment steps at the start during which only the critics learn (the actor acts, frozen): a warm-started
    actor is not steered by a fresh critic's gradients before that critic has learned its values."""
    teacher: str = ""
    """'idm': a teacher for the start of the run, the IDM with ``[reward]``'s driver parameters
    (``training.teacher``); it drives the first ``teacher_steps`` and the actor is cloned from it (``bc_updates``).
    Empty: none."""
    teacher_steps: int = 0
    """Environment steps (per member) at the start driven by the teacher plus the exploration noise, in place of
    the random actions before ``learning_starts``."""
    bc_updates: int = 0
    """Supervised updates of the actor toward the teacher's actions on the replay buffer's observations, once,
    before the first TD3 update (then ``actor_warmup_steps`` keeps it while the critics learn)."""
    teacher_weight: float = 0.0
    """Weight of a behaviour-cloning term toward the teacher in the actor loss, as ``anchor_weight`` (relative to
    the critic's mean magnitude), decaying linearly from ``actor_warmup_steps`` to 0 at ``teacher_until`` (0: constant)."""
    teacher_until: int = 0
    """Environment steps (per member) at which ``teacher_weight`` has decayed to 0."""
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    reward: RewardParams = field(default_factory=RewardParams)
    leader: OUParams = field(default_factory=OUParams)
    env: EnvConfig = field(default_factory=EnvConfig)
    style: StyleRanges = field(default_factory=StyleRanges)
    """Style conditioning (``[style]``, see ``sumo_rlcf.model.styled``): the driver parameters drawn per episode
    and given to actor and critic; empty (the default) trains one driver with ``reward``'s parameters."""

    def __post_init__(self) -> None:
        if self.kind not in ("free", "follow"):
            raise ValueError(f"kind must be 'free' or 'follow', got {self.kind!r}")
        if self.algo.algorithm not in ("td3", "ddpg"):
            raise ValueError(f"algo.algorithm must be 'td3' or 'ddpg', got {self.algo.algorithm!r}")
        if self.algo.exploration not in ("ou", "gaussian"):
            raise ValueError(f"algo.exploration must be 'ou' or 'gaussian', got {self.algo.exploration!r}")
        if self.style and self.algo.reward_features:
            raise ValueError("algo.reward_features is not supported with [style] conditioning")
        for name in ("total_steps", "n_envs", "eval_every", "eval_episodes", "population"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.keep not in ("best", "last"):
            raise ValueError(f"keep must be 'best' or 'last', got {self.keep!r}")
        if self.exploit_every < 0 or (self.exploit_every and self.population < 2):
            raise ValueError(f"exploit_every must be >= 0 and needs population >= 2, got exploit_every "
                             f"{self.exploit_every} with population {self.population}")
        if self.init_policy and self.init_agent:
            raise ValueError("init_policy and init_agent both set: init_agent already holds the actor")
        if self.actor_warmup_steps < 0:
            raise ValueError(f"actor_warmup_steps must be >= 0, got {self.actor_warmup_steps}")
        if self.teacher not in ("", *TEACHERS):
            raise ValueError(f"teacher must be one of {', '.join(TEACHERS)} or empty, got {self.teacher!r}")
        if self.teacher_steps < 0 or self.bc_updates < 0:
            raise ValueError(f"teacher_steps and bc_updates must be >= 0, got {self.teacher_steps}, {self.bc_updates}")
        if self.teacher_weight < 0 or self.teacher_until < 0:
            raise ValueError(f"teacher_weight and teacher_until must be >= 0, got {self.teacher_weight}, {self.teacher_until}")
        if (self.teacher_steps or self.bc_updates or self.teacher_weight or self.teacher_until) and not self.teacher:
            raise ValueError("teacher_steps, bc_updates, teacher_weight or teacher_until set without a teacher "
                             "(teacher = \"idm\")")
        if self.teacher and self.style:
            raise ValueError("a teacher is not supported with [style] conditioning (it drives one driver's IDM)")
        if self.teacher and self.bc_updates and self.learning_starts <= 0:
            raise ValueError("bc_updates needs learning_starts > 0 (the cloning samples the buffer's observations)")
        if bool(self.anchor_policy) != (self.anchor_weight > 0):
            raise ValueError(f"anchor_policy {self.anchor_policy!r} and anchor_weight {self.anchor_weight}: set both "
                             "(a policy and a positive weight) or neither")
        if self.anchor_T:
            if not self.anchor_policy:
                raise ValueError("anchor_T set without anchor_policy")
            if len(self.anchor_T) != 2 or not self.anchor_T[0] < self.anchor_T[1]:
                raise ValueError(f"anchor_T must be [T0, T1] with T0 < T1, got {self.anchor_T!r}")
            if "T" not in self.style.input_names:
                raise ValueError("anchor_T needs a style-conditioned run with a T input ([style] T = [..])")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


DDPG_PRESET = {"n_critics": 1, "target_noise": 0.0, "policy_delay": 1}


def _build(cls, data: dict, where: str):
    reject_unknown_fields(cls, data, "keys", where)
    return data


def config_from_dict(data: dict, where: str = "config") -> TrainConfig:
    data = dict(data)
    algo = dict(_build(AlgoConfig, data.pop("algo", {}), f"{where} [algo]"))
    if algo.get("algorithm", "td3") == "ddpg":
        algo = {**DDPG_PRESET, **algo}
    parts = {
        "algo": AlgoConfig(**algo),
        "reward": RewardParams(**_build(RewardParams, data.pop("reward", {}), f"{where} [reward]")),
        "leader": OUParams(**_build(OUParams, data.pop("leader", {}), f"{where} [leader]")),
        "env": EnvConfig(**_build(EnvConfig, data.pop("env", {}), f"{where} [env]")),
        "style": StyleRanges.from_dict(_build(StyleRanges, data.pop("style", {}), f"{where} [style]")),
    }
    _build(TrainConfig, data, where)
    try:
        return TrainConfig(**data, **parts)
    except TypeError as exc:
        raise ValueError(f"{where}: {exc}") from None


def load_config(path: str | Path, **overrides) -> TrainConfig:
    """Read a training TOML; ``overrides`` (e.g. ``seed``, ``total_steps``) replace top-level keys."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"config file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from None
    data.update({k: v for k, v in overrides.items() if v is not None})
    return config_from_dict(data, str(path))


COMMAND = "train"


LEGACY = Legacy("train_log.json", ("train_log.json", "policy.safetensors", "learning_curve.png", "checkpoints",
                                   "checkpoints/step_*"))
"""A run folder from before the marker: the training log beside what ``training.td3.save_run`` writes, nothing else."""


SEED_MAX = 2**32 - 1
"""Training seeds are numpy seeds."""

def climb_s(params) -> float:
    """A driver's climb from rest to its v_des at its a_max, s."""
    return float(params.v_des) / float(params.a_max)


CLIMB_TABLE3_S = climb_s(RewardParams())
"""Table 3's driver's climb from rest to v_des at a_max (7.5 s), the driver the trainer settings were tuned for."""


def follow_gamma(gamma: float, params) -> float:
    """The car-following discount for a driver: ``gamma``'s horizon ``1 / (1 - gamma)`` stretched in proportion to
    the driver's climb from rest to v_des at a_max where that is longer than Table 3's 7.5 s. The follow reward is
    flat far behind a standing leader until the car is fast enough for its gap term (above (g - 2 g_min) / T_lim),
    which a slow driver reaches that much later: at 0.97 the platoon3 driver (26.3 m/s at 1.04 m/s^2, 25.3 s)
    learnt to stay at rest there, holding a car still on an empty road."""
    return 1.0 - (1.0 - float(gamma)) * min(1.0, CLIMB_TABLE3_S / climb_s(params))


BENCHMARK_GAMMA = 0.97
"""The follow discount of the benchmark configs, tuned for Table 3's driver."""


def slow_driver_warning(cfg: "TrainConfig") -> str | None:
    """A warning for a fixed-style follow config whose discount is shorter than ``follow_gamma`` asks for its
    driver (from the benchmarks' 0.97), else ``None``."""
    if cfg.kind != "follow" or cfg.style:
        return None
    want = follow_gamma(BENCHMARK_GAMMA, cfg.reward)
    if cfg.algo.gamma >= want:
        return None
    return (f"this driver takes {climb_s(cfg.reward):.1f} s from rest to its v_des at a_max (Table 3's: {CLIMB_TABLE3_S:g} s); "
            f"with gamma {cfg.algo.gamma:g} its follower may learn to stay at rest far behind a standing leader, "
            f"and on an empty road (the gate's v_des_without_leader); [algo] gamma = {want:.4f} stretches the "
            f"discount as crossval does")
