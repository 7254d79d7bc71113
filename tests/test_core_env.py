"""Environment shapes, masked resets, seeding, termination; the gymnasium API."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from sumo_rlcf.core.episodes import EnvConfig
from sumo_rlcf.training.env import FollowEnv, FreeEnv
from sumo_rlcf.training.gym_env import FollowGymEnv, FreeGymEnv


@pytest.mark.parametrize("cls,dim", [(FollowEnv, 4), (FreeEnv, 2)])
def test_shapes(cls, dim):
    env = cls(5, seed=0)
    obs = env.reset()
    assert obs.shape == (5, dim)
    obs, rew, term, trunc = env.step(np.zeros(5))
    assert obs.shape == (5, dim) and rew.shape == term.shape == trunc.shape == (5,)


def test_follow_reset_distribution():
    env = FollowEnv(2000, seed=1)
    assert np.allclose(env.gap, 120.0)
    assert 0 <= env.v.min() and env.v.max() <= 15.0 and abs(env.v.mean() - 7.5) < 0.5
    assert env.leader_v.min() >= 0 and env.leader_v.max() <= 16.6
    assert abs(env.leader_speed.mean() - 7.5) < 0.5


def test_masked_reset_only_touches_masked_envs():
    env = FollowEnv(4, seed=2)
    env.reset()
    for _ in range(10):
        env.step(np.full(4, 0.1))
    before = (env.v.copy(), env.gap.copy(), env.t.copy())
    mask = np.array([True, False, True, False])
    env.reset(mask)
    assert (env.t[mask] == 0).all() and np.allclose(env.gap[mask], 120.0)
    np.testing.assert_array_equal(env.v[~mask], before[0][~mask])
    np.testing.assert_array_equal(env.gap[~mask], before[1][~mask])
    np.testing.assert_array_equal(env.t[~mask], before[2][~mask])


def test_seeding_reproduces_episodes():
    runs = []
    for _ in range(2):
        env = FollowEnv(3, seed=42)
        obs = [env.reset()]
        for _ in range(50):
            obs.append(env.step(np.full(3, 0.05))[0])
        runs.append(np.array(obs))
    np.testing.assert_array_equal(runs[0], runs[1])
    other = FollowEnv(3, seed=43).reset()
    assert not np.allclose(other, runs[0][0])


def test_collision_terminates_with_penalty_and_truncation_at_500():
    env = FollowEnv(2, config=EnvConfig(collision_penalty=-50.0), seed=3)
    env.leader_v[:] = 0.0
    env.leader_x[:] = 1.0  # 1 m ahead, standing; 15 m/s covers 1.5 m in the step
    env.v[:] = 15.0
    _, rew, term, trunc = env.step(np.array([0.2, 0.2]))
    assert term.all() and (rew == -50.0).all() and not trunc.any()
    free = FreeEnv(3, seed=0)
    for k in range(500):
        _, _, term, trunc = free.step(np.zeros(3))
        assert not term.any()
        assert trunc.all() == (k == 499)


def test_observation_matches_equations():
    env = FollowEnv(1, seed=4)
    env.v[:] = 10.0
    env.a[:] = -1.0
    obs = env.observe()[0]
    g, vl = env.gap[0], env.leader_speed[0]
    np.testing.assert_allclose(obs, [10 / 15, (-1 + 9) / 11, (vl - 10) / 15, min(g, 200) / 200])


def test_gymnasium_checker_passes():
    check_env(FollowGymEnv(), skip_render_check=True)
    check_env(FreeGymEnv(), skip_render_check=True)


def test_gymnasium_vector_env_autoresets():
    vec = gym.make_vec("sumo_rlcf/Follow-v0", num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (3, 4)
    ends = 0
    for _ in range(1100):
        obs, rew, term, trunc, _ = vec.step(np.zeros((3, 1), dtype=np.float32))
        ends += int((term | trunc).sum())
    assert ends >= 6  # two 500-step episodes per env at least
    assert obs.shape == (3, 4) and np.isfinite(obs).all()


def test_rest_starts_put_the_follower_at_rest_behind_a_leader_that_stands_then_drives():
    from sumo_rlcf.training.env import standing_first

    prof = np.array([[0.0, 1.0, 2.0, 3.0], [0.0, 5.0, 6.0, 7.0]])
    np.testing.assert_array_equal(standing_first(prof, np.array([0, 2])), [[0, 1, 2, 3], [0, 0, 0, 5]])
    env = FollowEnv(2000, config=EnvConfig(init_gap_m=5.0, init_gap_max_m=250.0, rest_start_frac=0.3), seed=1)
    rest = env.v == 0.0
    assert 0.25 < rest.mean() < 0.35
    assert np.all(env.leader_v[rest, 0] == 0.0)
    # each standing leader holds for a while, then drives: some still stand at the end, most have left
    stood = (env.leader_v[rest] == 0.0).sum(axis=1)
    assert stood.min() >= 1 and (stood > 250).mean() > 0.3 and (env.leader_v[rest, -1] > 0).mean() > 0.5
    # without the option the episodes are the paper's, draw for draw
    plain, same = FollowEnv(50, seed=3), FollowEnv(50, config=EnvConfig(rest_start_frac=0.0), seed=3)
    np.testing.assert_array_equal(plain.leader_v, same.leader_v)
