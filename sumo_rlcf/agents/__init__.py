"""Trainers (the only modules that import torch)."""
