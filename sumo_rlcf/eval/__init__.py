"""Evaluation of a model: the metrics, the quality gates, the paper's section 5 experiments, the stress suite,
calibration and cross-validation, the time-gap map's measurement, the reports and their figures.

Imports only ``core``, ``model`` and ``util`` (tests/test_layers.py)."""
