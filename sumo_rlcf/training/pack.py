"""Packing a free and a car-following policy into a model file, with the gate's verdict in its metadata (the
``pack`` command's library)."""

from __future__ import annotations

import json
import struct
from pathlib import Path

from sumo_rlcf.eval.gate import GateResult
from sumo_rlcf.eval.time_gap_fit import (
    FOLLOW_V_DES_BAND,
    MAP_GRID,
    MAP_LEADERS,
    MAP_SEED,
    MAP_T_ABOVE,
    fit_time_gap_map,
)
from sumo_rlcf.model.policy import META_KEY, MODEL_FORMAT, Model, load_policy
from sumo_rlcf.model.registry import load_free_policy
from sumo_rlcf.model.styled import StyledModel
from sumo_rlcf.model.time_gap_map import t_below_drawn, t_floor_drawn
from sumo_rlcf.training.gates import model_gate, reselect


def is_packed_model(path: Path) -> bool:
    """Is ``path`` a model file pack wrote: a sumo_rlcf model (``model.policy.MODEL_FORMAT``) whose metadata holds the
    gate's verdict? Read from the safetensors header alone."""

    try:
        with open(path, "rb") as f:
            (n,) = struct.unpack("<Q", f.read(8))
            if n > 100_000_000:
                return False
            header = json.loads(f.read(n))
        meta = json.loads(header["__metadata__"][META_KEY])
    except (OSError, ValueError, KeyError, TypeError, struct.error):
        return False
    return isinstance(meta, dict) and meta.get("format") == MODEL_FORMAT and "gate" in meta


def pack(free_path: str | Path, follow_path: str | Path, name: str, out: str | Path, time_gap_map: bool = True,
         follow_v_des: tuple[float, float] | None | str = "default", map_seed: int | None = None,
         map_t_above: int | None = None, map_t_below: int | None = None, map_leaders: str | None = None) -> tuple[Model, GateResult]:
    """Combine a free and a follow policy into a model file, with the gate's verdict in its metadata.

    ``follow_path`` may be a training run directory: its best checkpoint under
    this free policy is chosen (:func:`reselect`). A styled pair whose follow policy takes v_des feeds it
    v_des clipped into ``follow_v_des`` (``"default"``: ``eval.time_gap_fit.FOLLOW_V_DES_BAND``; None: each driver's
    own), and one that takes T gets its time-gap map fitted (``sumo_rlcf.eval.time_gap_fit``, behind smooth leaders of
    ``map_seed``, default ``MAP_SEED``, with ``map_t_above`` T-input nodes above the trained range, default
    ``MAP_T_ABOVE``, and ``map_t_below`` below it, default as far down as training drew T: the ``t_below_drawn``
    nodes and the lowest T drawn, ``t_floor_drawn``;
    ``map_leaders``: ``MAP_LEADERS`` by default) unless
    ``time_gap_map`` is False.
    """
    free = load_free_policy(free_path)
    if Path(follow_path).is_dir():
        follow, _, _ = reselect(follow_path, free)
    else:
        follow = load_policy(follow_path)
    if follow.kind != "follow":
        raise ValueError(f"{follow_path} holds a {follow.kind} policy, not a car-following one")
    if follow.style:
        model = StyledModel(free, follow, name=name)
        if follow_v_des == "default":
            follow_v_des = FOLLOW_V_DES_BAND if "v_des" in follow.style.input_names else None
        model = model.with_follow_v_des(follow_v_des)
        if time_gap_map and "T" in follow.style.input_names:
            above = MAP_T_ABOVE if map_t_above is None else map_t_above
            if map_t_below is None:  # as far down as training drew T
                below, floor = t_below_drawn(follow.style, MAP_GRID["T"]), t_floor_drawn(follow.style, MAP_GRID["T"])
            else:
                below, floor = map_t_below, None
            model = model.with_time_gap_map(fit_time_gap_map(model, seed=MAP_SEED if map_seed is None else map_seed,
                                                             t_above=above, t_below=below,
                                                             leaders=map_leaders or MAP_LEADERS, t_floor=floor))
    else:
        model = Model(free, follow, name=name)
    g = model_gate(model)
    model.meta["gate"] = g.to_dict()
    model.save(out)
    return model, g
