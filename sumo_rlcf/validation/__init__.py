"""Validation of a car-following model against the paper's section 5.

``experiments`` runs the scenarios (pure functions of an acceleration function
and leader arrays), ``figures`` draws them, ``report`` writes Markdown and a
self-contained HTML page. The commands are ``python -m sumo_rlcf.validate``,
``python -m sumo_rlcf.crossval`` and ``python -m sumo_rlcf.stress``.
"""
