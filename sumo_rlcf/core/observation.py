"""Observation vectors (eqs. stateFree, stateFollow) and the actor's action mapping.

Shared by the training environment, the numpy policy and the SUMO controller.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sumo_rlcf.core.reward import RewardParams, reject_unknown_fields

FREE_OBS_DIM = 2
FOLLOW_OBS_DIM = 4


def observed_gap(gap_m: np.ndarray, g_max, out: np.ndarray | None = None) -> np.ndarray:
    """The gap a car-following policy observes, m: the gap capped at ``g_max``; no leader (``inf``, or NaN) is a
    gap of ``g_max``. ``out``: write it there."""
    return np.fmin(gap_m, g_max, out=out)


def free_observation(speed_mps: np.ndarray, accel_mps2: np.ndarray, params: RewardParams) -> np.ndarray:
    """Eq. (stateFree): ``[v / v_des, (a - a_min) / (a_max - a_min)]``, shape ``(n, 2)``."""
    v = np.asarray(speed_mps, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    return np.stack([v / params.v_des, (a - params.a_min) / (params.a_max - params.a_min)], axis=-1)


def follow_observation(
    speed_mps: np.ndarray,
    accel_mps2: np.ndarray,
    leader_speed_mps: np.ndarray,
    gap_m: np.ndarray,
    params: RewardParams,
    speed_scale_mps: float | None = None,
) -> np.ndarray:
    """Eq. (stateFollow): ``[v/v_des, (a-a_min)/(a_max-a_min), (v_l-v)/v_des, g/g_max]``, shape ``(n, 4)``.

    The gap is capped at ``g_max``; no leader (``gap = inf``) observes ``g_max``
    with zero relative speed. ``speed_scale_mps``: divide the speeds by this constant instead of each
    driver's ``v_des`` (a style-conditioned policy blind to v_des, ``StyleRanges.speed_scale``).
    """
    v = np.asarray(speed_mps, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    g = np.asarray(gap_m, dtype=float)
    no_leader = ~np.isfinite(g)
    vl = np.where(no_leader, v, np.asarray(leader_speed_mps, dtype=float))
    g = observed_gap(g, params.g_max)
    scale = params.v_des if speed_scale_mps is None else speed_scale_mps
    return np.stack(
        [
            v / scale,
            (a - params.a_min) / (params.a_max - params.a_min),
            (vl - v) / scale,
            g / params.g_max,
        ],
        axis=-1,
    )


def follow_observation_into(
    out: np.ndarray, speed_mps: np.ndarray, accel_mps2: np.ndarray, leader_speed_mps: np.ndarray, gap_m: np.ndarray,
    params: RewardParams,
) -> np.ndarray:
    """``follow_observation`` (speeds divided by ``v_des``) written into ``out`` ``(n, 4)``, for float arrays ``(n,)``
    as ``Model.acceleration`` checks them (gap not NaN). The same operations, so the same values to the bit; its
    first two columns are ``free_observation``. Returns ``out``."""
    v, a, vl, g = speed_mps, accel_mps2, leader_speed_mps, gap_m
    np.divide(v, params.v_des, out=out[:, 0])
    np.subtract(a, params.a_min, out=out[:, 1])
    np.divide(out[:, 1], params.a_max - params.a_min, out=out[:, 1])
    np.subtract(vl, v, out=out[:, 2])
    np.divide(out[:, 2], params.v_des, out=out[:, 2])
    np.copyto(out[:, 2], 0.0, where=~np.isfinite(g))  # no leader: its speed is the follower's, (v - v) / v_des
    observed_gap(g, params.g_max, out=out[:, 3])
    np.divide(out[:, 3], params.g_max, out=out[:, 3])
    return out


def action_to_accel(action: np.ndarray, params: RewardParams) -> np.ndarray:
    """Map the actor's tanh output in ``[-1, 1]`` to ``min(|a_min| * a, a_max)``, m/s^2."""
    return np.minimum(-params.a_min * np.asarray(action, dtype=float), params.a_max)


STYLE_FIELDS = ("T", "g_min", "b_comf", "v_des", "a_max", "gap_sd_frac", "j_comf")
"""Driver parameters a style-conditioned policy can take as inputs, in input order (``RewardParams`` names)."""


@dataclass(frozen=True)
class StyleRanges:
    """The driver parameters a style-conditioned policy observes, and the range each was trained on.

    Each field is ``[low, high]`` (units of ``RewardParams``: s, m, m/s^2, m/s, m/s^2) or empty (not an
    input: the policy uses its base parameter). The inputs are appended to the observation, in
    ``STYLE_FIELDS`` order, normalised to ``2 (x - low) / (high - low) - 1`` in ``[-1, 1]``.
    """

    T: list[float] = field(default_factory=list)
    """Desired time gap range, s."""
    g_min: list[float] = field(default_factory=list)
    """Standstill gap range, m."""
    b_comf: list[float] = field(default_factory=list)
    """Comfortable deceleration range, m/s^2."""
    v_des: list[float] = field(default_factory=list)
    """Desired speed range, m/s."""
    a_max: list[float] = field(default_factory=list)
    """Maximum acceleration range, m/s^2."""
    gap_sd_frac: list[float] = field(default_factory=list)
    """Gap tolerance range: the width of r_gap's Gaussian as a fraction of g_opt (the paper: 0.5)."""
    j_comf: list[float] = field(default_factory=list)
    """Comfortable jerk range, m/s^3 (the paper: 2)."""
    derived: list[str] = field(default_factory=list)
    """Derived inputs appended after the style inputs (``DERIVED_INPUTS``); empty: none."""
    hidden: list[str] = field(default_factory=list)
    """Style parameters the policy takes (and training draws per episode) but does not observe: a car-following
    reward has no v_des, and drawing v_des still spreads the OU leaders' speeds (``sumo_rlcf.core.episodes.scaled_ou``)
    without the actor being able to tie its gap to it. Empty: every parameter is an input."""
    speed_scale: float = 0.0
    """If positive, the car-following observation divides speeds by this constant (m/s) instead of each
    driver's v_des (needed when v_des is hidden); 0: by v_des, as the paper."""
    draw: dict[str, list[float]] = field(default_factory=dict)
    """Training draws of a parameter from a wider range than the one its input is normalised over (the range
    above, which stays what the model accepts): ``{name: [low, high]}`` containing that range, so inputs below
    or above it are trained (e.g. T down to 0.35 s, fed by the time-gap map only). Empty: draw over the ranges."""

    def __post_init__(self) -> None:
        unknown = set(self.derived) - set(DERIVED_INPUTS)
        if unknown:
            raise ValueError(f"unknown derived style inputs {sorted(unknown)}; known: {list(DERIVED_INPUTS)}")
        if not np.isfinite(self.speed_scale) or self.speed_scale < 0:
            raise ValueError(f"style speed_scale={self.speed_scale} must be 0 (v_des) or a positive speed in m/s")
        for name in STYLE_FIELDS:
            r = getattr(self, name)
            if len(r) not in (0, 2) or (len(r) == 2 and not (np.all(np.isfinite(r)) and 0 < r[0] < r[1])):
                raise ValueError(f"style range {name}={list(r)} must be empty or [low, high] with 0 < low < high")
        not_drawn = [h for h in self.hidden if h not in self.names]
        if not_drawn:
            raise ValueError(f"hidden style parameters {not_drawn} need a range (drawn: {list(self.names)})")
        for name, r in self.draw.items():
            if name not in self.names:
                raise ValueError(f"style draw range for {name!r}, which is not a style parameter here (drawn: {list(self.names)})")
            lo, hi = self.bounds(name)
            if len(r) != 2 or not (np.all(np.isfinite(r)) and 0 < r[0] <= lo and hi <= r[1]):
                raise ValueError(f"style draw range {name}={list(r)} must be [low, high] with 0 < low, containing "
                                 f"its input range [{lo:g}, {hi:g}]")
        if "v_des" in self.hidden and not self.speed_scale:
            raise ValueError("a policy blind to v_des (hidden = ['v_des']) needs a constant speed_scale for its observation")

    @property
    def names(self) -> tuple[str, ...]:
        """The conditioned parameters, in input order."""
        return tuple(n for n in STYLE_FIELDS if len(getattr(self, n)) == 2)

    def __bool__(self) -> bool:
        return bool(self.names)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The conditioned parameters the network observes (``names`` less ``hidden``), in input order."""
        return tuple(n for n in self.names if n not in self.hidden)

    @property
    def n_inputs(self) -> int:
        """Inputs appended to the observation: the observed style parameters and the derived inputs."""
        return len(self.input_names) + len(self.derived)

    def inputs(self, params, speed_mps, gap_m=None) -> np.ndarray:
        """All appended inputs ``(n, n_inputs)`` for drivers ``params`` at speeds ``speed_mps`` (n,) and gaps
        ``gap_m`` (n,) (``inf``: no leader; needed by the derived inputs that use the gap)."""
        v = np.asarray(speed_mps, dtype=float)
        cols = [np.broadcast_to(self.normalize(params), (v.shape[0], len(self.input_names)))] if self.input_names else []
        if self.derived:
            g = None if gap_m is None else observed_gap(np.asarray(gap_m, dtype=float), params.g_max)
            for d in self.derived:
                if d in GAP_INPUTS and g is None:
                    raise ValueError(f"derived style input {d!r} needs the gap (a car-following policy)")
                cols.append(np.broadcast_to(DERIVED_INPUTS[d](params, v, g), v.shape)[:, None])
        return np.concatenate(cols, axis=1)

    def bounds(self, name: str) -> tuple[float, float]:
        lo, hi = getattr(self, name)
        return float(lo), float(hi)

    def draw_bounds(self, name: str) -> tuple[float, float]:
        """The range training draws ``name`` from: ``draw``'s if set, else the input range ``bounds``."""
        lo, hi = self.draw.get(name, getattr(self, name))
        return float(lo), float(hi)

    def normalize(self, params) -> np.ndarray:
        """Style inputs ``(n, k)`` (the ``input_names``) from parameters given as a ``RewardParams`` (fields scalars
        or ``(n,)``)."""
        cols = [np.asarray(getattr(params, n), dtype=float) for n in self.input_names]
        cols = np.broadcast_arrays(*cols) if cols else []
        return np.stack(
            [2.0 * (c - lo) / (hi - lo) - 1.0 for c, (lo, hi) in zip(cols, map(self.bounds, self.input_names))], axis=-1
        )

    def denormalize(self, x, name: str):
        """Parameter ``name`` from its normalised input ``x`` (numpy or torch)."""
        lo, hi = self.bounds(name)
        return lo + 0.5 * (x + 1.0) * (hi - lo)

    def to_dict(self) -> dict[str, list]:
        out: dict[str, list] = {n: [float(v) for v in getattr(self, n)] for n in self.names}
        for k in ("derived", "hidden"):
            if getattr(self, k):
                out[k] = list(getattr(self, k))
        if self.speed_scale:
            out["speed_scale"] = float(self.speed_scale)
        if self.draw:
            out["draw"] = {k: [float(x) for x in v] for k, v in self.draw.items()}
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "StyleRanges":
        reject_unknown_fields(cls, d, "style parameters")

        def value(k, v):
            if k in ("derived", "hidden"):
                return list(map(str, v))
            if k == "draw":
                return {str(n): [float(x) for x in r] for n, r in dict(v).items()}
            return float(v) if k == "speed_scale" else [float(x) for x in v]

        return cls(**{k: value(k, v) for k, v in d.items()})


def _g_opt_input(params, speed_mps: np.ndarray, gap_m) -> np.ndarray:
    return (np.asarray(params.g_min) + speed_mps * np.asarray(params.T)) / params.g_max


def _gap_err_input(params, speed_mps: np.ndarray, gap_m: np.ndarray) -> np.ndarray:
    g_opt = np.asarray(params.g_min) + speed_mps * np.asarray(params.T)
    return np.clip(gap_m / g_opt - 1.0, -1.0, 3.0)


DERIVED_INPUTS = {"g_opt": _g_opt_input, "gap_err": _gap_err_input}
"""Derived inputs of a style-conditioned policy, functions of the style and the state that the actor could
form itself but that a small ReLU network learns slowly:

* ``g_opt`` = ``(g_min + v T) / g_max``: the gap r_gap is centred on at the current speed, on the scale of the
  gap input ``g / g_max`` (the product ``v T`` is what is hard to form);
* ``gap_err`` = ``g / g_opt - 1`` clipped to [-1, 3] (gap capped at g_max): the relative gap error, with the
  resolution near standstill that ``g / g_max`` (1 m = 0.005) lacks."""
GAP_INPUTS = {"gap_err"}
