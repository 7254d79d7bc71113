"""sumo_rlcf: the deep-RL car-following model of Hart, Okhrin & Treiber, as a SUMO plugin.

Inference is pure numpy (``load_model``); torch is needed only for training. The subpackages are layers, each
importing only those below it: ``core`` (with ``util`` beside it) <- ``model`` <- ``eval`` <- ``training`` <-
``sumo`` <- ``sweep`` <- the commands (``python -m sumo_rlcf.run``, ``.train``, ...; tests/test_layers.py).
"""

__version__ = "0.1.0"

from sumo_rlcf.model.policy import Model  # noqa: E402
from sumo_rlcf.model.registry import load_model, shipped_models  # noqa: E402

__all__ = ["Model", "load_model", "shipped_models", "__version__"]
