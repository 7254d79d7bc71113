"""Numpy inference, arbitration, file round trips and the errors bad input gets."""

import json

import numpy as np
import pytest

from sumo_rlcf import load_model
from sumo_rlcf.core.observation import action_to_accel, follow_observation, free_observation
from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.core.safety import EMERGENCY_MARGIN_M, emergency_brake, required_deceleration
from sumo_rlcf.model.policy import Model, Policy, load_policy
from sumo_rlcf.model.registry import shipped_models


def random_policy(kind: str, hidden: list[int], seed: int = 0) -> Policy:
    rng = np.random.default_rng(seed)
    sizes = [4 if kind == "follow" else 2, *hidden, 1]
    weights = [(rng.normal(0, 0.5, (o, i)), rng.normal(0, 0.1, o)) for i, o in zip(sizes[:-1], sizes[1:])]
    return Policy(kind, weights, {"reward_params": RewardParams().to_dict(), "seed": seed})


@pytest.fixture
def model() -> Model:
    return Model(random_policy("free", [16], 1), random_policy("follow", [32, 32], 2), name="test")


def inputs(n=7, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 20, n), rng.uniform(-3, 2, n), rng.uniform(0, 20, n), rng.uniform(1, 150, n)


def test_action_mapping():
    np.testing.assert_allclose(action_to_accel(np.array([-1.0, -0.5, 0.0, 0.2, 1.0]), RewardParams()), [-9, -4.5, 0, 1.8, 2])


def test_acceleration_is_min_of_both_policies(model):
    v, a, vl, g = inputs()
    p = model.params
    expected = np.minimum(
        model.free.accel(free_observation(v, a, p)), model.follow.accel(follow_observation(v, a, vl, g, p))
    )
    np.testing.assert_array_equal(model.policies_only().acceleration(v, a, vl, g), expected)
    braked = np.minimum(expected, emergency_brake(g, v, vl, p.a_min))
    np.testing.assert_array_equal(model.acceleration(v, a, vl, g), braked)
    out = model.acceleration(v, a, vl, g)
    assert out.shape == (7,) and (out <= 2.0).all() and (out >= -9.0).all()
    assert model.emergency_brake and not model.policies_only().emergency_brake


def test_required_deceleration_hand_values():
    # standing leader 12.5 m ahead of a follower at 15 m/s: 15^2 / (2 * 12.5) = 9
    assert required_deceleration(12.5, 15.0, 0.0, 9.0) == pytest.approx(9.0)
    # same speed 15 m/s, 24.5 m apart, leader able to brake at 9: 225 / (2 * (24.5 + 12.5)) = 3.04
    assert required_deceleration(24.5, 15.0, 15.0, 9.0) == pytest.approx(225 / 74)
    # 30 m/s, 5 m behind a leader at 20 m/s: matching speeds needs (30-20)^2/10 = 10, stopping behind where the
    # leader could stop 900 / (2 * (5 + 400/18)) = 16.5: the larger counts
    v, vl, g = 30.0, 20.0, 5.0
    assert required_deceleration(g, v, vl, 9.0) == pytest.approx(max((v - vl) ** 2 / (2 * g), v**2 / (2 * (g + vl**2 / 18))))
    # no leader, or standing still: nothing needed
    np.testing.assert_array_equal(required_deceleration(np.array([np.inf, 5.0]), np.array([20.0, 0.0]), np.array([np.nan, 0.0]), 9.0), [0, 0])


def test_emergency_brake_fires_only_at_the_trigger():
    # 7 m/s^2 needed to stop EMERGENCY_MARGIN_M short of a standing leader: full braking; 6.9: no constraint
    d = 15.0**2 / (2 * 7.0) * (1 - 1e-9)
    g = np.array([d, d * 7 / 6.9, np.inf]) + EMERGENCY_MARGIN_M
    out = emergency_brake(g, np.full(3, 15.0), np.array([0.0, 0.0, np.nan]), -9.0)
    np.testing.assert_array_equal(out, [-9.0, np.inf, np.inf])
    # creeping at 0.5 m/s 0.515 m behind a standing leader: stopping 0.5 m short takes 0.5^2 / (2 * 0.015)
    # = 8.3 m/s^2, the brake fires; without the margin it would need 0.24 m/s^2 and stay silent to the last step
    assert emergency_brake(0.515, 0.5, 0.0, -9.0) == -9.0
    assert emergency_brake(0.515, 0.5, 0.0, -9.0, margin_m=0.0) == np.inf


def test_manual_forward_pass_matches(model):
    v, a, vl, g = inputs(1)
    x = follow_observation(v, a, vl, g, model.params)[0]
    for w, b in model.follow.weights[:-1]:
        x = np.maximum(w @ x + b, 0)
    w, b = model.follow.weights[-1]
    u = np.tanh(w @ x + b)[0]
    assert model.follow.accel(follow_observation(v, a, vl, g, model.params))[0] == pytest.approx(min(9 * u, 2))


def test_no_leader_observes_g_max(model):
    v, a, vl, g = inputs(3)
    obs = follow_observation(v, a, np.full(3, np.nan), np.full(3, np.inf), model.params)
    np.testing.assert_allclose(obs[:, 3], 1.0)
    np.testing.assert_allclose(obs[:, 2], 0.0)
    far = model.acceleration(v, a, v, np.full(3, 500.0))
    np.testing.assert_allclose(model.acceleration(v, a, np.full(3, np.nan), np.full(3, np.inf)), far)


def test_model_round_trip_identical_actions(model, tmp_path):
    path = tmp_path / "m.safetensors"
    model.save(path)
    again = load_model(path)
    v, a, vl, g = inputs(50, seed=3)
    np.testing.assert_allclose(again.acceleration(v, a, vl, g), model.acceleration(v, a, vl, g), rtol=0, atol=1e-5)
    assert again.free.hidden == [16] and again.follow.hidden == [32, 32]
    assert again.params == model.params


def test_policy_round_trip(tmp_path):
    pol = random_policy("follow", [32, 32])
    pol.save(tmp_path / "p.safetensors")
    again = load_policy(tmp_path / "p.safetensors")
    obs = np.random.default_rng(0).uniform(0, 1, (20, 4))
    np.testing.assert_allclose(again.accel(obs), pol.accel(obs), atol=1e-5)
    assert again.meta["seed"] == 0


def test_bad_inputs_raise_value_errors(model):
    v, a, vl, g = inputs(4)
    with pytest.raises(ValueError, match="same shape"):
        model.acceleration(v, a[:3], vl, g)
    with pytest.raises(ValueError, match="1-d"):
        model.acceleration(v[None], a[None], vl[None], g[None])
    bad = v.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match=r"speed contains NaN or inf at index \[2\]"):
        model.acceleration(bad, a, vl, g)
    with pytest.raises(ValueError, match="leader_speed"):
        model.acceleration(v, a, np.full(4, np.nan), g)
    with pytest.raises(ValueError, match="non-negative"):
        model.acceleration(-v - 1, a, vl, g)


def test_negative_leader_speed_and_complex_input_are_refused_naming_the_index(model):
    """A negative leader speed is refused like a negative ego speed (where there is a leader), and complex input is
    refused instead of losing its imaginary part in the float conversion."""
    v, a, vl, g = inputs(4)
    slow = vl.copy()
    slow[3] = -0.5
    with pytest.raises(ValueError, match=r"leader_speed must be non-negative, got \[-0.5\] at index \[3\]"):
        model.acceleration(v, a, slow, g)
    no_leader = g.copy()
    no_leader[3] = np.inf
    model.acceleration(v, a, slow, no_leader)  # no leader: its speed is not used
    with pytest.raises(ValueError, match=r"speed must be non-negative, got \[-1.0\] at index \[1\]"):
        model.acceleration(np.array([v[0], -1.0, v[2], v[3]]), a, vl, g)
    with pytest.raises(ValueError, match=r"gap must be real, got complex values at index \[2\]"):
        model.acceleration(v, a, vl, g + np.array([0, 0, 1j, 0]))
    with pytest.raises(ValueError, match="accel must be real"):
        model.acceleration(v, a.astype(complex), vl, g)


def test_unknown_name_lists_shipped_models():
    with pytest.raises(ValueError, match="unknown policy 'nope'") as exc:
        load_model("nope")
    for name in shipped_models():
        assert name in str(exc.value)


def test_corrupt_and_mismatched_files(tmp_path, model):
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a safetensors file at all")
    with pytest.raises(ValueError, match="not a readable safetensors"):
        load_model(junk)
    with pytest.raises(ValueError, match="does not exist"):
        load_model(tmp_path / "missing.safetensors")
    # a single policy is not a model
    model.follow.save(tmp_path / "p.safetensors")
    with pytest.raises(ValueError, match="single follow policy"):
        load_model(tmp_path / "p.safetensors")
    # weights that do not fit the architecture
    from safetensors.numpy import save_file

    tensors = model.free.tensors("free.") | model.follow.tensors("follow.")
    tensors["follow.layers.1.weight"] = np.zeros((32, 7), dtype=np.float32)
    meta = {"format": "sumo_rlcf.model/1", "free": model.free.meta, "follow": model.follow.meta}
    save_file(tensors, str(tmp_path / "bad.safetensors"), metadata={"sumo_rlcf": json.dumps(meta)})
    with pytest.raises(ValueError, match="do not chain"):
        load_model(tmp_path / "bad.safetensors")


def test_mismatched_pair_is_refused():
    other = random_policy("follow", [32, 32])
    other.params = RewardParams(v_des=20.0)
    with pytest.raises(ValueError, match="disagree on v_des"):
        Model(random_policy("free", [16]), other)


def test_arbitrate_is_the_smaller_acceleration_and_with_g_max_the_free_policy_alone_beyond_it():
    from sumo_rlcf.model.policy import arbitrate

    a_free, a_follow = np.array([1.0, -2.0, 0.5, 0.3]), np.array([0.5, -1.0, 2.0, -3.0])
    gap = np.array([10.0, 10.0, 200.0, np.inf])
    assert arbitrate(a_free, a_follow).tolist() == [0.5, -2.0, 0.5, -3.0]
    assert arbitrate(a_free, a_follow, gap, 200.0).tolist() == [0.5, -2.0, 0.5, 0.3]
    out = np.empty(4)
    assert arbitrate(a_free, a_follow, out=out) is out


def test_the_observed_gap_is_capped_at_g_max_and_no_leader_observes_g_max_in_every_observation():
    from sumo_rlcf.core.observation import StyleRanges, follow_observation_into, observed_gap

    p = RewardParams()
    gap = np.array([5.0, 199.0, 200.0, 350.0, np.inf])
    assert observed_gap(gap, p.g_max).tolist() == [5.0, 199.0, 200.0, 200.0, 200.0]
    assert observed_gap(np.array([np.nan]), p.g_max).tolist() == [200.0]
    v, a, vl = np.full(5, 10.0), np.zeros(5), np.full(5, 8.0)
    obs = follow_observation(v, a, vl, gap, p)
    assert np.array_equal(obs, follow_observation_into(np.empty((5, 4)), v, a, vl, gap, p))
    assert obs[:, 3].tolist() == (observed_gap(gap, p.g_max) / p.g_max).tolist()
    style = StyleRanges(T=[0.6, 2.5], derived=["gap_err"])
    g_opt = (p.g_min + v * p.T) / p.g_max
    assert np.allclose(style.inputs(p, v, gap)[:, 1], np.clip(observed_gap(gap, p.g_max) / p.g_max / g_opt - 1, -1, 3))
