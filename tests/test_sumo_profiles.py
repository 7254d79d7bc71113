"""``rlcf.speed_profile`` values: CSV files and OU specs (pure, no SUMO)."""

from __future__ import annotations

import numpy as np
import pytest

from sumo_rlcf.core.leader import OUParams, ou_speed_profile
from sumo_rlcf.sumo.profiles import CsvProfile, OUProfile, ProfileError, parse_profile, write_profile_csv


def test_time_speed_csv_is_interpolated_to_steps(tmp_path):
    (tmp_path / "p.csv").write_text("time,speed\n0,0\n1,2\n3,2\n")
    prof = parse_profile("p.csv", tmp_path)
    assert isinstance(prof, CsvProfile)
    v = prof.speeds(0.0, 0, "x", 100.0)
    assert v.size == 31
    np.testing.assert_allclose(v[:11], np.linspace(0, 2, 11))
    assert v[-1] == 2.0


def test_canonical_csv_uses_speed_0_and_starts_at_its_first_row(tmp_path):
    (tmp_path / "c.csv").write_text("time,speed_0,speed_1,gap_1\n5.0,3,1,10\n5.1,4,1,10\n5.2,5,1,10\n")
    v = parse_profile(str(tmp_path / "c.csv"), tmp_path / "elsewhere").speeds(0.0, 0, "x", 1.0)
    np.testing.assert_allclose(v, [3, 4, 5])


def test_write_then_read_round_trip(tmp_path):
    v = np.abs(np.sin(np.arange(50) / 7.0)) * 10
    write_profile_csv(tmp_path / "w.csv", v)
    np.testing.assert_allclose(parse_profile("w.csv", tmp_path).speeds(0, 0, "", 1), v, atol=1e-6)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("time,speed\n", "at least one row"),
        ("t,v\n0,1\n", "needs 'time' and 'speed'"),
        ("time,speed\n0,1\n0,2\n", "strictly increasing"),
        ("time,speed\n0,1\n0.1,-2\n", "negative"),
        ("time,speed\n0,1\n0.1,fast\n", "line 3 is not numeric"),
        ("time,speed\n0,1\n0.1,nan\n", "NaN"),
    ],
)
def test_bad_csv_says_what_is_wrong(tmp_path, text, message):
    (tmp_path / "b.csv").write_text(text)
    with pytest.raises(ProfileError, match=message):
        parse_profile("b.csv", tmp_path)


def test_missing_csv(tmp_path):
    with pytest.raises(ProfileError, match="does not exist"):
        parse_profile("none.csv", tmp_path)


def test_ou_spec_with_seed_is_the_core_generator(tmp_path):
    prof = parse_profile("ou:seed=3,duration=20,sigma=2.5", tmp_path)
    assert isinstance(prof, OUProfile)
    v = prof.speeds(6.0, 99, "veh", 1000.0)
    ref = ou_speed_profile(np.random.default_rng(3), np.array([6.0]), 200, OUParams(sigma=2.5))[0]
    np.testing.assert_array_equal(v, ref)
    assert v[0] == 6.0


def test_ou_default_seed_depends_on_run_seed_and_vehicle(tmp_path):
    prof = parse_profile("ou", tmp_path)
    a = prof.speeds(5.0, 1, "a", 10.0)
    assert a.size == 101  # until the simulation's end
    np.testing.assert_array_equal(a, prof.speeds(5.0, 1, "a", 10.0))
    assert not np.array_equal(a, prof.speeds(5.0, 1, "b", 10.0))
    assert not np.array_equal(a, prof.speeds(5.0, 2, "a", 10.0))
    assert parse_profile("ou:v0=9", tmp_path).speeds(5.0, 1, "a", 1.0)[0] == 9.0


@pytest.mark.parametrize(
    ("value", "message"),
    [("ou:speed=3", "unknown key 'speed'"), ("ou:seed", "expected KEY=VALUE"), ("ou:duration=-1", "positive"),
     ("ou:v_max=-1", "v_max"), ("ou:seed=1.5", "not a number"), ("", "empty")],
)
def test_bad_ou_specs(tmp_path, value, message):
    with pytest.raises(ProfileError, match=message):
        parse_profile(value, tmp_path)
