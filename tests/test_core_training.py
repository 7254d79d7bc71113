"""Trainer pieces and a short training run whose return improves."""

import numpy as np
import pytest
import torch

from sumo_rlcf.core.observation import StyleRanges
from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.training.config import AlgoConfig, TrainConfig, config_from_dict, load_config
from sumo_rlcf.training.env import ENVS
from sumo_rlcf.training.gates import make_gate
from sumo_rlcf.training.td3 import TD3, NStepCollector, ReplayBuffer, polyak_update, train


def test_polyak_update():
    a, b = [torch.ones(3)], [torch.zeros(3)]
    polyak_update(a, b, 0.1)
    np.testing.assert_allclose(b[0].numpy(), 0.1)


def test_ddpg_is_a_td3_preset():
    cfg = config_from_dict({"algo": {"algorithm": "ddpg"}})
    assert (cfg.algo.n_critics, cfg.algo.target_noise, cfg.algo.policy_delay) == (1, 0.0, 1)
    paper = load_config("training/paper_ddpg_follow.toml")
    a = paper.algo
    assert (a.algorithm, a.actor_lr, a.critic_lr, a.gamma, a.buffer_size, a.batch_size, a.tau) == (
        "ddpg", 1e-3, 1e-3, 0.95, 100_000, 32, 0.001,
    )
    assert (a.exploration, a.ou_theta, a.ou_sigma, a.actor_hidden, a.critic_hidden, a.n_step) == ("ou", 0.15, 0.2, [32, 32], [32, 32], 1)
    assert paper.n_envs == 1


def test_config_errors_name_the_key(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("kind = 'follow'\n[algo]\nlearning_rate = 1\n")
    with pytest.raises(ValueError, match=r"c\.toml \[algo\]: unknown keys \['learning_rate'\]; known: \['actor_hidden', 'actor_lr'"):
        load_config(p)
    p.write_text("kind = 'drive'\n")
    with pytest.raises(ValueError, match="kind must be"):
        load_config(p)


def test_n_step_returns_by_hand():
    buf = ReplayBuffer(100, 1, torch.Generator().manual_seed(0))
    col = NStepCollector(1, 3, 1, 0.5, buf)
    f = np.zeros(1, dtype=bool)
    for k, r in enumerate([1.0, 2.0, 4.0, 8.0]):
        col.add(np.array([[k]]), np.array([0.0]), np.array([r]), np.array([[k + 1]]), f, f)
    # two full 3-step windows: 1 + 0.5*2 + 0.25*4 = 3 (boot from s3), 2 + 2 + 2 = 6 (boot from s4)
    rows = buf.data[: len(buf)].numpy()
    np.testing.assert_allclose(rows[:, 2], [3.0, 6.0])
    np.testing.assert_allclose(rows[:, 3], [3.0, 4.0])
    np.testing.assert_allclose(rows[:, 4], [0.125, 0.125])
    # a termination flushes the pending ones without bootstrap
    col.add(np.array([[4]]), np.array([0.0]), np.array([16.0]), np.array([[5]]), np.array([True]), f)
    rows = buf.data[: len(buf)].numpy()
    np.testing.assert_allclose(rows[2:, 2], [4 + 4 + 4, 8 + 8, 16])
    np.testing.assert_allclose(rows[2:, 4], 0.0)


def _short_cfg(steps: int) -> TrainConfig:
    return TrainConfig(
        kind="free", seed=3, total_steps=steps, n_envs=8, learning_starts=1000, updates_per_step=4.0,
        eval_every=max(steps // 4, 1000), algo=AlgoConfig(actor_hidden=[16], critic_hidden=[64, 64], n_step=3, target_noise=0.05, target_noise_clip=0.1),
    )


def test_training_is_reproducible_with_the_gate_in_line_or_in_the_background():
    runs = []
    for background in (True, False):
        res = train(_short_cfg(2000), make_gate(_short_cfg(2000)), progress=False, log=None, background_gate=background)
        runs.append((np.concatenate([w.ravel() for w, _ in res.best.weights]), [(e["step"], e["score"]) for e in res.evals]))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1] and len(runs[0][1]) == 2


def test_batched_critics_compute_what_separate_ones_do():
    cfg = TrainConfig(kind="follow", algo=AlgoConfig(n_critics=2))
    sep = TD3(cfg).critic
    cfg.algo.batched_critics = True
    bat = TD3(cfg).critic
    for a, b in zip(sep.parameters(), bat.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)  # same initial weights
    obs, act = torch.rand(64, 4), torch.rand(64, 1) * 2 - 1
    for qa, qb in zip(sep(obs, act), bat(obs, act)):
        torch.testing.assert_close(qa, qb)
    # one layer stack per critic, as nn.Linear initialises it: the two critics differ
    assert not torch.equal(sep(obs, act)[0], sep(obs, act)[1])


@pytest.mark.slow
def test_short_training_improves_return():
    # car following: the random policy of the first episodes crashes into the OU leader almost every time
    cfg = TrainConfig(
        kind="follow", seed=0, total_steps=20000, n_envs=8, learning_starts=4000, updates_per_step=4.0,
        eval_every=20000, eval_episodes=100,
        algo=AlgoConfig(n_step=5, target_noise=0.05, target_noise_clip=0.1, exploration="gaussian", gauss_sigma=0.1),
    )
    res = train(cfg, make_gate(cfg), progress=False, log=None)
    r = np.array(res.episode_returns)
    first, last = r[:40].mean(), r[-40:].mean()
    assert last > first + 100, (first, last)


def test_run_is_saved_with_checkpoints_and_can_be_reselected(tmp_path):
    from sumo_rlcf.model.policy import load_policy
    from sumo_rlcf.training.gates import reselect
    from sumo_rlcf.training.td3 import save_run

    cfg = TrainConfig(kind="follow", seed=1, total_steps=1600, n_envs=8, learning_starts=800, eval_every=400,
                      eval_episodes=20, algo=AlgoConfig(critic_hidden=[16, 16]))
    res = train(cfg, make_gate(cfg), progress=False, log=None)
    save_run(res, tmp_path)
    assert (tmp_path / "policy.safetensors").is_file() and (tmp_path / "learning_curve.png").is_file()
    steps = sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
    assert steps == sorted(f"step_{s:08d}{x}" for s in (400, 800, 1200, 1600) for x in (".safetensors", ".agent.pt"))
    free = TD3(TrainConfig(kind="free", algo=AlgoConfig(actor_hidden=[16]))).actor.to_policy(
        "free", {"reward_params": cfg.reward.to_dict()}
    )
    pol, gate, step = reselect(tmp_path, free)
    assert step in (400, 800, 1200, 1600)
    np.testing.assert_array_equal(pol.weights[0][0], load_policy(tmp_path / "checkpoints" / f"step_{step:08d}.safetensors").weights[0][0])
    assert "standstill_start" in gate.advisories


def test_benchmark_finds_its_default_config_from_any_directory(tmp_path, monkeypatch, capsys):
    from sumo_rlcf import benchmark

    monkeypatch.chdir(tmp_path)
    assert benchmark.main(["--steps", "0"]) == 2  # the config was found and read: only the step cap is refused
    assert "total_steps must be positive" in capsys.readouterr().err


def test_a_run_continues_from_the_agent_state_of_a_checkpoint_critics_included(tmp_path):
    """``init_agent``: the four networks, both optimisers and the update count of a checkpoint, so a fine-tune does
    not start from fresh critics; the learning rates are the new config's; another agent's state is refused."""
    from dataclasses import replace

    from sumo_rlcf.model.policy import load_policy
    from sumo_rlcf.training.td3 import save_run

    cfg = TrainConfig(kind="follow", seed=1, total_steps=1600, n_envs=8, learning_starts=400, eval_every=800,
                      eval_episodes=20, algo=AlgoConfig(critic_hidden=[16, 16]))
    save_run(train(cfg, make_gate(cfg), progress=False, log=None), tmp_path)
    state_file = tmp_path / "checkpoints" / "step_00000800.agent.pt"
    saved = torch.load(state_file, weights_only=True)
    cont = replace(cfg, init_agent=str(state_file), algo=replace(cfg.algo, actor_lr=1e-5))
    agent = TD3(cont)
    for name in ("actor", "actor_t", "critic", "critic_t"):
        for k, v in getattr(agent, name).state_dict().items():
            torch.testing.assert_close(v, saved[name][k], rtol=0, atol=0)
    assert agent.n_updates == saved["n_updates"] > 0
    assert agent.actor_opt.state_dict()["state"][0]["step"] == saved["actor_opt"]["state"][0]["step"]
    assert agent.actor_opt.param_groups[0]["lr"] == 1e-5 and agent.critic_opt.param_groups[0]["lr"] == cfg.algo.critic_lr
    ckpt = load_policy(tmp_path / "checkpoints" / "step_00000800.safetensors")
    for (w, _), (w0, _) in zip(agent.actor.to_policy("follow", {}).weights, ckpt.weights):
        np.testing.assert_array_equal(w, w0)
    # continued with the actor frozen: the actor stays the checkpoint's, the critics go on learning from theirs
    res = train(replace(cont, total_steps=800, eval_every=400, actor_warmup_steps=10_000, keep="last"), make_gate(cfg),
                progress=False, log=None)
    assert [s for s, _ in res.checkpoints] == [400, 800] and res.best is res.checkpoints[-1][1]  # keep: the last
    np.testing.assert_array_equal(res.best.weights[0][0], ckpt.weights[0][0])
    after = res.agent_states[800]
    assert after["n_updates"] > saved["n_updates"]
    assert any(not torch.equal(after["critic"][k], v) for k, v in saved["critic"].items())
    with pytest.raises(ValueError, match=r"critic_hidden \[16, 16\] there, \[32, 32\] here"):
        TD3(replace(cont, algo=replace(cont.algo, critic_hidden=[32, 32])))
    with pytest.raises(ValueError, match="style"):
        TD3(replace(cont, style=StyleRanges(T=[0.6, 2.5])))
    with pytest.raises(ValueError, match="kind 'follow' there"):
        TD3(replace(cont, kind="free"))
    with pytest.raises(ValueError, match="keep must be 'best' or 'last'"):
        replace(cont, keep="first")
    with pytest.raises(ValueError, match="init_policy and init_agent"):
        replace(cont, init_policy="default")
    with pytest.raises(ValueError, match="no such file"):
        TD3(replace(cfg, init_agent=str(tmp_path / "missing.agent.pt")))
    (tmp_path / "junk.agent.pt").write_text("not an archive")
    with pytest.raises(ValueError, match="not an agent state"):
        TD3(replace(cfg, init_agent=str(tmp_path / "junk.agent.pt")))


def test_an_anchor_holds_the_actor_near_a_policy_where_its_style_weight_says(tmp_path):
    """``anchor_policy``: the actor loss adds a behaviour-cloning term toward a frozen policy, so an actor learning
    at a high rate stays near it; ``anchor_T`` ramps the term over the style's T."""
    from dataclasses import replace

    cfg = TrainConfig(kind="follow", seed=1, total_steps=3200, n_envs=8, learning_starts=400, eval_every=3200,
                      eval_episodes=20, algo=AlgoConfig(critic_hidden=[16, 16], actor_lr=1e-3))
    start = TD3(cfg)  # a fresh actor, whose actions are not yet cut at the floor or the a_max kink
    ckpt = str(tmp_path / "anchor.safetensors")
    start.actor.to_policy("follow", {"reward_params": cfg.reward.to_dict()}).save(ckpt)
    env, seen = ENVS["follow"](64, seed=0), []
    o = env.reset()
    for k in range(300):  # states the anchor policy drives into, as the buffer holds
        o = env.step(start.act(o))[0]
        seen += [o] if k % 10 == 0 else []
    obs = torch.from_numpy(np.concatenate(seen).astype(np.float32))

    def realized(policy=None) -> torch.Tensor:
        if policy is not None:
            start.actor.load_policy(policy)
        with torch.no_grad():  # the realized actions, which the anchor compares
            return start.actor.realized(start.actor(obs), *start.cuts(obs, start.actor))

    before = realized()
    moved = {w: float((realized(train(replace(cfg, init_policy=ckpt, anchor_policy=ckpt if w else "", anchor_weight=w),
                                     make_gate(cfg), progress=False, log=None).best) - before).abs().mean())
             for w in (0.0, 100.0)}
    assert moved[100.0] < 0.3 * moved[0.0], moved
    # the ramp over T, on a style-conditioned agent
    styled = TrainConfig(kind="follow", style=StyleRanges(T=[0.6, 2.5]), anchor_policy="x", anchor_weight=1.0,
                         anchor_T=[0.5, 0.7])
    agent = TD3.__new__(TD3)
    agent.cfg = styled
    o = torch.zeros(4, ENVS["follow"].obs_dim + 1)
    o[:, -1] = torch.from_numpy(styled.style.normalize(RewardParams(T=np.array([0.4, 0.6, 0.65, 2.0])))[:, 0])
    torch.testing.assert_close(agent.anchor_weights(o)[:, 0], torch.tensor([0.0, 0.5, 0.75, 1.0]))
    for bad, match in [
        (dict(anchor_policy=ckpt), "set both"),
        (dict(anchor_weight=1.0), "set both"),
        (dict(anchor_T=[0.5, 0.7]), "anchor_T set without anchor_policy"),
        (dict(anchor_policy=ckpt, anchor_weight=1.0, anchor_T=[0.7, 0.5]), "T0 < T1"),
        (dict(anchor_policy=ckpt, anchor_weight=1.0, anchor_T=[0.5, 0.7]), "needs a style-conditioned run"),
    ]:
        with pytest.raises(ValueError, match=match):
            replace(cfg, **bad)
    with pytest.raises(ValueError, match="anchor_policy has layers"):
        TD3(replace(cfg, anchor_policy=ckpt, anchor_weight=1.0, algo=replace(cfg.algo, actor_hidden=[8])))
    with pytest.raises(ValueError, match="anchor_policy .* takes the style inputs"):
        TD3(replace(cfg, anchor_policy=ckpt, anchor_weight=1.0, style=StyleRanges(T=[0.6, 2.5])))


def test_train_warns_when_a_slow_driver_keeps_a_short_discount(tmp_path, monkeypatch, capsys):
    """A follow config for a driver 25 s from rest to its v_des, at the benchmark's gamma 0.97: the train command says
    which gamma crossval would use (its follower may learn to stay at rest); Table 3's driver and a slow driver
    with that gamma get no warning."""
    from sumo_rlcf import train as train_cli
    from sumo_rlcf.training.config import follow_gamma, slow_driver_warning

    slow = {"kind": "follow", "algo": {"gamma": 0.97}, "reward": {"v_des": 26.3, "a_max": 1.04}}
    want = follow_gamma(0.97, RewardParams(v_des=26.3, a_max=1.04))
    assert want == pytest.approx(1 - 0.03 * 7.5 / (26.3 / 1.04))
    assert f"gamma = {want:.4f}" in slow_driver_warning(config_from_dict(slow, "slow"))
    assert slow_driver_warning(config_from_dict({"kind": "follow", "algo": {"gamma": 0.97}}, "table 3")) is None
    assert slow_driver_warning(config_from_dict({**slow, "algo": {"gamma": want}}, "stretched")) is None
    assert slow_driver_warning(config_from_dict({**slow, "kind": "free"}, "free")) is None

    cfg = tmp_path / "slow.toml"
    cfg.write_text('kind = "follow"\n[algo]\ngamma = 0.97\n[reward]\nv_des = 26.3\na_max = 1.04\n')

    def stop(*args, **kwargs):
        raise ValueError("stopped before training")

    monkeypatch.setattr(train_cli, "run_training", stop)
    assert train_cli.main(["follow", "--config", str(cfg), "--out", str(tmp_path / "out")]) != 0
    err = capsys.readouterr().err
    assert "warning:" in err and "25.3 s from rest to its v_des" in err and "stopped before training" in err
