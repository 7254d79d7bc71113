"""Training: the vectorised environments (plain, styled, gymnasium), the configs, the TD3/DDPG trainer (the only
module that imports torch), the gates wired to checkpoints, and packing policies into a model.

Imports only ``core``, ``model``, ``eval`` and ``util`` (tests/test_layers.py)."""
