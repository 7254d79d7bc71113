"""The peer comparison: stable-baselines3's TD3 on the project's gymnasium environment (``sumo_rlcf/Follow-v0``),
with a training config's reward, leaders, episodes, networks and TD3 settings, gated every ``eval_every`` steps by
the same gate (in a second process, as this trainer's), for a wall-time budget.

Its actor (Linear-ReLU-...-Linear-tanh) is this project's policy architecture, so each checkpoint becomes a
``Policy`` and passes through exactly the gate the project's own checkpoints do. stable-baselines3 is an optional
extra (``pip install -e ".[peer]"``)."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from sumo_rlcf.model.policy import Policy
from sumo_rlcf.training import gym_env
from sumo_rlcf.training.config import TrainConfig
from sumo_rlcf.training.td3 import GateRunner, one_thread

ENV_ID = {"follow": "sumo_rlcf/Follow-v0", "free": "sumo_rlcf/Free-v0"}


def sb3_policy(model, cfg: TrainConfig, steps: int) -> Policy:
    """The stable-baselines3 actor's weights as a ``Policy`` (same layers, tanh output)."""
    linears = [m for m in model.actor.mu if m.__class__.__name__ == "Linear"]
    weights = [(m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy()) for m in linears]
    return Policy(cfg.kind, weights, {"reward_params": cfg.reward.to_dict(), "algorithm": "sb3-td3", "steps": steps,
                                      "seed": cfg.seed, "output": "tanh -> min(-a_min * u, a_max)"})


def train_sb3(cfg: TrainConfig, gate_fn, wall_budget_s: float) -> dict:
    """Train stable-baselines3 TD3 until ``wall_budget_s`` or the first gate pass; ``{passed, first_pass_wall_s,
    first_pass_step, env_steps, wall_s, env_steps_per_s}``."""
    from stable_baselines3 import TD3 as SB3TD3  # the optional extra: imported only when the comparison runs
    from stable_baselines3.common.callbacks import BaseCallback  # the optional extra, as above
    from stable_baselines3.common.noise import NormalActionNoise  # the optional extra, as above

    a = cfg.algo
    one_thread()  # as this project's trainer: the gate runs on the second core
    gym_env.register()
    env = gym.make(ENV_ID[cfg.kind], params=cfg.reward, **({"ou": cfg.leader} if cfg.kind == "follow" else {}),
                   config=cfg.env)
    model = SB3TD3(
        "MlpPolicy", env, learning_rate=a.actor_lr, buffer_size=a.buffer_size, learning_starts=cfg.learning_starts,
        batch_size=a.batch_size, tau=a.tau, gamma=a.gamma, train_freq=1, gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(1), np.full(1, a.gauss_sigma)), policy_delay=a.policy_delay,
        target_policy_noise=a.target_noise, target_noise_clip=a.target_noise_clip, seed=cfg.seed, device="cpu",
        policy_kwargs={"net_arch": {"pi": list(a.actor_hidden), "qf": list(a.critic_hidden)}}, verbose=0)
    gate = GateRunner(gate_fn, background=True)
    out = {"passed": False, "first_pass_wall_s": None, "first_pass_step": None}
    t0 = time.perf_counter()

    class Gated(BaseCallback):
        def _on_step(self) -> bool:
            n = self.num_timesteps
            if n % cfg.eval_every == 0:
                gate.submit(n, sb3_policy(self.model, cfg, n))
            for step, _, g in gate.ready():
                if g.passed and not out["passed"]:
                    out.update(passed=True, first_pass_wall_s=time.perf_counter() - t0, first_pass_step=step)
            return not out["passed"] and time.perf_counter() - t0 < wall_budget_s

    model.learn(total_timesteps=cfg.total_steps, callback=Gated())
    wall = time.perf_counter() - t0
    gate.close()
    steps = int(model.num_timesteps)
    return {**out, "env_steps": steps, "wall_s": wall, "env_steps_per_s": steps / wall}
