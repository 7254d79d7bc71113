"""The trained models at inference: numpy policies, their safetensors files, the arbitration of the free and
car-following policies, the style-conditioned model and its time-gap map, the shipped models.

Imports only ``sumo_rlcf.core`` (tests/test_layers.py); numpy, safetensors and threadpoolctl, never torch."""
