"""The time-gap map of a styled model: requested time gap -> the policy's T input."""

from __future__ import annotations

import numpy as np
import pytest

from sumo_rlcf.eval.time_gap_fit import fit_time_gap_map
from sumo_rlcf.model.time_gap_map import TimeGapMap, policy_time_gap

T_IN = np.linspace(0.6, 2.5, 5)
G_AX = np.array([1.0, 5.0])
V_AX = np.array([10.0, 35.0])


def linear_table(slope: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """kept[i, j, k] = offset[i, j] + slope[i, j] * T_in[k]."""
    return offset[..., None] + slope[..., None] * T_IN


def test_policy_time_gap_inverts_a_linear_table_and_interpolates_between_nodes():
    slope = np.array([[0.5, 1.0], [1.0, 1.0]])
    offset = np.array([[0.5, 0.2], [0.0, 0.0]])
    kept = linear_table(slope, offset)
    # at a node: T_in = (T - offset) / slope
    assert policy_time_gap(1.3, 1.0, 10.0, T_IN, G_AX, V_AX, kept) == pytest.approx(1.6)
    assert policy_time_gap(1.2, 5.0, 35.0, T_IN, G_AX, V_AX, kept) == pytest.approx(1.2)
    # between nodes the curve is interpolated bilinearly, then inverted: g 3, v 10 -> kept = 0.25 + 0.75 T_in
    T = np.array([1.0, 1.6, 1.9])
    np.testing.assert_allclose(policy_time_gap(T, 3.0, 10.0, T_IN, G_AX, V_AX, kept), (T - 0.25) / 0.75)
    # arrays broadcast; out of reach: the trained range's ends
    out = policy_time_gap(np.array([0.1, 5.0]), np.array([1.0, 1.0]), 10.0, T_IN, G_AX, V_AX, kept)
    np.testing.assert_allclose(out, [0.6, 2.5])
    # requests outside the map's g_min / v_des axes take the nearest edge
    assert policy_time_gap(1.3, 0.5, 5.0, T_IN, G_AX, V_AX, kept) == pytest.approx(1.6)


def test_policy_time_gap_takes_the_first_input_of_a_plateau_and_ignores_dips():
    kept = np.zeros((2, 2, 5)) + np.array([1.0, 0.9, 1.0, 1.5, 2.0])  # a dip, then flat to 1.0, then rising
    # 0.95 and 1.0 are first reached at T_in[0]; 1.25 halfway between T_in[2] and T_in[3]
    np.testing.assert_allclose(policy_time_gap(np.array([0.95, 1.0, 1.25]), 2.0, 20.0, T_IN, G_AX, V_AX, kept),
                               [T_IN[0], T_IN[0], 0.5 * (T_IN[2] + T_IN[3])])


def test_time_gap_map_round_trips_and_rejects_bad_tables():
    kept = linear_table(np.ones((2, 2)), np.zeros((2, 2)))
    m = TimeGapMap(tuple(T_IN), tuple(G_AX), tuple(V_AX), kept.tolist(), "test")
    again = TimeGapMap.from_dict(m.to_dict())
    assert again.policy_T(1.7, 2.0, 20.0) == pytest.approx(m.policy_T(1.7, 2.0, 20.0)) == pytest.approx(1.7)
    with pytest.raises(ValueError, match="shape"):
        TimeGapMap(tuple(T_IN), tuple(G_AX), tuple(V_AX), kept[:, :, :3].tolist())
    with pytest.raises(ValueError, match="increasing"):
        TimeGapMap(tuple(T_IN[::-1]), tuple(G_AX), tuple(V_AX), kept.tolist())
    bad = kept.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        TimeGapMap(tuple(T_IN), tuple(G_AX), tuple(V_AX), bad.tolist())


@pytest.fixture(scope="module")
def styled():
    from sumo_rlcf.model.registry import load_model, shipped_models

    if "styled" not in shipped_models():
        pytest.skip("no shipped 'styled' model")
    return load_model("styled")


def test_mapped_model_feeds_the_mapped_T_and_keeps_the_requested_style(styled, tmp_path):
    raw = styled.without_time_gap_map()
    kept = linear_table(np.full((2, 2), 0.5), np.full((2, 2), 0.5))  # keeps 0.5 + 0.5 T_in: T 1.3 -> T_in 1.6
    tgm = TimeGapMap(tuple(T_IN), tuple(G_AX), tuple(V_AX), kept.tolist())
    mapped = raw.with_time_gap_map(tgm)
    rng = np.random.default_rng(3)
    v, a, vl, g = rng.uniform(5, 20, 6), rng.uniform(-1, 1, 6), rng.uniform(5, 20, 6), rng.uniform(5, 60, 6)
    np.testing.assert_allclose(mapped.acceleration(v, a, vl, g, T=1.3, g_min=2.0, v_des=20.0),
                               raw.acceleration(v, a, vl, g, T=1.6, g_min=2.0, v_des=20.0))
    # the requested style is what the model's drivers are scored with
    assert mapped.style_params(None, T=1.3).T == 1.3
    path = tmp_path / "m.safetensors"
    mapped.save(path)
    from sumo_rlcf.model.registry import load_model

    back = load_model(path)
    assert back.time_gap_map == tgm
    assert back.without_time_gap_map().time_gap_map is None and back.time_gap_map is not None


def _time_gap_errors(models: dict, style: dict, seed: int, n: int) -> dict:
    """Per model: |kept following time gap - T| behind ``n`` fresh smooth leaders (scaled to v_des), from
    g_min + T v; no collision allowed."""
    from sumo_rlcf.core.leader import smooth_leaders
    from sumo_rlcf.core.rollout import follow_speed_profile
    from sumo_rlcf.eval.metrics import following_time_gap

    dt = next(iter(models.values())).params.dt
    lv = smooth_leaders(dt, seed, n, 80.0) * style["v_des"] / 15.0
    errs = {}
    for name, m in models.items():
        tr = follow_speed_profile(m.with_style(**style), lv, lv[:, 0], style["g_min"] + style["T"] * lv[:, 0], 0.0, dt)
        tg, k = following_time_gap(tr, lv, m.style_params(None, **style))
        assert k > 0 and not tr.collided.any()
        errs[name] = abs(tg - style["T"])
    return errs


def test_fitted_map_brings_the_kept_time_gap_to_the_request_behind_fresh_leaders(styled):
    """Fit a coarse map on a few smooth leaders; behind leaders of another seed the mapped model keeps the
    requested time gaps more closely than the raw policy where the raw one is off."""
    raw = styled.without_time_gap_map()
    tgm = fit_time_gap_map(raw, {"T": 6, "g_min": 2, "v_des": 2}, n_leaders=6, duration_s=80.0, t_above=0)
    kept = np.asarray(tgm.time_gap)
    assert kept.shape == (2, 2, 6) and np.all(kept[:, :, -1] > kept[:, :, 0])  # longer T input, longer gap
    style = {"T": 1.0, "g_min": 5.0, "v_des": 10.0}  # a node of the coarse map; the raw policy keeps about 0.7 s
    errs = _time_gap_errors({"raw": raw, "mapped": raw.with_time_gap_map(tgm)}, style, 777, 6)
    assert errs["mapped"] < 0.05 < errs["raw"]


def test_map_t_inputs_reach_above_the_trained_range_where_the_policy_needs_them(styled):
    """With T-input nodes above the trained range (MAP_T_ABOVE), a driver asking for T 2.5 with g_min 5 at v_des 10
    (the policy fed 2.5 keeps about 2.0 s) is fed more than 2.5, and keeps closer to 2.5 s; the nodes within the
    range are those of the map without the extension."""
    from sumo_rlcf.model.time_gap_map import t_input_axis

    raw = styled.without_time_gap_map()
    grid = {"T": 5, "g_min": 2, "v_des": 2}
    tgm = fit_time_gap_map(raw, grid, n_leaders=4, duration_s=80.0, t_above=1)
    inside = fit_time_gap_map(raw, grid, n_leaders=4, duration_s=80.0, t_above=0)
    assert tgm.T_in == pytest.approx((0.6, 1.075, 1.55, 2.025, 2.5, 2.975)) and inside.T_in == pytest.approx(tgm.T_in[:5])
    kept = np.asarray(tgm.time_gap)
    np.testing.assert_allclose(kept[..., :5], np.asarray(inside.time_gap), rtol=1e-9, atol=1e-12)
    assert np.all(np.diff(kept, axis=-1) > 0)  # the kept time gap keeps growing above the trained range
    mapped = raw.with_time_gap_map(tgm)
    style = {"T": 2.5, "g_min": 5.0, "v_des": 10.0}
    fed = mapped.policy_inputs(mapped.style_params(None, **style)).T
    assert 2.5 < fed <= 2.975
    errs = _time_gap_errors({"raw": raw, "mapped": mapped}, style, 778, 4)
    assert errs["mapped"] < 0.1 < errs["raw"]
    for bad in (-1, 1.5):
        with pytest.raises(ValueError, match="whole number >= 0"):
            t_input_axis(styled.style, 12, bad)
        with pytest.raises(ValueError, match="below the trained range must be a whole number"):
            t_input_axis(styled.style, 12, 0, bad)
    np.testing.assert_allclose(t_input_axis(styled.style, 12, 1, 2)[[0, 1, 2, -1]], [0.6 - 3.8 / 11, 0.6 - 1.9 / 11, 0.6, 2.5 + 1.9 / 11])
    with pytest.raises(ValueError, match="must stay positive"):
        t_input_axis(styled.style, 12, 0, 4)
    # pack's default: nodes below the input range only as far down as training drew T
    from dataclasses import replace

    from sumo_rlcf.model.time_gap_map import t_below_drawn, t_floor_drawn

    plain = replace(styled.style, draw={})
    draws = ({}, {"T": [0.35, 2.5]}, {"T": [0.25, 2.5]}, {"T": [0.6 - 1.9 / 11, 2.5]})
    assert [t_below_drawn(replace(plain, draw=d), 12) for d in draws] == [0, 1, 2, 1]
    # ... and then down to the lowest T drawn, where that is not a node already
    assert [t_floor_drawn(replace(plain, draw=d), 12) for d in draws] == [None, 0.35, 0.25, None]
    np.testing.assert_allclose(t_input_axis(styled.style, 12, 0, 1, 0.35)[:3], [0.35, 0.6 - 1.9 / 11, 0.6])
    with pytest.raises(ValueError, match="must lie below the lowest node"):
        t_input_axis(styled.style, 12, 0, 1, 0.5)


def test_shipped_styled_model_carries_its_time_gap_map(styled):
    assert styled.time_gap_map is not None and "smooth_leaders" in styled.time_gap_map.leaders
    # where the policy keeps less than it is fed (g_min 5, v_des 20: 0.87 s for T 1), the map feeds it more
    fed = styled.policy_inputs(styled.style_params(None, T=1.0, g_min=5.0, v_des=20.0))
    assert 1.1 < fed.T <= styled.style.bounds("T")[1] and fed.v_des == 20.0
    # the timid end: inputs above the trained 2.5 s (MAP_T_ABOVE); the sporty end: down to the 0.35 s training drew
    np.testing.assert_allclose(styled.time_gap_map.T_in[:3], [0.35, 0.6 - 1.9 / 11, 0.6])
    assert styled.time_gap_map.T_in[-1] == pytest.approx(0.6 + 14 * 1.9 / 11)
    assert 2.5 < styled.policy_inputs(styled.style_params(None, T=2.5, g_min=5.0, v_des=10.0)).T <= 3.0
    # the sporty driver at v_des 35 is fed less than 0.6 s, where it keeps its 0.6 s
    assert 0.35 <= styled.policy_inputs(styled.style_params(None, T=0.6, g_min=1.0, v_des=35.0)).T < 0.45


def test_pack_fits_the_map_for_styled_pairs_unless_told_not_to(tmp_path, monkeypatch):
    from test_styled import styled_linear_model

    import sumo_rlcf.eval.time_gap_fit as fit_mod
    import sumo_rlcf.training.pack as pack_mod
    from sumo_rlcf.model.registry import load_model
    from sumo_rlcf.pack import main as pack_main

    monkeypatch.setattr(fit_mod, "MAP_GRID", {"T": 3, "g_min": 2, "v_des": 2})
    monkeypatch.setattr(pack_mod, "MAP_GRID", fit_mod.MAP_GRID)
    m = styled_linear_model()
    m.free.save(tmp_path / "free.safetensors")
    m.follow.save(tmp_path / "follow.safetensors")
    args = ["--free", str(tmp_path / "free.safetensors"), "--follow", str(tmp_path / "follow.safetensors"), "--name", "s"]
    pack_main([*args, "--out", str(tmp_path / "mapped.safetensors")])
    pack_main([*args, "--out", str(tmp_path / "seed1.safetensors"), "--map-seed", "1"])
    pack_main([*args, "--out", str(tmp_path / "scaled.safetensors"), "--map-leaders", "scaled"])
    pack_main([*args, "--out", str(tmp_path / "plain.safetensors"), "--no-time-gap-map", "--own-v-des"])
    pack_main([*args, "--out", str(tmp_path / "band.safetensors"), "--no-time-gap-map", "--follow-v-des", "12", "30"])
    mapped, plain = load_model(tmp_path / "mapped.safetensors"), load_model(tmp_path / "plain.safetensors")
    assert plain.time_gap_map is None and "time_gap_map" not in plain.meta
    assert plain.follow_v_des is None and "follow_v_des" not in plain.meta
    assert np.asarray(mapped.time_gap_map.time_gap).shape == (2, 2, 6) and mapped.follow_v_des == (20.0, 25.0)
    assert load_model(tmp_path / "band.safetensors").follow_v_des == (12.0, 30.0)
    assert "seed=1," in load_model(tmp_path / "seed1.safetensors").time_gap_map.leaders
    assert "seed=20261214," in mapped.time_gap_map.leaders and "keeping max <= 0.9 v_des" in mapped.time_gap_map.leaders
    scaled = load_model(tmp_path / "scaled.safetensors").time_gap_map  # the first styled model's map
    assert scaled.leaders.endswith("x v_des / 15") and scaled.time_gap != mapped.time_gap_map.time_gap
    # the gate judges the model as it drives: the map changes what the policy is fed, so the time gaps it measures
    tg = [k for k in mapped.meta["gate"]["figures"] if k.startswith("time_gap_")]
    assert tg and any(mapped.meta["gate"]["figures"][k] != plain.meta["gate"]["figures"][k] for k in tg)
    out = tmp_path / "bad.safetensors"
    assert pack_main([*args, "--out", str(out), "--own-v-des", "--follow-v-des", "20", "25"]) == 2
    assert pack_main([*args, "--out", str(out), "--follow-v-des", "5", "25"]) == 2
    assert pack_main([*args, "--out", str(out), "--map-t-above", "-1"]) == 2
    assert pack_main([*args, "--out", str(out), "--no-time-gap-map", "--map-t-above", "2"]) == 2
    assert pack_main([*args, "--out", str(out), "--no-time-gap-map", "--map-leaders", "shifted"]) == 2
    assert pack_main([*args, "--out", str(out), "--map-t-below", "9"]) == 2  # inputs below 0 s
    assert not out.exists()
    pack_main([*args, "--out", str(tmp_path / "narrow.safetensors"), "--map-t-above", "0"])
    assert load_model(tmp_path / "narrow.safetensors").time_gap_map.T_in == pytest.approx((0.6, 1.55, 2.5))
    assert mapped.time_gap_map.T_in == pytest.approx((0.6, 1.55, 2.5, 3.45, 4.4, 5.35))


def test_follow_v_des_band_feeds_the_follow_policy_only(styled):
    from dataclasses import replace

    from sumo_rlcf.model.styled import styled_accel_fn

    own = styled.with_follow_v_des(None)
    banded = own.with_follow_v_des((20.0, 25.0))
    assert banded.meta["follow_v_des"] == [20.0, 25.0] and "follow_v_des" not in own.meta
    rng = np.random.default_rng(5)
    v, a, vl, g = rng.uniform(3, 9, 5), rng.uniform(-1, 1, 5), rng.uniform(3, 9, 5), rng.uniform(5, 40, 5)
    p = own.style_params(5, T=1.5, g_min=2.0, v_des=np.array([10.0, 15.0, 22.0, 30.0, 35.0]))
    fed = replace(p, v_des=np.array([20.0, 20.0, 22.0, 25.0, 25.0]))
    want = styled_accel_fn(own.follow, own.free, p, fed)(v, a, vl, g)  # the free policy keeps each driver's v_des
    got = banded.without_time_gap_map().acceleration(v, a, vl, g, T=1.5, g_min=2.0, v_des=p.v_des)
    np.testing.assert_allclose(got, np.minimum(want, got))  # the emergency brake may only lower it
    np.testing.assert_allclose(got[np.abs(got - want) > 1e-12], [])  # and it does not act at these gaps
    for bad, msg in (((5.0, 25.0), "within the trained v_des range"), ((25.0, 20.0), "within"), ("x", "two numbers")):
        with pytest.raises(ValueError, match=msg):
            own.with_follow_v_des(bad)


def test_equilibrium_errors_show_why_the_band_is_fed(styled):
    """Behind constant-speed leaders the shipped policy keeps its equilibrium time gap better fed v_des 20-25
    than fed a v_des-10 driver's own (the reason for FOLLOW_V_DES_BAND)."""
    from sumo_rlcf.eval.time_gap_fit import FOLLOW_V_DES_BAND, equilibrium_errors

    rows = equilibrium_errors(styled, 10.0, [10.0, *FOLLOW_V_DES_BAND], duration_s=60.0)
    assert [r["v_des_input"] for r in rows] == [10.0, 20.0, 25.0] and all(r["collisions"] == 0 for r in rows)
    assert max(r["mean"] for r in rows[1:]) < 0.7 * rows[0]["mean"]
    assert styled.follow_v_des == FOLLOW_V_DES_BAND


def test_time_gap_map_cli_names_bad_input(capsys):
    from sumo_rlcf.time_gap_map import main

    assert main(["--model", "styled", "--v-des", "50"]) == 2
    assert "outside the trained range" in capsys.readouterr().err
    assert main(["--model", "default"]) == 2
    assert "not a style-conditioned model" in capsys.readouterr().err


def test_map_leaders_keep_measured_like_accelerations_and_stay_within_the_following_regime():
    """``"shifted"`` map leaders: a driver meets the smooth leaders slowed (low v_des) or shifted up by 0, 5 and 10
    m/s, never sped up by a factor (which multiplies accelerations too), never faster than 0.9 v_des (``MAP_LEADERS``,
    the shipped map); ``"scaled"`` (the first styled model's) is v_des / 15."""
    from sumo_rlcf.core.leader import smooth_leaders
    from sumo_rlcf.eval.time_gap_fit import leader_description, map_leader_rows

    base = smooth_leaders(0.1, 3, 10, 60.0)
    v_des = np.array([10.0, 15.0, 20.0, 25.0, 30.0, 35.0])
    row, scale, shift = map_leader_rows(v_des, base.max(), "shifted")
    assert np.all(np.diff(row) >= 0) and set(row) == set(range(6))
    assert [int((row == i).sum()) for i in range(6)] == [1, 1, 1, 2, 3, 3]
    assert np.all(scale <= 1.0) and np.all(base.max() * scale + shift <= 0.9 * v_des[row] + 1e-9)
    assert scale[0] == pytest.approx(9.0 / base.max()) and list(shift[row == 5]) == [0.0, 5.0, 10.0]
    accel = np.abs(np.diff(base, axis=1)).max() / 0.1
    assert np.abs(np.diff(base[None] * scale[:, None, None], axis=2)).max() / 0.1 <= accel + 1e-12
    row, scale, shift = map_leader_rows(v_des, base.max(), "scaled")
    np.testing.assert_array_equal(row, np.arange(6))
    np.testing.assert_allclose(scale, v_des / 15.0)
    np.testing.assert_array_equal(shift, 0.0)
    for got, want in zip(map_leader_rows(v_des, base.max()), map_leader_rows(v_des, base.max(), "shifted")):
        np.testing.assert_array_equal(got, want)  # the default: MAP_LEADERS
    with pytest.raises(ValueError, match="leaders must be one of"):
        leader_description("stretched")
