"""Each reward formula against hand-computed values."""

import math

import numpy as np
import pytest

from sumo_rlcf.core.reward import (
    RewardParams,
    follow_reward,
    free_reward,
    gap_shape,
    kinematic_deceleration,
    r_gap,
    r_jerk,
    r_safe,
    r_speed,
)

P = RewardParams()


def test_table3_defaults():
    assert (P.b_comf, P.j_comf, P.v_des, P.T, P.g_min, P.T_lim, P.w_gap, P.w_jerk, P.g_max, P.a_min, P.a_max) == (
        2.0, 2.0, 15.0, 1.5, 2.0, 15.0, 0.5, 0.004, 200.0, -9.0, 2.0,
    )


def test_r_speed():
    np.testing.assert_allclose(r_speed(np.array([0.0, 7.5, 15.0, 15.01, 30.0])), [0.0, 0.5, 1.0, 0.0, 0.0])


def test_r_jerk():
    # (1 - 0) / 0.1 = 10 m/s^3, / j_comf 2 = 5, squared 25
    np.testing.assert_allclose(r_jerk(np.array([1.0, -2.0]), np.array([0.0, -2.0])), [-25.0, 0.0])


def test_kinematic_deceleration_and_r_safe():
    b = kinematic_deceleration(np.array([10.0, 10.0, 10.0]), np.array([10.0, 5.0, 20.0]), np.array([5.0, 10.0, 10.0]))
    np.testing.assert_allclose(b, [2.5, 0.0, 10.0])
    rs = r_safe(np.array([10.0, 10.0, 12.5]), np.array([10.0, 20.0, 10.0]), np.array([5.0, 10.0, 5.0]))
    # b_kin 2.5 -> -tanh(0.5/9); b_kin 10 -> -tanh(8/9); b_kin 2.0 = b_comf -> 0
    np.testing.assert_allclose(rs, [-math.tanh(0.5 / 9), -math.tanh(8 / 9), 0.0])
    assert r_safe(np.array([0.0]), np.array([5.0]), np.array([0.0]))[0] == pytest.approx(-1.0)


def test_g_star_is_the_smaller_tangent_root():
    g_opt, g_var, g_lim, g_star = gap_shape(np.array([10.0]))
    assert (g_opt[0], g_var[0], g_lim[0]) == (17.0, 8.5, 154.0)
    # hand: g^2 - 171 g + (17*154 + 72.25) = 0 -> g = (171 - sqrt(137^2 - 4*72.25)) / 2
    assert g_star[0] == pytest.approx((171.0 - math.sqrt(18480.0)) / 2.0, rel=1e-12)
    assert (g_star[0] - 17.0) * (154.0 - g_star[0]) == pytest.approx(72.25)
    # at standstill: g_opt 2, g_var 1, g_lim 4 -> double root 3
    assert gap_shape(np.array([0.0]))[3][0] == pytest.approx(3.0)


def test_r_gap_branches_by_hand():
    v = np.full(5, 10.0)
    g = np.array([17.0, 8.5, 100.0, 154.0, 300.0])
    gs = (171.0 - math.sqrt(18480.0)) / 2.0
    gauss_star = math.exp(-0.5 * ((gs - 17.0) / 8.5) ** 2)
    expected = [1.0, math.exp(-0.5), gauss_star * (154.0 - 100.0) / (154.0 - gs), 0.0, 0.0]
    np.testing.assert_allclose(r_gap(g, v), expected, rtol=1e-12, atol=1e-15)
    # standstill: Gaussian N(2, 1) up to 3, then the line to (4, 0)
    np.testing.assert_allclose(
        r_gap(np.array([1.0, 2.0, 3.0, 3.5, 4.0]), np.zeros(5)),
        [math.exp(-0.5), 1.0, math.exp(-0.5), 0.5 * math.exp(-0.5), 0.0],
        rtol=1e-12,
    )


def test_gap_tolerance_sets_the_gaussian_width():
    # the paper's width is 0.5 g_opt; gap_sd_frac 0.25 halves it: one sd is then 4.25 m at g_opt 17 m (the Gaussian
    # branch lies below g_star, just above g_opt; above it the tangent line to (g_lim, 0), as gentle as before)
    p = RewardParams(gap_sd_frac=0.25)
    np.testing.assert_allclose(r_gap(np.array([17.0, 12.75, 8.5]), np.full(3, 10.0), p), [1.0, math.exp(-0.5), math.exp(-2.0)])
    gs = gap_shape(np.array([10.0]), p)[3][0]
    assert 17.0 < gs < 17.2
    assert r_gap(np.array([12.75]), np.array([10.0]))[0] > r_gap(np.array([12.75]), np.array([10.0]), p)[0]
    with pytest.raises(ValueError, match="gap_sd_frac"):
        RewardParams(gap_sd_frac=0.0)


@pytest.mark.parametrize("v", [0.5, 5.0, 10.0, 15.0, 30.0])
def test_r_gap_is_continuous_and_differentiable_at_g_star(v):
    gs = gap_shape(np.array([v]))[3][0]
    h = 1e-6 * max(gs, 1.0)
    left = r_gap(np.array([gs - 2 * h, gs - h]), np.full(2, v))
    right = r_gap(np.array([gs + h, gs + 2 * h]), np.full(2, v))
    slope_l = (left[1] - left[0]) / h
    slope_r = (right[1] - right[0]) / h
    assert abs(right[0] - left[1]) < 5 * h * max(abs(slope_l), 1e-3)
    assert slope_l == pytest.approx(slope_r, rel=1e-3, abs=1e-9)


def test_free_and_follow_reward_combine_terms():
    assert free_reward(np.array([7.5]), np.array([1.0]), np.array([0.0]))[0] == pytest.approx(0.5 - 0.004 * 25)
    g, v, vl, a, pa = (np.array([x]) for x in (10.0, 10.0, 5.0, 1.0, 0.0))
    expected = -math.tanh(0.5 / 9) + 0.5 * r_gap(g, v)[0] - 0.004 * 25
    assert follow_reward(g, v, vl, a, pa)[0] == pytest.approx(expected)


def test_invalid_params_are_named():
    with pytest.raises(ValueError, match="T_lim"):
        RewardParams(T=10.0)
    with pytest.raises(ValueError, match="v_des"):
        RewardParams(v_des=0.0)
    with pytest.raises(ValueError, match="unknown reward parameters"):
        RewardParams.from_dict({"tau": 1.0})
