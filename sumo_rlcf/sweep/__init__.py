"""Sweeps: grids of SUMO runs or trainings, on a local pool or a Ray cluster, resumable, one table of results.

``python -m sumo_rlcf.sweep SWEEP.toml`` (see :mod:`sumo_rlcf.sweep.spec` for
the file, :mod:`sumo_rlcf.sweep.engine` for the scheduling). Each cell runs
the project's own command (``python -m sumo_rlcf.run`` or
``python -m sumo_rlcf.train``) in a fresh process.
"""

from sumo_rlcf.sweep.engine import Interrupted, Result, make_pool, run_sweep
from sumo_rlcf.sweep.spec import Cell, Sweep, SweepError, check_runs, load_sweep

__all__ = ["Cell", "Interrupted", "Result", "Sweep", "SweepError", "check_runs", "load_sweep", "make_pool", "run_sweep"]
