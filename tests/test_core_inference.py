"""The chunked inference of the model API against the plain whole-batch implementation it replaced
(``eval.api_benchmark.reference_acceleration``): the same accelerations, bounded memory, BLAS threads left as found.
No timings are asserted (they depend on the machine); ``python -m sumo_rlcf.api_benchmark`` measures them."""

import threading
import tracemalloc

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

import sumo_rlcf.model.policy as policy
from sumo_rlcf import load_model
from sumo_rlcf.api_benchmark import main
from sumo_rlcf.core.observation import follow_observation, follow_observation_into
from sumo_rlcf.core.safety import emergency_brake
from sumo_rlcf.eval.api_benchmark import _reference_action, _reference_drive, random_inputs, reference_acceleration
from sumo_rlcf.model.policy import _brake_in_place, chunks, one_blas_thread

MODELS = ("default", "T1.0", "T2.0", "styled")
TOL = 1e-12
"""m/s^2: the chunked float64 inference must give today's accelerations to this (on one BLAS thread, to the bit)."""


@pytest.fixture(scope="module")
def models():
    return {name: load_model(name) for name in MODELS}


@pytest.fixture
def small_chunks(monkeypatch):
    """Chunks of 32 rows and blocks of 64, the brake screened from 16 rows: every boundary case at small n."""
    monkeypatch.setattr(policy, "CHUNK_ROWS", 32)
    monkeypatch.setattr(policy, "BLOCK_ROWS", 64)
    monkeypatch.setattr(policy, "BRAKE_SCREEN_ROWS", 16)


def _blas_threads():
    return [(i["filepath"], i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("states", ["traffic", "uniform"])
def test_accelerations_equal_the_reference(models, name, states):
    model = models[name]
    for n in (1, 2, 3, 17, 1000, 2049, 16385, 40_000):
        (v, a, vl, g), style = random_inputs(model, n, seed=n, states=states)
        assert np.isinf(g).any() or n < 10  # vehicles without a leader (gap inf, leader speed NaN) included
        for m in (model, model.policies_only()):
            got = m.acceleration(v, a, vl, g, **style)
            want = reference_acceleration(m, v, a, vl, g, **style)
            assert got.shape == (n,) and got.dtype == np.float64
            np.testing.assert_allclose(got, want, rtol=0, atol=TOL, err_msg=f"{name}, n={n}")


@pytest.mark.parametrize("name", MODELS)
def test_accelerations_equal_the_reference_across_chunk_boundaries(models, name, small_chunks):
    model = models[name]
    for n in list(range(1, 70)) + [95, 96, 97, 129, 200]:
        (v, a, vl, g), style = random_inputs(model, n, seed=1000 + n, states="uniform" if n % 2 else "traffic")
        got = model.acceleration(v, a, vl, g, **style)
        np.testing.assert_allclose(got, reference_acceleration(model, v, a, vl, g, **style), rtol=0, atol=TOL,
                                   err_msg=f"{name}, n={n}")


@pytest.mark.skipif(not any(i["user_api"] == "blas" and i["internal_api"] == "openblas" and i.get("architecture") in
                            ("Haswell", "Zen") for i in threadpool_info()),
                    reason="bit-identity established for OpenBLAS's Haswell/Zen kernels; elsewhere within TOL")
def test_one_thread_gives_the_reference_to_the_bit(models):
    # on one BLAS thread the chunks group the rows into BLAS's register blocks as one product over all rows does
    with threadpool_limits(1, user_api="blas"):
        for name in ("default", "styled"):
            for n in (1, 5, 2049, 20_001):
                (v, a, vl, g), style = random_inputs(models[name], n, seed=7 * n)
                got = models[name].acceleration(v, a, vl, g, **style)
                np.testing.assert_array_equal(got, reference_acceleration(models[name], v, a, vl, g, **style))


def test_policy_action_and_drive_equal_the_reference(models, small_chunks):
    rng = np.random.default_rng(3)
    for name in ("default", "styled"):
        for pol in (models[name].free, models[name].follow):
            for n in (1, 2, 31, 33, 100):
                obs = rng.uniform(-1, 1.5, (n, pol.weights[0][0].shape[1]))
                np.testing.assert_allclose(pol.action(obs), _reference_action(pol, obs), rtol=0, atol=TOL)
    styled = models["styled"]
    for n in (1, 40, 130):
        (v, a, vl, g), style = random_inputs(styled, n, seed=n)
        p = styled.style_params(n, **style)
        for pol, args in ((styled.free, (v, a)), (styled.follow, (v, a, vl, g))):
            want = _reference_drive(pol, *args, params=p)
            np.testing.assert_allclose(pol.drive(*args, params=p), want, rtol=0, atol=TOL)
    with pytest.raises(ValueError, match="shape"):
        styled.free.drive(np.zeros((2, 3)), np.zeros((2, 3)), params=p)


def test_brake_screen_misses_no_brake():
    """The screen of ``_brake_in_place`` against the brake on every row, near its trigger and in odd inputs
    (negative leader speeds, no leader, leader speeds NaN or inf where there is none)."""
    rng = np.random.default_rng(5)
    n = 50_000
    v = rng.uniform(1, 40, n)
    vl = rng.uniform(-5, 40, n)
    g_stop = np.maximum(v**2 / 14 - vl**2 / 18, 1e-3) + 0.5  # where the stopping term needs exactly 7 m/s^2
    g_close = np.maximum(v - vl, 0) ** 2 / 14 + 0.5  # the closing term
    g = np.where(rng.random(n) < 0.5, g_stop, g_close) * (1 + rng.normal(0, 1e-15, n))
    far = rng.random(n) < 0.1
    g[far] = np.inf
    vl[far & (rng.random(n) < 0.5)] = np.nan
    vl[far & (rng.random(n) < 0.2)] = -np.inf
    acc = rng.uniform(-9, 2, n)
    want = np.minimum(acc, emergency_brake(g, v, vl, -9.0))
    assert 0.1 < np.isfinite(emergency_brake(g, v, vl, -9.0)).mean() < 0.9  # both sides of the trigger
    with np.errstate(all="raise"):
        np.testing.assert_array_equal(_brake_in_place(acc.copy(), v, vl, g, -9.0), want)


def test_follow_observation_into_is_follow_observation(models):
    (v, a, vl, g), _ = random_inputs(models["default"], 500, seed=2, states="uniform")
    p = models["default"].params
    got = follow_observation_into(np.empty((500, 4)), v, a, vl, g, p)
    np.testing.assert_array_equal(got, follow_observation(v, a, vl, g, p))


def test_chunks_cover_the_rows_in_blocks_of_16():
    for size in (32, 2048):
        for n in (1, 2, 17, size - 1, size, size + 1, size + 2, 3 * size + 1, 5 * size + 17):
            bounds = chunks(n, size)
            assert bounds[0][0] == 0 and bounds[-1][1] == n
            assert all(e0 == s1 for (_, e0), (s1, _) in zip(bounds, bounds[1:]))
            assert all(s % 16 == 0 and 0 < e - s <= size for s, e in bounds)
            assert n == 1 or all(e - s > 1 for s, e in bounds)


@pytest.mark.parametrize("name", ["default", "styled"])
def test_peak_memory_within_four_times_the_inputs(models, name):
    model = models[name]
    n = 100_000
    (v, a, vl, g), style = random_inputs(model, n, seed=1)
    inputs = sum(x.nbytes for x in (v, a, vl, g, *style.values()))
    model.acceleration(v, a, vl, g, **style)  # anything allocated once per process (BLAS buffers) before measuring
    tracemalloc.start()
    try:
        model.acceleration(v, a, vl, g, **style)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= 4 * inputs, f"{name}: peak {peak / 1e6:.1f} MB for {inputs / 1e6:.1f} MB of inputs"


def test_blas_threads_restored_and_shared_across_python_threads(models):
    model = models["default"]
    before = _blas_threads()
    (v, a, vl, g), _ = random_inputs(model, 5000, seed=4)
    want = model.acceleration(v, a, vl, g)
    assert _blas_threads() == before
    with one_blas_thread():
        assert all(k == 1 for _, k in _blas_threads())
        with one_blas_thread():
            pass
        assert all(k == 1 for _, k in _blas_threads())  # a nested use does not lift the outer cap
    assert _blas_threads() == before
    results, errors = [], []

    def work():
        try:
            for _ in range(20):
                results.append(model.acceleration(v, a, vl, g))
        except Exception as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(results) == 80
    for r in results:
        np.testing.assert_allclose(r, want, rtol=0, atol=TOL)
    assert _blas_threads() == before


def test_api_benchmark_runs(capsys, tmp_path):
    assert main(["--sizes", "10,300", "--repeats", "1", "--json", str(tmp_path / "b.json")]) == 0
    out = capsys.readouterr().out
    assert "M decisions/s" in out and "peak memory" in out
    assert (tmp_path / "b.json").is_file()
    assert main(["--model", "no-such-model", "--sizes", "10"]) == 2
    with pytest.raises(SystemExit) as exc:
        main(["--sizes", "0"])
    assert exc.value.code == 2
