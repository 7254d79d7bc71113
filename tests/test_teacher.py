"""The IDM teacher at the start of a training run: its actions are the IDM of the run's driver on what the actor
sees, the actor cloned from it drives like it, and a run with a teacher passes only by beating it."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from sumo_rlcf.core.idm import IDMParams, idm_acceleration
from sumo_rlcf.core.observation import follow_observation, free_observation
from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.eval.gate import GateResult, evaluate_free_gate, free_driver_limits
from sumo_rlcf.training.config import AlgoConfig, TrainConfig
from sumo_rlcf.training.env import FollowEnv
from sumo_rlcf.training.gates import BeatsTeacher, make_gate
from sumo_rlcf.training.td3 import TD3, PopulationTD3, train
from sumo_rlcf.training.teacher import idm_params, teacher_acceleration

P = RewardParams(v_des=20.0, T=1.2, g_min=3.0, b_comf=1.5, a_max=1.8)


def test_the_teacher_is_the_drivers_idm_on_the_follow_observation():
    v, a, vl, g = np.array([10.0, 18.0, 5.0]), np.zeros(3), np.array([12.0, 10.0, 5.0]), np.array([30.0, 25.0, 60.0])
    got = teacher_acceleration("follow", follow_observation(v, a, vl, g, P), P)
    want = idm_acceleration(v, vl, g, IDMParams(v_des=20.0, T=1.2, g_min=3.0, a_max=1.8, b_comf=1.5))
    np.testing.assert_allclose(got, np.clip(want, P.a_min, P.a_max), rtol=1e-12)
    assert idm_params(P).T == 1.2 and idm_params(P).b_comf == 1.5


def test_the_teacher_sees_no_leader_at_g_max_and_cannot_brake_below_standstill():
    far = follow_observation(np.array([10.0]), np.zeros(1), np.array([0.0]), np.array([np.inf]), P)
    free = teacher_acceleration("free", free_observation(np.array([10.0]), np.zeros(1), P), P)
    np.testing.assert_allclose(teacher_acceleration("follow", far, P), free)
    np.testing.assert_allclose(free, 1.8 * (1 - 0.5**4))
    slow = follow_observation(np.array([0.2]), np.zeros(1), np.array([0.0]), np.array([0.5]), P)
    assert teacher_acceleration("follow", slow, P)[0] == pytest.approx(-0.2 / P.dt)


@pytest.mark.parametrize("kw, message", [
    ({"teacher": "gipps"}, "teacher must be one of idm"),
    ({"teacher_steps": 100}, "without a teacher"),
    ({"teacher": "idm", "bc_updates": -1}, "must be >= 0"),
    ({"teacher_weight": 2.0}, "without a teacher"),
    ({"teacher": "idm", "teacher_weight": -1.0}, "must be >= 0"),
])
def test_teacher_settings_that_cannot_work_are_refused(kw, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(kind="follow", **kw)


def _result(score: float, passed: bool = True) -> GateResult:
    return GateResult(passed, {"ou_no_collision": passed}, {"score": score})


def test_with_a_teacher_a_checkpoint_passes_only_if_it_scores_above_the_teacher():
    gate = BeatsTeacher(lambda pol: _result(pol), 190.0)
    low, high, failing = gate(189.9), gate(190.5), BeatsTeacher(lambda pol: _result(200.0, False), 190.0)(None)
    assert not low.passed and low.checks["beats_teacher"] is False and low.figures["teacher_score"] == 190.0
    assert high.passed and high.checks["beats_teacher"] is True
    assert not failing.passed and failing.checks["beats_teacher"] is True


def _teacher_states(params, n_envs=16, steps=100):
    """Observations along the teacher's own drives (the first 10 s of episodes, as its buffer holds them)."""
    env, seen = FollowEnv(n_envs, params, seed=9), []
    obs = env.reset()
    for _ in range(steps):
        seen.append(obs)
        obs, _, term, trunc = env.step_accel(teacher_acceleration("follow", obs, params))
        obs = env.reset(term | trunc) if (term | trunc).any() else obs
    return np.concatenate(seen)


def _teacher_cfg(**kw) -> TrainConfig:
    return TrainConfig(kind="follow", seed=2, population=2, n_envs=8, eval_episodes=20, teacher="idm",
                       algo=AlgoConfig(batch_size=128, critic_hidden=[16, 16], actor_lr=2e-3), **kw)


def test_every_member_cloned_from_the_teacher_drives_as_it():
    cfg = _teacher_cfg(bc_updates=1500, teacher_steps=800)
    agent = PopulationTD3(cfg)
    buf, obs = agent.buffer(), _teacher_states(cfg.reward)
    buf.add(obs, np.zeros(len(obs)), np.zeros(len(obs)), obs, np.ones(len(obs)), np.arange(len(obs)) % 16)
    want = teacher_acceleration("follow", obs, cfg.reward)
    before = [np.abs(p.accel(obs) - want) for p in agent.policies(0)]
    agent.clone(buf, cfg.bc_updates)
    for b, pol in zip(before, agent.policies(0)):
        err = np.abs(pol.accel(obs) - want)
        assert np.percentile(err, 50) < 0.1 and np.percentile(err, 90) < 0.8, np.percentile(err, [50, 90])
        assert np.percentile(b, 50) > 0.5  # a fresh actor does not drive as the IDM
    for w, wt in zip(agent.actor.weights, agent.actor_t.weights):
        torch.testing.assert_close(w, wt)


def test_a_run_with_a_teacher_judges_checkpoints_only_once_the_actor_learns_and_against_the_teacher():
    cfg = _teacher_cfg(total_steps=2400, learning_starts=800, eval_every=800, teacher_steps=800, bc_updates=200,
                       actor_warmup_steps=1600)
    gate = make_gate(cfg)
    assert isinstance(gate, BeatsTeacher) and 0 < gate.teacher_score
    res = train(cfg, gate, progress=False, log=None, background_gate=False)
    assert [e["step"] for e in res.evals] == [2400, 2400]  # 1600 + 800
    assert all("check_beats_teacher" in e and e["teacher_score"] == gate.teacher_score for e in res.evals)


@pytest.mark.parametrize("population", [1, 2])
def test_a_frozen_actor_stays_while_its_critics_learn_and_the_cloning_term_pulls_it_to_the_teacher(population):
    cfg = replace(_teacher_cfg(bc_updates=1), population=population)
    agent = (PopulationTD3 if population > 1 else TD3)(cfg)
    buf, obs = agent.buffer(), _teacher_states(cfg.reward)
    n = len(obs)
    buf.add(obs, np.zeros(n), np.zeros(n), obs, np.full(n, 0.9), np.arange(n) % 16)
    actor0 = [w.detach().clone() for w in agent.actor.parameters()]
    critic0 = [w.detach().clone() for w in agent.critic.weights]
    agent.actor_frozen = True
    for _ in range(4):
        agent.update(buf)
    assert all(torch.equal(a, b) for a, b in zip(actor0, agent.actor.parameters()))
    assert not all(torch.equal(a, b) for a, b in zip(critic0, agent.critic.weights))
    want = teacher_acceleration("follow", obs, cfg.reward)
    err = [np.median(np.abs(p.accel(obs) - want)) for p in agent.policies(0)]
    agent.actor_frozen, agent.teacher_scale = False, 100.0
    for _ in range(300):
        agent.update(buf)
    after = [np.median(np.abs(p.accel(obs) - want)) for p in agent.policies(0)]
    assert all(b < 0.5 * a for a, b in zip(err, after)), (err, after)


def test_a_free_run_with_a_teacher_is_gated_against_the_idms_free_road_term():
    cfg = TrainConfig(kind="free", teacher="idm", eval_episodes=20)
    gate = make_gate(cfg)
    assert isinstance(gate, BeatsTeacher)
    idm = evaluate_free_gate(lambda v, a: teacher_acceleration("free", free_observation(v, a, cfg.reward), cfg.reward),
                             cfg.reward, free_driver_limits(cfg.reward))
    assert idm.passed and gate.teacher_score == idm.figures["score"]
