"""The benchmark runs end to end (slow): RL-driven vehicles cost a bounded multiple of SUMO's IDM alone."""

from __future__ import annotations

import pytest
from sumo_helpers import save_linear_model

from sumo_rlcf.sumo.benchmark import benchmark


@pytest.mark.slow
def test_benchmark_small(tmp_path):
    res = benchmark(n=300, end_s=20.0, policy=str(save_linear_model(tmp_path / "m.safetensors")))
    for run in ("idm", "idm_observed", "rl", "calls"):
        assert res[run]["vehicles"] == 300 and res[run]["steps"] == 200
    assert res["rl"]["collisions"] == 0
    # the target is 2 (README); a loose bound here so that a busy CI machine does not fail it, while a
    # regression such as multi-threaded BLAS in the workers (8x) still does
    assert res["ratio_rl_to_idm"] < 4.0
