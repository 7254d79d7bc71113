"""Population training: K agents in stacked networks learn exactly as K separate ones would, each from its own
data; the benchmark over seeds; the staged gate."""

import json

import numpy as np
import pytest
import torch

from sumo_rlcf.training.config import AlgoConfig, TrainConfig, load_config
from sumo_rlcf.training.gates import make_gate
from sumo_rlcf.training.td3 import TD3, PopulationBuffer, PopulationTD3, save_run, train


def _cfg(population=3, **kw) -> TrainConfig:
    return TrainConfig(kind="follow", seed=5, population=population, n_envs=4,
                       algo=AlgoConfig(batch_size=16, critic_hidden=[16, 16], **kw))


def _fill(agent, rows_per_env: int = 40, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    buf = agent.buffer()
    n = agent.cfg.n_envs * agent.cfg.population
    for _ in range(rows_per_env):
        obs, nobs = rng.random((n, 4)), rng.random((n, 4))
        buf.add(obs, rng.uniform(-1, 1, n), rng.normal(size=n), nobs, np.full(n, 0.9), np.arange(n))
    return buf


def test_the_buffer_gives_each_member_only_its_own_environments_rows():
    buf = PopulationBuffer(3, 2, 10, 4, torch.Generator().manual_seed(0))
    obs = np.arange(6, dtype=float)[:, None].repeat(4, axis=1)  # row i marked with env i
    buf.add(obs, np.zeros(6), np.zeros(6), obs, np.ones(6), np.arange(6))
    buf.add(obs[[5]], np.zeros(1), np.zeros(1), obs[[5]], np.ones(1), np.array([5]))
    assert buf.count.tolist() == [2, 2, 3] and len(buf) == 2
    o = buf.sample(200)[0]
    for m in range(3):
        assert set(o[m, :, 0].tolist()) == {2.0 * m, 2.0 * m + 1}


@pytest.mark.parametrize("norm", [False, True])
def test_member_critics_are_each_members_own_networks(norm):
    agent = PopulationTD3(_cfg(critic_layer_norm=norm))
    k, nc = 3, 2
    obs, act = torch.rand(k, 8, 4), torch.rand(k, 8, 1) * 2 - 1
    q = agent._q(agent.critic, obs, act)
    first = agent._q(agent.critic, obs, act, first=True)
    for m in range(k):
        for c in range(nc):
            i = m * nc + c
            x = torch.cat([obs[m], act[m]], dim=1)
            for j, (w, b) in enumerate(zip(agent.critic.weights, agent.critic.biases)):
                x = torch.nn.functional.linear(x, w[i], b[i])
                if j < len(agent.critic.weights) - 1:
                    x = torch.relu((x - x.mean(1, keepdim=True)) / torch.sqrt(x.var(1, unbiased=False, keepdim=True) + 1e-5)
                                   if norm else x)
            torch.testing.assert_close(q[m, c], x)
        torch.testing.assert_close(first[m], q[m, 0])


def test_a_member_learns_from_its_own_data_alone():
    """Changing member 1's replay data changes member 1's update and nothing of members 0 and 2."""
    after = []
    for data_seed in (0, 1):
        agent = PopulationTD3(_cfg())
        buf = _fill(agent, seed=0)
        if data_seed:
            buf.data[1] = torch.rand_like(buf.data[1])
        for _ in range(4):
            agent.update(buf)
        after.append([p.detach().clone() for p in (*agent.actor.parameters(), *agent.critic.parameters())])
    for p0, p1 in zip(*after):
        rows = p0.shape[0]
        per = rows // 3  # actor layers stack 3 members, critic layers 3 x 2 critics
        same = [torch.equal(p0[m * per:(m + 1) * per], p1[m * per:(m + 1) * per]) for m in range(3)]
        assert same == [True, False, True]


def test_population_members_start_different_and_one_member_matches_a_lone_agent_update():
    """Each member is a TD3 agent: with member 0's weights and the same minibatch, a lone agent's critic loss
    gradient is member 0's share of the population's."""
    agent = PopulationTD3(_cfg())
    w = agent.actor.weights[0]
    assert not torch.equal(w[0], w[1])
    lone = TD3(TrainConfig(kind="follow", n_envs=4, algo=AlgoConfig(batch_size=16, critic_hidden=[16, 16],
                                                                  batched_critics=True)))
    with torch.no_grad():
        for lw, pw in zip(lone.critic.weights, agent.critic.weights):
            lw.copy_(pw[:2])
        for lb, pb in zip(lone.critic.biases, agent.critic.biases):
            lb.copy_(pb[:2])
    obs, act, y = torch.rand(3, 16, 4), torch.rand(3, 16, 1), torch.rand(3, 16, 1)
    loss = ((agent._q(agent.critic, obs, act) - y[:, None]) ** 2).mean(dim=(2, 3)).sum()
    loss.backward()
    lone_loss = sum(((q - y[0]) ** 2).mean() for q in lone.critic(obs[0], act[0]))
    lone_loss.backward()
    for lw, pw in zip(lone.critic.weights, agent.critic.weights):
        torch.testing.assert_close(lw.grad, pw.grad[:2])


def test_population_training_is_reproducible_and_saves_every_members_checkpoints(tmp_path):
    cfg = TrainConfig(kind="free", seed=3, population=2, total_steps=1200, n_envs=4, learning_starts=400,
                      eval_every=600, algo=AlgoConfig(actor_hidden=[8], critic_hidden=[16, 16], batch_size=32))
    runs = [train(cfg, make_gate(cfg), progress=False, log=None, background_gate=False) for _ in range(2)]
    for (_, p), (_, q) in zip(runs[0].checkpoints, runs[1].checkpoints):
        for (wa, _), (wb, _) in zip(p.weights, q.weights):
            np.testing.assert_array_equal(wa, wb)
    res = runs[0]
    assert [(e["step"], e["member"]) for e in res.evals] == [(600, 0), (600, 1), (1200, 0), (1200, 1)]
    assert res.steps == 1200 and res.env_steps_per_s > 0
    save_run(res, tmp_path)
    names = sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
    assert names == [f"step_{s:08d}_m{m}.safetensors" for s in (600, 1200) for m in (0, 1)]
    assert json.loads((tmp_path / "train_log.json").read_text())["evals"][1]["member"] == 1


@pytest.mark.parametrize("key, value, message", [
    ("population", 0, "population must be positive"),
    ("init_policy", "default", "does not support init_policy"),
])
def test_population_settings_that_cannot_work_are_refused(key, value, message):
    with pytest.raises(ValueError, match=message):
        cfg = TrainConfig(kind="follow", **{"population": 2, key: value})
        PopulationTD3(cfg)


def test_the_staged_gate_decides_as_the_full_one_and_completes_a_passing_record():
    from sumo_rlcf.eval.gate import GateLimits, evaluate_gate
    from sumo_rlcf.model.registry import load_model
    from sumo_rlcf.training.gates import arbitrated

    m = load_model("default")
    limits = GateLimits(n_episodes=50)
    fn = arbitrated(m.free, m.follow)
    short = evaluate_gate(fn, m.params, limits, with_advisories=False)
    full = evaluate_gate(fn, m.params, limits)
    assert short.checks == full.checks and short.advisories == {} and full.advisories
    assert all(full.figures[k] == v for k, v in short.figures.items())
    cfg = load_config("training/benchmark_follow.toml", population=2, eval_episodes=50)
    g = make_gate(cfg, m.free)(m.follow)
    assert g.passed and g.advisories == full.advisories


def test_benchmark_seeds_are_parsed_and_bad_ones_named(capsys):
    from sumo_rlcf.benchmark import main, summarize
    from sumo_rlcf.util.cli import parse_seeds

    assert parse_seeds("1-3,7,2") == [1, 2, 3, 7]
    for bad, says in (("3-1", "runs backwards"), ("a", "expected seeds like"), ("1-", "expected seeds like")):
        assert main(["--seeds", bad]) == 2
        assert says in capsys.readouterr().err
    assert main(["--seeds", "1", "--seed", "1"]) == 2
    runs = [{"passed": True, "first_pass_wall_s": w} for w in (30.0, 50.0)] + [{"passed": False, "first_pass_wall_s": None}]
    assert summarize(runs) == {"seeds": 3, "passed": 2, "median_first_pass_wall_s": 50.0, "worst_first_pass_wall_s": None}


def test_benchmark_writes_benchmark_json_and_a_loadable_model_of_the_first_pass(tmp_path, monkeypatch, capsys):
    """Two seeds of a tiny free-policy population under a stand-in gate that member 1 passes from step 1000 on:
    each seed's first pass, its member, and a model file ``load_model`` reads."""
    from sumo_rlcf import benchmark
    from sumo_rlcf.eval.gate import GateResult
    from sumo_rlcf.model.registry import load_model

    def gate(cfg, free=None):
        def judge(pol):
            ok = pol.meta["population_member"] == 1 and pol.meta["steps"] >= 1000
            return GateResult(ok, {"stand_in": ok}, {"score": float(pol.meta["steps"])})
        return judge

    monkeypatch.setattr(benchmark, "make_gate", gate)
    cfg = tmp_path / "free.toml"
    cfg.write_text('kind = "free"\nseed = 1\ntotal_steps = 3000\nn_envs = 4\npopulation = 2\nlearning_starts = 200\n'
                   'eval_every = 500\n[algo]\nactor_hidden = [8]\ncritic_hidden = [8, 8]\nbatch_size = 16\n')
    out = tmp_path / "bench"
    assert benchmark.main(["--config", str(cfg), "--seeds", "4-5", "--out", str(out), "--no-progress"]) == 0
    report = json.loads((out / "benchmark.json").read_text())
    assert (report["seeds"], report["passed"], report["population"]) == (2, 2, 2)
    for run, seed in zip(report["runs"], (4, 5)):
        assert (run["seed"], run["passed"], run["first_pass_step"], run["first_pass_member"]) == (seed, True, 1000, 1)
        model = load_model(run["policy"])
        assert model.free.meta["population_member"] == 1 and model.meta["gate"]["passed"]
        assert (out / f"seed_{seed}" / "train_log.json").is_file()
    assert report["worst_first_pass_wall_s"] >= report["median_first_pass_wall_s"] > 0
    assert "passed 2 of 2" in capsys.readouterr().out


def test_a_benchmark_of_another_drivers_free_policy_keeps_it_alone_and_a_mismatched_follow_config_is_refused(
        tmp_path, monkeypatch, capsys):
    """A free driver with v_des 29.6 has no shipped follow half: its first pass is kept as a policy file instead of
    failing to pack after the training; a follow config gated with another driver's free policy stops before
    training, naming the difference."""
    from sumo_rlcf import benchmark
    from sumo_rlcf.eval.gate import GateResult
    from sumo_rlcf.model.policy import load_policy

    monkeypatch.setattr(benchmark, "make_gate", lambda cfg, free=None: lambda pol: GateResult(
        pol.meta["steps"] >= 1000, {"stand_in": pol.meta["steps"] >= 1000}, {"score": 0.0}))
    cfg = tmp_path / "free.toml"
    cfg.write_text('kind = "free"\nseed = 1\ntotal_steps = 1500\nn_envs = 4\npopulation = 2\nlearning_starts = 200\n'
                   'eval_every = 500\n[algo]\nactor_hidden = [8]\ncritic_hidden = [8, 8]\nbatch_size = 16\n'
                   '[reward]\nv_des = 29.6\n')
    out = tmp_path / "bench"
    assert benchmark.main(["--config", str(cfg), "--out", str(out), "--no-progress"]) == 0
    assert "v_des: 29.6 vs 15.0" in capsys.readouterr().out
    run = json.loads((out / "benchmark.json").read_text())["runs"][0]
    pol = load_policy(run["policy"])
    assert run["policy"].endswith("first_pass_policy.safetensors") and pol.params.v_des == 29.6 and pol.meta["gate"]["passed"]
    follow = tmp_path / "follow.toml"
    follow.write_text('kind = "follow"\nfree_policy = "default"\n[reward]\nv_des = 20.0\n')
    assert benchmark.main(["--config", str(follow), "--out", str(tmp_path / "b2"), "--no-progress"]) == 2
    assert "another driver's (v_des: 15.0 vs 20.0" in capsys.readouterr().err and not (tmp_path / "b2").exists()


def test_the_peer_comparison_names_what_is_missing(monkeypatch, capsys):
    import importlib.util

    from sumo_rlcf import peer_benchmark

    assert peer_benchmark.main(["--seeds", "2-1"]) == 2
    assert "runs backwards" in capsys.readouterr().err
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    assert peer_benchmark.main(["--seeds", "1"]) == 2
    assert 'pip install -e ".[peer]"' in capsys.readouterr().err
    assert peer_benchmark.main(["--config", "training/benchmark_follow.toml"]) == 2  # it has a teacher
    assert "stable-baselines3 trains from scratch" in capsys.readouterr().err


def test_copy_member_hands_one_members_networks_and_moments_to_another_alone():
    agent = PopulationTD3(_cfg())
    buf = _fill(agent)
    for _ in range(4):
        agent.update(buf)
    before = [p.detach().clone() for p in agent.critic.parameters()]
    agent.copy_member(2, 0)
    nc = 2
    for net, rows in ((agent.actor, 1), (agent.actor_t, 1), (agent.critic, nc), (agent.critic_t, nc)):
        for p in net.parameters():
            assert torch.equal(p[0:rows], p[2 * rows:3 * rows])
    for p, old in zip(agent.critic.parameters(), before):
        assert torch.equal(p[nc:2 * nc], old[nc:2 * nc]) and not torch.equal(p[:nc], old[:nc])
        for key in ("exp_avg", "exp_avg_sq"):
            m = agent.critic_opt.state[p][key]
            assert torch.equal(m[:nc], m[2 * nc:3 * nc])
    obs = torch.rand(3, 5, 4)
    u = agent.actor(obs[[2, 2, 2]])
    torch.testing.assert_close(u[0], u[2])


def test_the_exploit_step_copies_the_member_passing_most_checks_over_the_worst_reproducibly():
    """A stand-in gate where member 1 always passes two checks and the others none: every second evaluation the
    member that passed fewest (the first such, member 0) takes over member 1's weights; twice the same."""
    from sumo_rlcf.eval.gate import GateResult

    def gate(pol):
        ok = pol.meta["population_member"] == 1
        return GateResult(False, {"a": ok, "b": ok, "c": False}, {"score": 0.0})

    cfg = TrainConfig(kind="free", seed=3, population=3, total_steps=2400, n_envs=4, learning_starts=400,
                      eval_every=400, exploit_every=2,
                      algo=AlgoConfig(actor_hidden=[8], critic_hidden=[16, 16], batch_size=32))
    runs = [train(cfg, gate, progress=False, log=None, background_gate=False) for _ in range(2)]
    ex = runs[0].exploits
    assert ex == runs[1].exploits and len(ex) == 3
    assert all((e["from"], e["to"]) == (1, 0) for e in ex)
    assert ex[0]["checks_passed"] == [0, 2, 0]  # evaluation 1 only: evaluation 2 is the one just submitted
    assert ex[1]["checks_passed"] == [0, 4, 0]
    last = {(e["step"], e["member"]) for e in runs[0].evals}
    assert (2400, 2) in last
    with pytest.raises(ValueError, match="needs population >= 2"):
        TrainConfig(kind="free", exploit_every=2)
