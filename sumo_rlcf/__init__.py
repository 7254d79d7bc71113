"""sumo_rlcf: the deep-RL car-following model of Hart, Okhrin & Treiber, as a SUMO plugin.

Inference is pure numpy (``load_model``); torch is needed only for training.
"""

__version__ = "0.1.0"

from sumo_rlcf.policy import Model, load_model, shipped_models  # noqa: E402

__all__ = ["Model", "load_model", "shipped_models", "__version__"]
