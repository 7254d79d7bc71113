"""Plumbing beside the core: command-line helpers, the output-directory rule, worker signals, matplotlib set-up.

Imports nothing else of the package (tests/test_layers.py)."""
