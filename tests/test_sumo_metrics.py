"""Streaming statistics and flows (pure numpy), and TTC."""

from __future__ import annotations

import numpy as np
import pytest

from sumo_rlcf.core.safety import time_to_collision
from sumo_rlcf.sumo.metrics import FLOW_BIN_S, LoopCounter, VehicleStats


def test_ttc():
    ttc = time_to_collision(
        np.array([10.0, 10.0, np.inf, -1.0, 6.0]), np.array([5, 5, 5, 5, 8.0]), np.array([3, 6, 0, 5, 5.0])
    )
    np.testing.assert_allclose(ttc, [5.0, np.inf, np.inf, 0.0, 2.0])


def test_vehicle_stats_match_numpy():
    rng = np.random.default_rng(0)
    st = VehicleStats(0.1, capacity=1)
    slots = np.array([st.new_slot(), st.new_slot(), st.new_slot()])  # grows past its capacity
    a = rng.normal(size=(50, 3))
    v = rng.uniform(0, 10, size=(50, 3))
    g = rng.uniform(1, 50, size=(50, 3))
    for k in range(50):
        st.update(slots, v[k], a[k], g[k], g[k] / 2)
    for i in range(3):
        s = st.summary(int(slots[i]))
        assert s["steps"] == 50
        assert s["accel_std"] == pytest.approx(a[:, i].std())
        assert s["peak_jerk"] == pytest.approx(np.abs(np.diff(a[:, i])).max() / 0.1)
        assert s["mean_speed"] == pytest.approx(v[:, i].mean())
        assert s["min_gap"] == pytest.approx(g[:, i].min()) and s["min_ttc"] == pytest.approx(g[:, i].min() / 2)


def test_mean_following_time_gap_counts_only_the_following_regime_of_named_drivers():
    st = VehicleStats(0.1)
    a, b, c = st.new_slot(), st.new_slot(), st.new_slot()
    st.set_driver(a, 2.0, 20.0)
    st.set_driver(b, 1.0, 10.0)  # c: no driver named, no time gap
    slots = np.array([a, b, c])
    z = np.zeros(3)
    st.update(slots, np.array([10.0, 8.0, 10.0]), z, np.array([12.0, 9.0, 12.0]), z, np.array([9.0, 8.0, 9.0]))
    # a at 4 m/s (not above 5), b behind a leader at 9.5 m/s (not below 0.9 v_des): neither counts
    st.update(slots, np.array([4.0, 8.0, 10.0]), z, np.array([6.0, 9.0, 12.0]), z, np.array([4.0, 9.5, 9.0]))
    # a without a leader does not count either
    st.update(slots, np.array([10.0, 6.0, 10.0]), z, np.array([np.inf, 7.0, 12.0]), z, np.array([np.nan, 5.0, 9.0]))
    sa, sb, sc = (st.summary(s) for s in (a, b, c))
    assert sa["mean_time_gap"] == pytest.approx(1.0) and sa["time_gap_steps"] == 1  # (12 - 2) / 10
    assert sb["mean_time_gap"] == pytest.approx((1.0 + 1.0) / 2) and sb["time_gap_steps"] == 2  # (9 - 1) / 8, (7 - 1) / 6
    assert sc["mean_time_gap"] is None and sc["time_gap_steps"] == 0
    st.update(slots, np.ones(3), z, np.ones(3), z)  # without leader speeds: no time gap step
    assert st.summary(b)["time_gap_steps"] == 2


def test_no_jerk_across_a_teleport():
    st = VehicleStats(0.1)
    s = st.new_slot()
    st.update(np.array([s]), np.ones(1), np.zeros(1), np.full(1, np.inf), np.full(1, np.inf))
    st.break_jerk(s)
    st.update(np.array([s]), np.ones(1), np.full(1, 5.0), np.full(1, np.inf), np.full(1, np.inf))
    summary = st.summary(s)
    assert summary["peak_jerk"] == 0.0
    assert summary["min_gap"] is None and summary["min_ttc"] is None  # never had a leader


def test_loop_counts_each_vehicle_once_and_flows():
    c = LoopCounter(0.0)
    t, dt = 0.0, 0.1
    n_veh = 0
    # one vehicle every 2 s for 20 minutes, each on the loop for 3 steps: 1800 veh/h
    for k in range(12000):
        t = (k + 1) * dt
        on = ()
        phase = k % 20
        if phase < 3:
            on = (f"v{k // 20}",)
            n_veh += phase == 0
        c.update(t, on)
    s = c.summary(t)
    assert s["count"] == n_veh == 600
    assert s["flow_vph"] == pytest.approx(1800.0)
    assert len(s["flow_series_vph"]) == 1200 / FLOW_BIN_S
    assert s["max_flow_5min_vph"] == pytest.approx(1800.0)
    assert s["sustained_flow_vph"] == pytest.approx(1800.0)


def test_sustained_flow_is_after_the_flow_reaches_its_plateau():
    c = LoopCounter(0.0)
    c.bins = [10] * 10 + [30] * 10 + [28] * 10  # veh per minute
    s = c.summary(1800.0)
    assert s["max_flow_5min_vph"] == pytest.approx(30 * 60)
    assert 28 * 60 < s["sustained_flow_vph"] < 30 * 60
    assert LoopCounter(0.0).summary(120.0)["sustained_flow_vph"] is None  # shorter than 5 minutes
