"""TD3 and DDPG (DDPG = TD3 with one critic, no target smoothing, policy delay 1).

Readable top to bottom: networks, replay buffer, exploration noise, update,
training loop with gate evaluation and best-checkpoint keeping.

Action scaling: the actor's tanh output ``u`` maps to ``min(9 u, 2)`` m/s^2.
The critic sees the *realized* acceleration divided by 9: the command, cut at
a_max above and, for a vehicle that stops within the step, at ``-v / dt``
below (it cannot brake below standstill). Both cuts are flat regions where
every command has the same effect, so the true dQ/du there is zero and a
plain actor gradient stalls: asking for more than a_max, or standing still
with a negative command behind a leader that is far away (the follower
would never start). The training forward pass therefore clamps ``u`` to the
realized range with a straight-through gradient (value of the clamp, slope 1)
plus a penalty on the part of ``u`` outside it, so the shipped mapping is
exactly the paper's while learning never stalls.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import multiprocessing as mp
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from sumo_rlcf import __version__
from sumo_rlcf.core.reward import RewardParams, r_gap, r_jerk, r_safe, r_speed
from sumo_rlcf.eval.figures import learning_curve
from sumo_rlcf.model.policy import Policy, limit_blas_threads
from sumo_rlcf.model.registry import load_kind_policy
from sumo_rlcf.training.config import TrainConfig
from sumo_rlcf.training.env import ENVS
from sumo_rlcf.training.styled_env import make_env
from sumo_rlcf.training.teacher import teacher_acceleration
from sumo_rlcf.util.workers import worker_signals


def mlp(sizes: list[int], out_act: nn.Module | None = None) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


class Actor(nn.Module):
    def __init__(self, obs_dim: int, hidden: list[int], a_min: float, a_max: float) -> None:
        super().__init__()
        self.net = mlp([obs_dim, *hidden, 1])
        # the kink of min(|a_min| u, a_max) in actor units, stored with the weights
        self.register_buffer("kink", torch.tensor(a_max / -a_min, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Raw tanh output ``u`` in [-1, 1], shape (n, 1)."""
        return torch.tanh(self.net(obs))

    def floor(self, obs: torch.Tensor, v_des, dt: float, a_min: float) -> torch.Tensor:
        """Lowest realized scaled action: ``-v / (dt |a_min|)`` (the vehicle stops within the step).

        ``v_des`` a float, or a tensor ``(n, 1)`` per row (style-conditioned training)."""
        return -obs[:, :1] * v_des / (dt * -a_min)

    def realized(self, u: torch.Tensor, floor: torch.Tensor, kink=None) -> torch.Tensor:
        """Realized acceleration / |a_min| with straight-through gradients at both cuts (``kink``: per row, or
        the stored one)."""
        kink = self.kink if kink is None else kink
        cut = torch.maximum(torch.minimum(u, kink), floor)
        return u + (cut - u).detach()

    def load_policy(self, pol: Policy, field: str = "init_policy") -> None:
        """Copy a trained policy's weights into this actor (same layer sizes; ``ValueError`` naming ``field``
        otherwise)."""
        linears = [m for m in self.net if isinstance(m, nn.Linear)]
        shapes = [tuple(m.weight.shape) for m in linears]
        if [w.shape for w, _ in pol.weights] != shapes:
            raise ValueError(f"{field} has layers {[w.shape for w, _ in pol.weights]}, the actor {shapes} "
                             "(observation size and actor_hidden must match)")
        with torch.no_grad():
            for m, (w, b) in zip(linears, pol.weights):
                m.weight.copy_(torch.from_numpy(np.asarray(w, dtype=np.float32)))
                m.bias.copy_(torch.from_numpy(np.asarray(b, dtype=np.float32)))

    def to_policy(self, kind: str, meta: dict) -> Policy:
        linears = [m for m in self.net if isinstance(m, nn.Linear)]
        weights = [(m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy()) for m in linears]
        return Policy(kind, weights, meta)


def load_init_policy(cfg: TrainConfig, field: str = "init_policy") -> Policy:
    """``cfg.init_policy`` (or the policy another ``field`` of ``cfg`` names, e.g. ``anchor_policy``): a policy
    file, or the half of kind ``cfg.kind`` of a model (file or shipped name), with the style inputs of ``cfg``."""

    path = getattr(cfg, field)
    try:
        pol = load_kind_policy(path, cfg.kind)
    except (ValueError, FileNotFoundError) as exc:
        raise ValueError(f"{field} {path!r}: {exc}") from None
    if pol.style.input_names != cfg.style.input_names or pol.style.derived != cfg.style.derived or any(
        pol.style.bounds(k) != cfg.style.bounds(k) for k in cfg.style.input_names
    ):
        raise ValueError(f"{field} {path!r} takes the style inputs {pol.style.to_dict()}, this run "
                         f"{cfg.style.to_dict()} (names, normalisation ranges and derived inputs must match)")
    return pol


TORCH_VERSION = torch.__version__
"""The torch this trainer runs on (reported by the training benchmark)."""

AGENT_SUFFIX = ".agent.pt"


def load_agent_state(path: str | Path) -> dict:
    """An agent state written by ``save_run`` (``checkpoints/step_N.agent.pt``); ``ValueError`` if unreadable."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"init_agent {str(path)!r}: no such file (a run writes checkpoints/step_N{AGENT_SUFFIX})")
    try:
        state = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises its own error types for files that are not its archives
        raise ValueError(f"init_agent {str(path)!r} is not an agent state: {exc}") from None
    if not isinstance(state, dict) or "identity" not in state:
        raise ValueError(f"init_agent {str(path)!r} is not an agent state (no 'identity' entry)")
    return state


def reward_features(kind: str, params: RewardParams):
    """Critic input features: the reward terms of the step, predicted from (observation, realized action).

    The reward is a known function of the state after the step; assuming the
    leader keeps its speed over the 0.1 s, that state follows from the
    observation and the action by the ballistic update. Handing the critic
    these terms (computed by the same ``sumo_rlcf.core.reward`` functions, on
    tensors) spares it learning their sharp shapes (the r_speed cliff at v_des,
    the r_safe threshold, the narrow r_gap Gaussian at standstill) from
    samples. Only the critic sees them; the shipped actor is unchanged.
    """
    p = params

    def feats(obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        v = obs[:, :1] * p.v_des
        a_prev = obs[:, 1:2] * (p.a_max - p.a_min) + p.a_min
        a = act * -p.a_min
        v1 = (v + a * p.dt).clamp(min=0.0)
        jerk = p.w_jerk * r_jerk(a, a_prev, p)
        if kind == "free":
            return torch.cat([r_speed(v1, p), jerk], dim=1)
        vl = v + obs[:, 2:3] * p.v_des
        g1 = obs[:, 3:4] * p.g_max + vl * p.dt - 0.5 * (v + v1) * p.dt
        return torch.cat([r_safe(g1, v1, vl, p), p.w_gap * r_gap(g1, v1, p), jerk], dim=1)

    feats.n = 2 if kind == "free" else 3
    return feats


def stacked_layers(nets: list[list[nn.Linear]]) -> tuple[nn.ParameterList, nn.ParameterList]:
    """The layers of equally shaped networks stacked: one ``(n, out, in)`` weight and ``(n, out)`` bias per layer."""
    depth = range(len(nets[0]))
    return (nn.ParameterList(nn.Parameter(torch.stack([net[k].weight.detach() for net in nets])) for k in depth),
            nn.ParameterList(nn.Parameter(torch.stack([net[k].bias.detach() for net in nets])) for k in depth))


def hidden_activation(h: torch.Tensor, norm: bool) -> torch.Tensor:
    """ReLU of a hidden layer's output, after a layer normalisation without gain or bias when ``norm``."""
    return torch.relu(nn.functional.layer_norm(h, h.shape[-1:]) if norm else h)


def stacked_forward(h: torch.Tensor, weights, biases, norm: bool = False) -> torch.Tensor:
    """Stacked networks on stacked inputs ``(n, batch, in)``: one batched product per layer, ``hidden_activation``
    between."""
    last = len(weights) - 1
    for k, (w, b) in enumerate(zip(weights, biases)):
        h = torch.baddbmm(b[:, None, :], h, w.transpose(1, 2))
        if k < last:
            h = hidden_activation(h, norm)
    return h


class Critics(nn.Module):
    """``n`` Q networks on (observation, realized scaled action[, reward features]).

    The layers of the ``n`` networks are stacked into one ``(n, out, in)``
    weight tensor per layer (initialised as ``n`` separate ``nn.Linear``
    stacks). ``batched`` evaluates all critics with one batched matrix
    product per layer, about half the operator calls of the update; otherwise
    each critic is evaluated alone, exactly as separate ``nn.Linear`` layers
    (bit for bit: the configs of the shipped policies were trained so).
    """

    def __init__(self, obs_dim: int, hidden: list[int], n: int, features=None, batched: bool = False,
                 norm: bool = False) -> None:
        super().__init__()
        self.features, self.n, self.batched, self.norm = features, n, batched, norm
        extra = features.n if features is not None else 0
        nets = [[m for m in mlp([obs_dim + 1 + extra, *hidden, 1]) if isinstance(m, nn.Linear)] for _ in range(n)]
        self.weights, self.biases = stacked_layers(nets)

    def inputs(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        parts = [obs, act]
        if self.features is not None:
            parts.append(self.features(obs, act))
        return torch.cat(parts, dim=1)

    def _layers(self, h: torch.Tensor, linear) -> torch.Tensor:
        """The layer stack on ``h``: ``linear(h, weight, bias)`` per layer, ReLU between layers."""
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = linear(h, w, b)
            if k < last:
                h = hidden_activation(h, self.norm)
        return h

    def single(self, x: torch.Tensor, i: int) -> torch.Tensor:
        """Critic ``i`` on prepared inputs ``x``, ``(batch, 1)``."""
        return self._layers(x, lambda h, w, b: nn.functional.linear(h, w[i], b[i]))

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> list[torch.Tensor]:
        """Each critic's values, ``(batch, 1)`` apiece."""
        x = self.inputs(obs, act)
        if not self.batched:
            return [self.single(x, i) for i in range(self.n)]
        return list(stacked_forward(x.expand(self.n, *x.shape), self.weights, self.biases, self.norm).unbind(0))


def polyak_update(params, target_params, tau: float) -> None:
    """``target <- tau * online + (1 - tau) * target``, in place."""
    with torch.no_grad():
        torch._foreach_lerp_(list(target_params), list(params), tau)


class ReplayBuffer:
    """Circular buffer of (obs, scaled action, return, next obs, bootstrap discount) rows in one float32 tensor.

    The discount column is ``gamma^k`` for a k-step return that bootstraps, 0 after a terminal state."""

    def __init__(self, size: int, obs_dim: int, generator: torch.Generator) -> None:
        self.size, self.ptr, self.full, self.d = size, 0, False, obs_dim
        self.data = torch.zeros(size, 2 * obs_dim + 3)
        self.gen = generator

    def __len__(self) -> int:
        return self.size if self.full else self.ptr

    def add(self, obs, act, rew, nobs, disc, envs=None) -> None:
        """Append rows (``envs``, the environments they came from, matters to ``PopulationBuffer`` only)."""
        n = obs.shape[0]
        if n == 0:
            return
        idx = torch.from_numpy((self.ptr + np.arange(n)) % self.size)
        rows = np.concatenate([obs, act[:, None], rew[:, None], nobs, disc[:, None]], axis=1)
        self.data[idx] = torch.from_numpy(rows.astype(np.float32))
        self.full = self.full or self.ptr + n >= self.size
        self.ptr = (self.ptr + n) % self.size

    def sample(self, batch: int):
        rows = self.data[torch.randint(0, len(self), (batch,), generator=self.gen)]
        d = self.d
        return rows[:, :d], rows[:, d : d + 1], rows[:, d + 1 : d + 2], rows[:, d + 2 : 2 * d + 2], rows[:, 2 * d + 2 :]


class NStepCollector:
    """Turns per-step transitions of ``n_envs`` environments into n-step returns for the buffer.

    ``R = sum_k gamma^k r_{t+k}`` over up to ``n`` steps, bootstrapped from the
    state ``n`` steps later with ``gamma^n``; an episode end flushes what is
    pending (no bootstrap after a termination, ``gamma^m`` after a truncation).
    ``n = 1`` is the ordinary one-step target.
    """

    def __init__(self, n_envs: int, n: int, obs_dim: int, gamma: float, buf: ReplayBuffer) -> None:
        self.n, self.gamma, self.buf = n, gamma, buf
        self.obs = np.zeros((n_envs, n, obs_dim))
        self.act = np.zeros((n_envs, n))
        self.rew = np.zeros((n_envs, n))
        self.len = np.zeros(n_envs, dtype=int)
        self.powers = gamma ** np.arange(n)

    def add(self, obs, act, rew, nobs, term, trunc) -> None:
        k = self.len
        rows = np.arange(len(k))
        self.obs[rows, k], self.act[rows, k], self.rew[rows, k] = obs, act, rew
        self.len = k + 1
        done = term | trunc
        full = (self.len == self.n) & ~done
        if full.any():
            ret = self.rew[full] @ self.powers
            self.buf.add(self.obs[full, 0], self.act[full, 0], ret, nobs[full], np.full(full.sum(), self.gamma**self.n),
                         np.flatnonzero(full))
            self.obs[full, :-1] = self.obs[full, 1:]
            self.act[full, :-1] = self.act[full, 1:]
            self.rew[full, :-1] = self.rew[full, 1:]
            self.len[full] -= 1
        for e in np.flatnonzero(done):
            m = self.len[e]
            for j in range(m):
                steps = m - j
                ret = self.rew[e, j:m] @ self.powers[:steps]
                disc = 0.0 if term[e] else self.gamma**steps
                self.buf.add(self.obs[e, j : j + 1], self.act[e, j : j + 1], np.array([ret]), nobs[e : e + 1], np.array([disc]),
                             np.array([e]))
            self.len[e] = 0


class OUNoise:
    """Zero-reverting OU noise per environment: ``dx = -theta x dt + sigma dW`` (paper section 3.4)."""

    def __init__(self, n: int, theta: float, sigma: float, dt: float, rng: np.random.Generator) -> None:
        self.x = np.zeros(n)
        self.theta, self.sigma, self.dt, self.rng = theta, sigma, dt, rng

    def __call__(self) -> np.ndarray:
        self.x = self.x - self.theta * self.x * self.dt + self.sigma * self.rng.normal(0.0, np.sqrt(self.dt), self.x.shape)
        return self.x

    def reset(self, mask: np.ndarray) -> None:
        self.x[mask] = 0.0


class GaussianNoise:
    def __init__(self, n: int, sigma: float, rng: np.random.Generator) -> None:
        self.n, self.sigma, self.rng = n, sigma, rng

    def __call__(self) -> np.ndarray:
        return self.rng.normal(0.0, self.sigma, self.n)

    def reset(self, mask: np.ndarray) -> None:
        pass


@dataclass
class TrainResult:
    best: Policy | None
    best_gate: dict | None
    first_pass_step: int | None
    first_pass_wall_s: float | None
    episode_returns: list[float] = field(default_factory=list)
    evals: list[dict] = field(default_factory=list)
    checkpoints: list[tuple[int, Policy]] = field(default_factory=list)
    """Every evaluated actor, so the choice can be redone with another gate (``training.gates.reselect``)."""
    agent_states: dict[int, dict] = field(default_factory=dict)
    """``TD3.state`` at each checkpoint's step, so a run can be continued from any of them (``init_agent``)."""
    first_pass_policy: Policy | None = None
    """The first checkpoint that passed the gate (of whichever member passed first)."""
    first_pass_gate: dict | None = None
    steps: int = 0
    """Environment steps of one member (of the one agent without a population)."""
    wall_s: float = 0.0
    env_steps_per_s: float = 0.0
    """Environment steps per second, all members together."""
    exploits: list[dict] = field(default_factory=list)
    """The population's exploit steps (``TrainConfig.exploit_every``): step, from and to which member, and each
    member's gate checks passed over the evaluations they were chosen on."""

    def times(self) -> dict:
        """The first pass's wall time and step, the run's steps and wall time (0.1 s), as reports give them."""
        return {"first_pass_wall_s": None if self.first_pass_wall_s is None else round(self.first_pass_wall_s, 1),
                "first_pass_step": self.first_pass_step, "env_steps": self.steps, "wall_s": round(self.wall_s, 1)}


class TD3:
    def __init__(self, cfg: TrainConfig) -> None:
        self.cfg = cfg
        a = cfg.algo
        torch.manual_seed(cfg.seed)
        self.obs_dim = ENVS[cfg.kind].obs_dim + cfg.style.n_inputs
        self.actor = Actor(self.obs_dim, a.actor_hidden, cfg.reward.a_min, cfg.reward.a_max)
        if cfg.init_policy:
            self.actor.load_policy(load_init_policy(cfg))
        feats = reward_features(cfg.kind, cfg.reward) if a.reward_features else None
        self.critic = Critics(self.obs_dim, a.critic_hidden, a.n_critics, feats, batched=a.batched_critics,
                              norm=a.critic_layer_norm)
        self.actor_t = copy.deepcopy(self.actor)
        self.critic_t = copy.deepcopy(self.critic)
        kernel = {"fused": True} if a.fused_adam else {"foreach": True}
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=a.actor_lr, **kernel)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=a.critic_lr, **kernel)
        for net in (self.actor_t, self.critic_t):
            net.requires_grad_(False)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        self.n_updates = 0
        if cfg.init_agent:
            self.load_state(load_agent_state(cfg.init_agent))
        self.anchor = None
        """Frozen actor the actor loss keeps this one near (``TrainConfig.anchor_policy``), or None."""
        if cfg.anchor_policy:
            self.anchor = Actor(self.obs_dim, a.actor_hidden, cfg.reward.a_min, cfg.reward.a_max)
            self.anchor.load_policy(load_init_policy(cfg, "anchor_policy"), "anchor_policy")
            self.anchor.requires_grad_(False)
        self.actor_frozen = False
        """True while only the critics learn (``TrainConfig.actor_warmup_steps``)."""
        self.teacher_scale = 0.0
        """Weight of the teacher's cloning term in the actor loss now (``TrainConfig.teacher_weight``)."""
        self.floor_args = (cfg.reward.v_des, cfg.reward.dt, cfg.reward.a_min)

    def identity(self) -> dict:
        """What an agent state must share with this agent to be loaded into it (the style's draw ranges may
        differ: they change what training sees, not what the networks take)."""
        c, a = self.cfg, self.cfg.algo
        style = {k: v for k, v in c.style.to_dict().items() if k != "draw"}
        return {"kind": c.kind, "obs_dim": self.obs_dim, "style": style, "actor_hidden": list(a.actor_hidden),
                "critic_hidden": list(a.critic_hidden), "n_critics": a.n_critics, "batched_critics": a.batched_critics,
                **({"critic_layer_norm": True} if a.critic_layer_norm else {})}

    def state(self) -> dict:
        """A copy of everything the updates carry from one step to the next, except the replay buffer: the four
        networks, both optimisers and the update count (``save_run`` writes one beside each checkpoint)."""
        nets = {k: getattr(self, k).state_dict() for k in ("actor", "actor_t", "critic", "critic_t", "actor_opt", "critic_opt")}
        return copy.deepcopy({**nets, "n_updates": self.n_updates, "identity": self.identity()})

    def load_state(self, state: dict) -> None:
        """Continue from ``state`` (``TD3.state``); ``ValueError`` naming the difference if it belongs to another
        kind of agent. The optimisers keep this config's learning rates."""
        mine, theirs = self.identity(), state.get("identity", {})
        diff = {k: (theirs.get(k), v) for k, v in mine.items() if theirs.get(k) != v}
        if diff:
            raise ValueError(f"init_agent {self.cfg.init_agent!r} belongs to another agent: "
                             + "; ".join(f"{k} {t!r} there, {m!r} here" for k, (t, m) in diff.items()))
        for k in ("actor", "actor_t", "critic", "critic_t", "actor_opt", "critic_opt"):
            getattr(self, k).load_state_dict(state[k])
        for opt, lr in ((self.actor_opt, self.cfg.algo.actor_lr), (self.critic_opt, self.cfg.algo.critic_lr)):
            for group in opt.param_groups:
                group["lr"] = lr
        self.n_updates = int(state["n_updates"])

    def cuts(self, obs: torch.Tensor, actor: Actor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(floor, kink)`` of the realized scaled action per row: from the stored constants, or, for a
        style-conditioned policy, from the v_des and a_max style inputs of each row."""
        p, style = self.cfg.reward, self.cfg.style
        v_des, kink = p.v_des, actor.kink
        if style.speed_scale:  # the follow observation's constant speed scale (a free config cannot set one)
            v_des = style.speed_scale
        elif "v_des" in style.input_names:
            v_des = self.style_input(obs, "v_des")
        if "a_max" in style.input_names:
            kink = self.style_input(obs, "a_max") / -p.a_min
        return actor.floor(obs, v_des, p.dt, p.a_min), kink

    def style_input(self, obs: torch.Tensor, name: str) -> torch.Tensor:
        """Style parameter ``name`` of each row ``(n, 1)``, from its normalised input in ``obs``."""
        col = ENVS[self.cfg.kind].obs_dim + self.cfg.style.input_names.index(name)
        return self.cfg.style.denormalize(obs[:, col : col + 1], name)

    def update(self, buf: ReplayBuffer) -> None:
        a = self.cfg.algo
        obs, act, rew, nobs, term = buf.sample(a.batch_size)
        with torch.no_grad():
            nfloor, nkink = self.cuts(nobs, self.actor_t)
            nact = self.actor_t(nobs)
            if a.target_noise > 0:
                eps = torch.randn(nact.shape, generator=self.gen) * a.target_noise
                nact = nact + eps.clamp(-a.target_noise_clip, a.target_noise_clip)
            nact = torch.maximum(torch.minimum(nact, nkink), nfloor)
            q_next = torch.min(torch.cat(self.critic_t(nobs, nact), dim=1), dim=1, keepdim=True).values
            y = rew + term * q_next  # 'term' holds the bootstrap discount gamma^k (0 after a collision)
        qs = self.critic(obs, act)
        loss = sum(((q - y) ** 2).mean() for q in qs)
        self.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_opt.step()
        self.n_updates += 1
        if self.actor_frozen:
            if self.n_updates % a.policy_delay == 0:
                polyak_update(self.critic.parameters(), self.critic_t.parameters(), a.tau)
            return
        if self.n_updates % a.policy_delay == 0:
            u = self.actor(obs)
            floor, kink = self.cuts(obs, self.actor)
            q = self.critic.single(self.critic.inputs(obs, self.actor.realized(u, floor, kink)), 0)
            sat = (u - kink).clamp(min=0.0) + (floor - u).clamp(min=0.0)
            actor_loss = -q.mean() + a.saturation_penalty * (sat**2).mean()
            if self.anchor is not None:
                actor_loss = actor_loss + self.anchor_loss(obs, u, q, floor, kink)
            if self.teacher_scale > 0:
                sq = self.teacher_sq(obs, self.actor.realized(u, floor, kink))
                actor_loss = actor_loss + self.teacher_scale * q.abs().mean().detach() * sq.mean()
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_opt.step()
            polyak_update(self.actor.parameters(), self.actor_t.parameters(), a.tau)
            polyak_update(self.critic.parameters(), self.critic_t.parameters(), a.tau)

    def anchor_weights(self, obs: torch.Tensor) -> torch.Tensor:
        """Per row, how much the anchor holds (``TrainConfig.anchor_T``): 0 at style T <= anchor_T[0], 1 at T >=
        anchor_T[1], linear between; all 1 without anchor_T."""
        c = self.cfg
        if not c.anchor_T:
            return torch.ones(obs.shape[0], 1)
        lo, hi = c.anchor_T
        return ((self.style_input(obs, "T") - lo) / (hi - lo)).clamp(0.0, 1.0)

    def anchor_loss(self, obs, u, q, floor, kink) -> torch.Tensor:
        """``anchor_weight * mean|Q| * mean(w (a - a_anchor)^2)`` over realized actions (in units of |a_min|), w
        from ``anchor_weights``: a behaviour-cloning term toward the anchor (as TD3+BC, Fujimoto & Gu 2021, holds a
        policy near its data), scaled by the critic's magnitude so that its weight does not depend on the reward's
        units."""
        with torch.no_grad():
            a0 = self.actor.realized(self.anchor(obs), floor, kink)
        diff = self.actor.realized(u, floor, kink) - a0
        w = self.anchor_weights(obs)
        return self.cfg.anchor_weight * q.abs().mean().detach() * (w * diff**2).mean()

    def teacher_target(self, obs: torch.Tensor) -> torch.Tensor:
        """The teacher's actions (``teacher_action``) on observations ``(..., obs)``, shape ``(..., 1)``."""
        flat = obs.detach().reshape(-1, obs.shape[-1]).double().numpy()
        return torch.from_numpy(teacher_action(self.cfg, flat).astype(np.float32)).view(*obs.shape[:-1], 1)

    def teacher_sq(self, obs: torch.Tensor, realized: torch.Tensor) -> torch.Tensor:
        """Per row ``(n, 1)``, the squared difference of realized actions (units of |a_min|) from the teacher's on
        observations ``(n, obs)``: the cloning term's ``(a - a_IDM)^2`` (``TrainConfig.teacher_weight``)."""
        return (realized - self.teacher_target(obs)) ** 2

    def act(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.actor(torch.from_numpy(obs.astype(np.float32)))[:, 0].double().numpy()

    def clone(self, buf, updates: int) -> float:
        """``updates`` supervised steps of the actor (every member's) toward the teacher's actions on observations
        sampled from the replay buffer (``TrainConfig.bc_updates``), with an Adam of its own; the target actor
        then starts as the clone. Returns the last mean squared error, actor units."""
        opt = torch.optim.Adam(self.actor.parameters(), lr=self.cfg.algo.actor_lr)
        sq = torch.zeros(1)
        for _ in range(updates):
            obs = buf.sample(self.cfg.algo.batch_size)[0]
            sq = (self.actor(obs) - self.teacher_target(obs)) ** 2
            loss = sq.sum() / obs.shape[-2]  # each member's own mean, summed: its gradients are its own
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        self.actor_t.load_state_dict(self.actor.state_dict())
        return float(sq.detach().mean())

    def buffer(self) -> ReplayBuffer:
        return ReplayBuffer(self.cfg.algo.buffer_size, self.obs_dim, self.gen)

    def policies(self, steps: int) -> list[Policy]:
        """The actor as a policy (a list: a population has one per member)."""
        return [self.actor.to_policy(self.cfg.kind, self.policy_meta(steps))]

    def policy_meta(self, steps: int) -> dict:
        cfg = self.cfg
        style = {"style": cfg.style.to_dict()} if cfg.style else {}
        return {
            **style,
            "reward_params": cfg.reward.to_dict(),
            "algorithm": cfg.algo.algorithm,
            "train_config": cfg.to_dict(),
            "seed": cfg.seed,
            "steps": steps,
            "package_version": __version__,
            "activation": "relu",
            "output": "tanh -> min(-a_min * u, a_max)",
        }


# A population of TD3 agents trained as one batched network (``TrainConfig.population`` members).
#
# On networks this small an update is bound by operator dispatch, not by
# arithmetic: K agents whose layers are stacked into ``(K, out, in)`` tensors
# and evaluated with one batched product per layer cost little more than one.
# Each member has its own initial weights, its own environments (rows
# ``m * n_envs`` to ``(m + 1) * n_envs - 1`` of one vectorised environment),
# its own exploration noise and its own replay slice; nothing is shared
# between members but the operator calls. The losses are summed over members,
# so each member's gradients are exactly its own, and Adam and the soft target
# update are element-wise, so each member learns as it would alone. The gate
# then judges every member's checkpoints, and a run fails only if all fail.


class StackedActor(nn.Module):
    """``members`` actors of equal sizes: input ``(members, batch, obs)``, output ``u`` ``(members, batch, 1)``."""

    floor = Actor.floor
    realized = Actor.realized

    def __init__(self, members: int, obs_dim: int, hidden: list[int], a_min: float, a_max: float) -> None:
        super().__init__()
        nets = [[m for m in mlp([obs_dim, *hidden, 1]) if isinstance(m, nn.Linear)] for _ in range(members)]
        self.weights, self.biases = stacked_layers(nets)
        self.register_buffer("kink", torch.tensor(a_max / -a_min, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(stacked_forward(obs, self.weights, self.biases))

    def to_policy(self, member: int, kind: str, meta: dict) -> Policy:
        weights = [(w[member].detach().double().numpy().copy(), b[member].detach().double().numpy().copy())
                   for w, b in zip(self.weights, self.biases)]
        return Policy(kind, weights, meta)


class PopulationBuffer:
    """One circular replay slice per member in a ``(members, size, row)`` tensor, rows as ``td3.ReplayBuffer``'s.

    A transition goes to the member whose environment produced it (``envs // n_envs``); each member samples its
    own slice only."""

    def __init__(self, members: int, n_envs: int, size: int, obs_dim: int, generator: torch.Generator) -> None:
        self.members, self.n_envs, self.size, self.d = members, n_envs, size, obs_dim
        self.data = torch.zeros(members, size, 2 * obs_dim + 3)
        self.ptr = np.zeros(members, dtype=int)
        self.count = np.zeros(members, dtype=int)
        self.gen = generator
        self.rows = torch.arange(members)[:, None]

    def __len__(self) -> int:
        """Transitions of the member with the fewest (a member's slice is never sampled empty)."""
        return int(self.count.min())

    def add(self, obs, act, rew, nobs, disc, envs) -> None:
        if obs.shape[0] == 0:
            return
        rows = np.concatenate([obs, act[:, None], rew[:, None], nobs, disc[:, None]], axis=1).astype(np.float32)
        member = np.asarray(envs) // self.n_envs
        for m in np.unique(member):
            sel = member == m
            n = int(sel.sum())
            idx = torch.from_numpy((self.ptr[m] + np.arange(n)) % self.size)
            self.data[m, idx] = torch.from_numpy(rows[sel])
            self.ptr[m] = (self.ptr[m] + n) % self.size
            self.count[m] = min(self.count[m] + n, self.size)

    def sample(self, batch: int):
        """``(obs, act, ret, next obs, discount)``, each ``(members, batch, columns)``."""
        counts = torch.from_numpy(self.count).to(torch.float32)[:, None]
        idx = (torch.rand(self.members, batch, generator=self.gen) * counts).long()
        rows = self.data[self.rows, idx]
        d = self.d
        return (rows[..., :d], rows[..., d : d + 1], rows[..., d + 1 : d + 2], rows[..., d + 2 : 2 * d + 2],
                rows[..., 2 * d + 2 :])


class PopulationTD3(TD3):
    """``cfg.population`` TD3 agents in stacked networks; the same update as ``TD3.update`` per member."""

    def __init__(self, cfg: TrainConfig) -> None:
        unsupported = [k for k in ("init_policy", "init_agent", "anchor_policy") if getattr(cfg, k)]
        if unsupported:
            raise ValueError(f"population {cfg.population} does not support {', '.join(unsupported)} (a population "
                             "starts from random weights)")
        self.cfg = cfg
        a = cfg.algo
        self.members = k = cfg.population
        torch.manual_seed(cfg.seed)
        self.obs_dim = ENVS[cfg.kind].obs_dim + cfg.style.n_inputs
        self.actor = StackedActor(k, self.obs_dim, a.actor_hidden, cfg.reward.a_min, cfg.reward.a_max)
        feats = reward_features(cfg.kind, cfg.reward) if a.reward_features else None
        self.critic = Critics(self.obs_dim, a.critic_hidden, k * a.n_critics, feats, batched=True,
                              norm=a.critic_layer_norm)
        self.actor_t = copy.deepcopy(self.actor)
        self.critic_t = copy.deepcopy(self.critic)
        kernel = {"fused": True} if a.fused_adam else {"foreach": True}
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=a.actor_lr, **kernel)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=a.critic_lr, **kernel)
        for net in (self.actor_t, self.critic_t):
            net.requires_grad_(False)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        self.n_updates = 0
        self.anchor = None
        self.actor_frozen = False
        self.teacher_scale = 0.0

    def buffer(self) -> PopulationBuffer:
        return PopulationBuffer(self.members, self.cfg.n_envs, self.cfg.algo.buffer_size, self.obs_dim, self.gen)

    def _q(self, critic: Critics, obs: torch.Tensor, act: torch.Tensor, first: bool = False) -> torch.Tensor:
        """Every member's critics on its own rows: ``(members, n_critics, batch, 1)``; ``first``: critic 0 of
        each member only, ``(members, batch, 1)``."""
        k, b = obs.shape[:2]
        x = critic.inputs(obs.reshape(k * b, -1), act.reshape(k * b, 1)).view(k, b, -1)
        nc = self.cfg.algo.n_critics
        if first:
            return stacked_forward(x, [w.view(k, nc, *w.shape[1:])[:, 0] for w in critic.weights],
                                   [c.view(k, nc, -1)[:, 0] for c in critic.biases], critic.norm)
        x = x[:, None].expand(k, nc, b, x.shape[-1]).reshape(k * nc, b, x.shape[-1])
        return stacked_forward(x, critic.weights, critic.biases, critic.norm).view(k, nc, b, 1)

    def update(self, buf: PopulationBuffer) -> None:
        a = self.cfg.algo
        obs, act, rew, nobs, disc = buf.sample(a.batch_size)
        k, b = obs.shape[:2]
        with torch.no_grad():
            nfloor, nkink = self.cuts(nobs.reshape(k * b, -1), self.actor_t)
            nact = self.actor_t(nobs).reshape(k * b, 1)
            if a.target_noise > 0:
                eps = torch.randn(nact.shape, generator=self.gen) * a.target_noise
                nact = nact + eps.clamp(-a.target_noise_clip, a.target_noise_clip)
            nact = torch.maximum(torch.minimum(nact, nkink), nfloor).view(k, b, 1)
            y = rew + disc * self._q(self.critic_t, nobs, nact).min(dim=1).values
        loss = ((self._q(self.critic, obs, act) - y[:, None]) ** 2).mean(dim=(2, 3)).sum()
        self.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_opt.step()
        self.n_updates += 1
        if self.actor_frozen:
            if self.n_updates % a.policy_delay == 0:
                polyak_update(self.critic.parameters(), self.critic_t.parameters(), a.tau)
            return
        if self.n_updates % a.policy_delay == 0:
            u = self.actor(obs).reshape(k * b, 1)
            floor, kink = self.cuts(obs.reshape(k * b, -1), self.actor)
            q = self._q(self.critic, obs, self.actor.realized(u, floor, kink).view(k, b, 1), first=True)
            sat = (u - kink).clamp(min=0.0) + (floor - u).clamp(min=0.0)
            actor_loss = (-q.mean(dim=(1, 2)) + a.saturation_penalty * (sat**2).view(k, b).mean(dim=1)).sum()
            if self.teacher_scale > 0:
                sq = self.teacher_sq(obs.reshape(k * b, -1), self.actor.realized(u, floor, kink)).view(k, b)
                actor_loss = actor_loss + (self.teacher_scale * q.abs().mean(dim=(1, 2)).detach() * sq.mean(dim=1)).sum()
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_opt.step()
            polyak_update(self.actor.parameters(), self.actor_t.parameters(), a.tau)
            polyak_update(self.critic.parameters(), self.critic_t.parameters(), a.tau)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions of all environments, rows in member order (``obs`` ``(members * n_envs, obs)``)."""
        x = torch.from_numpy(obs.astype(np.float32)).view(self.members, -1, obs.shape[1])
        with torch.no_grad():
            return self.actor(x).reshape(-1).double().numpy()

    def policies(self, steps: int) -> list[Policy]:
        """Each member's actor as a policy, its member index and the population size in the metadata."""
        return [self.actor.to_policy(m, self.cfg.kind, {**self.policy_meta(steps), "population_member": m})
                for m in range(self.members)]

    def state(self) -> None:
        """No continuable state: a population's members cannot yet be continued one by one (``init_agent``)."""
        return None

    def copy_member(self, src: int, dst: int) -> None:
        """Member ``dst`` takes over ``src``'s actor, critics, their targets and both optimisers' moments (the
        exploit step of population-based training); replay slices, environments and noise stay each member's."""
        nc = self.cfg.algo.n_critics
        with torch.no_grad():
            for net, opt, rows in ((self.actor, self.actor_opt, 1), (self.critic, self.critic_opt, nc),
                                   (self.actor_t, None, 1), (self.critic_t, None, nc)):
                for p in net.parameters():
                    tensors = [p] + ([] if opt is None else [t for k, t in opt.state.get(p, {}).items() if k != "step"])
                    for t in tensors:
                        t[dst * rows:(dst + 1) * rows] = t[src * rows:(src + 1) * rows]


def teacher_action(cfg: TrainConfig, obs: np.ndarray) -> np.ndarray:
    """The run's teacher's action on observations ``(n, obs)`` in actor units (its acceleration / |a_min|)."""
    return teacher_acceleration(cfg.kind, obs, cfg.reward) / -cfg.reward.a_min


def decay_progress(step: int, cfg: TrainConfig) -> float:
    """0 until ``decay_start * total_steps``, then linearly up to 1 at ``total_steps``."""
    start = cfg.algo.decay_start * cfg.total_steps
    return float(np.clip((step - start) / max(cfg.total_steps - start, 1.0), 0.0, 1.0))


class GateRunner:
    """Evaluates checkpoints with ``gate_fn``, in a forked worker process when ``background`` (so training goes
    on on one core while the gate runs on another), else in line. Results come back in submission order."""

    _fn = None

    def __init__(self, gate_fn, background: bool) -> None:
        self.gate_fn, self.pool, self.pending = gate_fn, None, []
        if background:
            if "fork" in mp.get_all_start_methods():
                self.pool = ProcessPoolExecutor(1, mp.get_context("fork"), initializer=GateRunner._install, initargs=(gate_fn,))

    @staticmethod
    def _install(gate_fn) -> None:
        worker_signals()
        GateRunner._fn = staticmethod(gate_fn)

    @staticmethod
    def _run(policy):
        return GateRunner._fn(policy)

    def submit(self, step: int, policy: Policy) -> None:
        fut = self.pool.submit(GateRunner._run, policy) if self.pool is not None else self.gate_fn(policy)
        self.pending.append((step, policy, fut))

    def ready(self, wait: bool = False, until: int | None = None):
        """``(step, policy, GateResult)`` of the evaluations finished so far (all of them when ``wait``; when
        ``until``, waiting for those of checkpoints up to that step)."""
        out = []
        while self.pending:
            step, policy, fut = self.pending[0]
            if self.pool is not None:
                if not (wait or (until is not None and step <= until) or fut.done()):
                    break
                fut = fut.result()
            out.append((step, policy, fut))
            self.pending.pop(0)
        return out

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)


def one_thread() -> None:
    """Torch and BLAS on one thread: the second core is the background gate's."""
    torch.set_num_threads(1)
    limit_blas_threads(1)


def train(cfg: TrainConfig, gate_fn, progress: bool = True, log=print, background_gate: bool | None = None) -> TrainResult:
    """Train one policy; ``gate_fn(policy) -> GateResult`` is evaluated every ``eval_every`` steps.

    The best checkpoint is the passing one with the highest gate return
    (or, if none passed, the one passing most checks), as the paper kept its
    best episode; with ``cfg.keep == "last"`` the final one is kept instead. ``background_gate`` (default: when the machine has at least
    two cores) runs the gate in a second process while training goes on; the
    checkpoints, their gate results and the choice are the same either way,
    only the wall times at which results are known differ (and so the step at
    which ``stop_after_pass`` stops). In the background the gate's results come
    back pickled: a ``gate_fn`` returning anything but a module-level class
    (``GateResult`` is one) needs ``background_gate=False``.
    """
    one_thread()
    agent = PopulationTD3(cfg) if cfg.population > 1 else TD3(cfg)
    rng = np.random.default_rng(cfg.seed)
    n_rows = cfg.n_envs * cfg.population  # each member steps its own cfg.n_envs environments
    env = make_env(dataclasses.replace(cfg, n_envs=n_rows), seed=int(rng.integers(2**31)))
    a = cfg.algo
    noise_rng = np.random.default_rng(int(rng.integers(2**31)))
    noise = (
        OUNoise(n_rows, a.ou_theta, a.ou_sigma, cfg.reward.dt, noise_rng)
        if a.exploration == "ou"
        else GaussianNoise(n_rows, a.gauss_sigma, noise_rng)
    )
    buf = agent.buffer()
    collector = NStepCollector(n_rows, a.n_step, agent.obs_dim, a.gamma, buf)
    obs = env.reset()
    ep_ret = np.zeros(n_rows)
    result = TrainResult(None, None, None, None)
    best_key = None
    passes_since = None
    t0 = time.perf_counter()
    bar = None
    if progress:
        bar = tqdm(total=cfg.total_steps, unit="step", unit_scale=True, desc=f"train {cfg.kind}", mininterval=1.0)
    step, next_eval, update_credit = 0, cfg.eval_every, 0.0
    if background_gate is None:
        background_gate = (os.cpu_count() or 1) >= 2
    gate = GateRunner(gate_fn, background_gate)

    last_gate = None
    eval_number: dict[int, int] = {}  # evaluation number of each checkpoint step

    def record(done) -> bool:
        """Book finished evaluations; True when ``stop_after_pass`` says stop."""
        nonlocal best_key, passes_since, last_gate
        for at, policy, g in done:
            result.checkpoints.append((at, policy))
            last_gate = g.to_dict()
            wall = time.perf_counter() - t0
            rec = {"step": at, "wall_s": wall, "passed": g.passed, "checks_counted": g.counted(),
                   **{f"check_{k}": v for k, v in g.checks.items()}, **g.figures}
            if "population_member" in policy.meta:
                rec["member"] = policy.meta["population_member"]
            result.evals.append(rec)
            key = g.key()
            if best_key is None or key > best_key:
                best_key = key
                result.best, result.best_gate = policy, g.to_dict()
            if g.passed and result.first_pass_step is None:
                result.first_pass_step, result.first_pass_wall_s = at, wall
                result.first_pass_policy, result.first_pass_gate = policy, g.to_dict()
                passes_since = 0
            elif passes_since is not None:
                passes_since += 1
            if bar is not None:
                bar.set_postfix_str(("PASS " if g.passed else "") + f"score={g.figures.get('score', 0):.1f}")
            if log is not None and bar is None:
                log(f"step {at}: {g.summary()}")
            if cfg.stop_after_pass and passes_since is not None and passes_since >= cfg.stop_after_pass:
                return True
        return False

    def exploit(last: int) -> None:
        """The member with the fewest gate checks passed (``GateResult.counted``) over the ``exploit_every``
        evaluations up to number ``last`` takes over the weights of the one with the most, if that one passed at
        least one more check per evaluation (not on the noise of checkpoints that fail alike)."""
        passed = np.zeros(cfg.population, dtype=int)
        for rec in result.evals:
            if last - cfg.exploit_every < eval_number[rec["step"]] <= last:
                passed[rec["member"]] += rec["checks_counted"]
        best, worst = int(np.argmax(passed)), int(np.argmin(passed))
        if passed[best] - passed[worst] >= cfg.exploit_every:
            agent.copy_member(best, worst)
            result.exploits.append({"step": step, "from": best, "to": worst, "checks_passed": passed.tolist()})
            if log is not None and bar is None:
                log(f"step {step}: member {worst} takes over member {best}'s weights (checks passed {passed.tolist()})")

    n_evals = 0
    cloned = not (cfg.teacher and cfg.bc_updates)
    while step < cfg.total_steps:
        # the realized action's range: outside [floor, kink] noise would have no effect
        floor = np.maximum(-env.v / (cfg.reward.dt * -cfg.reward.a_min), -1.0)
        kink = env.params.a_max / -cfg.reward.a_min  # per environment when the style draws a_max
        if step < cfg.teacher_steps:
            u = np.clip(teacher_action(cfg, obs) + noise(), np.minimum(floor, kink), kink)
        elif step < cfg.learning_starts:
            u = env.rng.uniform(-1.0, 1.0, n_rows)
        else:
            scale = 1.0 - (1.0 - a.noise_final_frac) * decay_progress(step, cfg)
            u = np.clip(np.clip(agent.act(obs), floor, kink) + scale * noise(), -1.0, kink)
        nobs, rew, term, trunc = env.step(u)
        collector.add(obs, env.a / -cfg.reward.a_min, rew, nobs, term, trunc)
        ep_ret += rew
        done = term | trunc
        if done.any():
            result.episode_returns.extend(ep_ret[done].tolist())
            ep_ret[done] = 0.0
            noise.reset(done)
            nobs = env.reset(done)
        obs = nobs
        step += cfg.n_envs
        if bar is not None:
            bar.update(cfg.n_envs)
        if step >= cfg.learning_starts and len(buf):  # the n-step collector fills the buffer n_step steps late
            if a.lr_final_frac != 1.0:
                frac = 1.0 - (1.0 - a.lr_final_frac) * decay_progress(step, cfg)
                for opt, lr in ((agent.actor_opt, a.actor_lr), (agent.critic_opt, a.critic_lr)):
                    for group in opt.param_groups:
                        group["lr"] = lr * frac
            if not cloned:
                cloned = True
                mse = agent.clone(buf, cfg.bc_updates)
                if log is not None and bar is None:
                    log(f"step {step}: actor cloned from the {cfg.teacher} teacher ({cfg.bc_updates} updates, "
                        f"mean squared error {mse:.2e})")
            update_credit += cfg.updates_per_step
            agent.actor_frozen = step < cfg.actor_warmup_steps
            if cfg.teacher_weight > 0:
                left = (cfg.teacher_until - step) / max(cfg.teacher_until - cfg.actor_warmup_steps, 1)
                agent.teacher_scale = cfg.teacher_weight * (float(np.clip(left, 0.0, 1.0)) if cfg.teacher_until else 1.0)
            while update_credit >= 1.0:
                agent.update(buf)
                update_credit -= 1.0
        if step >= next_eval:
            next_eval += cfg.eval_every
            if cfg.teacher and step < cfg.actor_warmup_steps + cfg.eval_every:
                continue  # the actor is (near) the teacher's clone still: nothing of its own to judge yet
            n_evals += 1
            eval_number[step] = n_evals
            for policy in agent.policies(step):
                gate.submit(step, policy)
            if cfg.population == 1:
                result.agent_states[step] = agent.state()
            if cfg.exploit_every and n_evals % cfg.exploit_every == 0:
                # on the evaluations before this one (checkpoints before this step), all finished (waited for): the
                # same choice on any machine
                if record(gate.ready(until=step - 1)):
                    break
                exploit(n_evals - 1)
        if gate.pending and record(gate.ready(wait=step >= cfg.total_steps)):
            break  # evaluations still running are dropped: training stopped before their checkpoints mattered
    gate.close()
    if cfg.keep == "last" and result.checkpoints:
        result.best, result.best_gate = result.checkpoints[-1][1], last_gate
    if bar is not None:
        bar.close()
    result.steps = step
    result.wall_s = time.perf_counter() - t0
    result.env_steps_per_s = step * cfg.population / result.wall_s
    return result


def save_run(result: TrainResult, out: Path) -> None:
    """Write the best policy, every checkpoint with its agent state (``step_N.agent.pt``), the evaluation log and the
    learning curve into ``out``."""

    out.mkdir(parents=True, exist_ok=True)
    if result.best is not None:
        result.best.meta["gate"] = result.best_gate
        result.best.save(out / "policy.safetensors")
    for step, pol in result.checkpoints:
        member = pol.meta.get("population_member")
        pol.save(out / "checkpoints" / (f"step_{step:08d}" + ("" if member is None else f"_m{member}") + ".safetensors"))
        if step in result.agent_states:
            torch.save(result.agent_states[step], out / "checkpoints" / f"step_{step:08d}{AGENT_SUFFIX}")
    (out / "train_log.json").write_text(
        json.dumps(
            {
                "first_pass_step": result.first_pass_step,
                "first_pass_wall_s": result.first_pass_wall_s,
                "steps": result.steps,
                "wall_s": result.wall_s,
                "env_steps_per_s": result.env_steps_per_s,
                "exploits": result.exploits,
                "best_gate": result.best_gate,
                "evals": result.evals,
                "episode_returns": result.episode_returns,
            },
            indent=1,
        )
    )
    learning_curve(result.episode_returns, out / "learning_curve.png")

