"""Kinematics properties (hypothesis) and the OU leader."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sumo_rlcf.core.dynamics import ballistic_step
from sumo_rlcf.core.leader import OUParams, ou_speed_profile

speeds = st.floats(0.0, 60.0)
accels = st.floats(-9.0, 2.0)


@given(speeds, accels, st.floats(-1e4, 1e4))
@settings(max_examples=300, deadline=None)
def test_speed_never_negative_position_never_back(v, a, x):
    x1, v1, ar = ballistic_step(np.array([x]), np.array([v]), np.array([a]))
    assert v1[0] >= 0.0
    assert x1[0] >= x
    assert ar[0] >= a - 1e-9  # stopping early can only make the realized deceleration smaller


@given(speeds, accels)
@settings(max_examples=300, deadline=None)
def test_ballistic_update_when_not_stopping(v, a):
    x1, v1, ar = ballistic_step(np.zeros(1), np.array([v]), np.array([a]), 0.1)
    if v + 0.1 * a >= 0:
        assert np.isclose(v1[0], v + 0.1 * a)
        assert np.isclose(x1[0], 0.5 * (v + v1[0]) * 0.1)
        assert np.isclose(ar[0], a)
    else:
        # stops within the step after its stopping distance v^2 / (2|a|)
        assert v1[0] == 0.0
        assert np.isclose(x1[0], v * v / (-2 * a))


def test_ou_profile_statistics_and_clip():
    rng = np.random.default_rng(0)
    prof = ou_speed_profile(rng, np.full(2000, 7.5), 2000)
    assert prof.shape == (2000, 2001)
    assert prof.min() >= 0.0 and prof.max() <= 16.6
    # one-step increment std sigma*sqrt(dt) = 1.2165 (where unclipped)
    inc = np.diff(prof[:, :50], axis=1)
    interior = (prof[:, :49] > 1.0) & (prof[:, :49] < 15.0) & (prof[:, 1:50] > 0) & (prof[:, 1:50] < 16.6)
    assert abs(inc[interior].std() - 3.847 * np.sqrt(0.1)) < 0.03



def test_ou_profile_is_euler_maruyama_then_clipped():
    prof = ou_speed_profile(np.random.default_rng(1), np.array([12.0]), 300, OUParams())
    dw = np.random.default_rng(1).normal(0.0, np.sqrt(0.1), size=(1, 300))
    v = [12.0]
    for k in range(300):  # the whole unclipped path first, clipped afterwards
        v.append(v[-1] + 0.132 * (7.5 - v[-1]) * 0.1 + 3.847 * dw[0, k])
    np.testing.assert_allclose(prof[0], np.clip(v, 0.0, 16.6))


def test_ou_profile_is_seeded():
    a = ou_speed_profile(np.random.default_rng(5), np.array([3.0, 9.0]), 100)
    b = ou_speed_profile(np.random.default_rng(5), np.array([3.0, 9.0]), 100)
    np.testing.assert_array_equal(a, b)


def test_smoothed_leaders_are_lagged_paper_profiles():
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    raw = ou_speed_profile(rng_a, np.full(400, 7.5), 500, OUParams())
    mixed = ou_speed_profile(rng_b, np.full(400, 7.5), 500, OUParams(smooth_frac=0.5, smooth_s=2.0))
    same = np.all(raw == mixed, axis=1)
    assert 150 < same.sum() < 250  # about half the profiles untouched, drawn from the same noise
    lagged = mixed[~same]
    assert lagged.min() >= 0.0 and lagged.max() <= 16.6
    acc_raw = np.diff(raw[~same], axis=1) / 0.1
    acc = np.diff(lagged, axis=1) / 0.1
    assert acc.std() < 2.0 < 5.0 < acc_raw.std()  # ~1.4 m/s^2 rms against ~12 for the paper's process
    # y_{k+1} = y_k + (x_{k+1} - y_k) dt / tau, by hand on the first two steps of one profile
    x, y = raw[~same][0], lagged[0]
    assert y[0] == x[0] and np.isclose(y[1], x[0] + 0.05 * (x[1] - x[0]))
    with pytest.raises(ValueError, match="smooth_frac"):
        OUParams(smooth_frac=1.5)


@pytest.mark.parametrize("n", [1, 3, 31, 32, 40])
def test_profiles_of_few_and_many_rows_are_the_same_to_the_bit(n, monkeypatch):
    """A handful of rows runs the recurrences on Python floats, many rows column by column: the same values."""
    from sumo_rlcf.core import leader

    p = OUParams(smooth_frac=0.5)
    fast = ou_speed_profile(np.random.default_rng(n), np.linspace(0.0, 15.0, n), 300, p)
    monkeypatch.setattr(leader, "_SCALAR_ROWS", 10**9 if n >= leader._SCALAR_ROWS else 0)  # the other path
    other = ou_speed_profile(np.random.default_rng(n), np.linspace(0.0, 15.0, n), 300, p)
    np.testing.assert_array_equal(fast, other)
