"""Style-conditioned models: one free and one car-following actor for every driver style.

The paper trains one policy per driver (section 5.4) and per calibration (section 5.5). Here the
driver parameters that define the reward (T, g_min, b_comf, v_des; a_max, which the action mapping
``min(9 u, a_max)`` takes per vehicle) are drawn per training episode from ``StyleRanges`` and
appended, normalised to [-1, 1], to the observation of actor and critic (``sumo_rlcf.training.styled_env``). The reward and the
observation are the paper's formulas (``sumo_rlcf.core.reward``, ``sumo_rlcf.core.observation``) evaluated
with per-environment parameter arrays.

Leaders: the paper's OU process (mu 7.5, clip [0, 16.6] m/s) only covers v_des = 15 m/s. A styled
episode scales the OU mean and upper clip with its v_des (``core.episodes.scaled_ou``), ``mu = 7.5 v_des / 15``,
``v_max = 16.6 v_des / 15`` (theta, sigma and the lagged share ``smooth_frac`` as configured), so a
driver with v_des = 35 m/s meets leaders up to 38.7 m/s around a mean of 17.5 m/s.

``StyledModel`` is the shipped pair (``load_model("styled")``): ``acceleration(..., T=, g_min=,
b_comf=, v_des=, a_max=)`` takes the style per vehicle (scalars or ``(n,)`` arrays; default Table 3).
A model packed by ``python -m sumo_rlcf.pack`` feeds its car-following policy each driver's v_des clipped into a
band (``eval.time_gap_fit.FOLLOW_V_DES_BAND``: the follow reward has no v_des, and the policy keeps its equilibrium
best fed 20-25 m/s) and carries a time-gap map (``sumo_rlcf.model.time_gap_map``): the requested T is the time gap the
driver keeps, and the policy is fed the T input that keeps it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sumo_rlcf.core.episodes import style_params
from sumo_rlcf.core.observation import STYLE_FIELDS, StyleRanges
from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.model.policy import BLOCK_ROWS, Model, Policy, _check_inputs, arbitrate, chunks, param_rows
from sumo_rlcf.model.time_gap_map import TimeGapMap

STYLE_UNITS = {"T": "s", "g_min": "m", "b_comf": "m/s^2", "v_des": "m/s", "a_max": "m/s^2", "gap_sd_frac": "of g_opt", "j_comf": "m/s^3"}



class StyledModel(Model):
    """An arbitrated free + follow pair conditioned on the driver style; see the module docstring."""

    def __init__(self, free: Policy, follow: Policy, name: str = "", meta: dict | None = None, emergency_brake: bool = True) -> None:
        super().__init__(free, follow, name, meta, emergency_brake)
        if not follow.style:
            raise ValueError("a StyledModel needs a style-conditioned car-following policy")
        for k in free.style.names:
            if free.style.bounds(k) != follow.style.bounds(k):
                raise ValueError(f"free and follow policies were trained on different {k} ranges: "
                                 f"{free.style.bounds(k)} vs {follow.style.bounds(k)}")
        tgm = self.meta.get("time_gap_map")
        # sumo_rlcf.model.time_gap_map: requested time gap -> the policy's T input (None: the request is the input)
        self.time_gap_map = TimeGapMap.from_dict(tgm) if tgm else None
        if self.time_gap_map is not None and "T" not in follow.style.input_names:
            raise ValueError("a time-gap map needs a policy that takes T as an input")
        band = self.meta.get("follow_v_des")
        # the v_des the car-following policy is fed, clipped into this band (None: each driver's own)
        self.follow_v_des = None if band is None else check_follow_v_des(band, follow.style)

    def _with_meta(self, **changes) -> "StyledModel":
        """This model with metadata entries replaced (None: removed); the time-gap map and the follow v_des band
        are read from the metadata, as when loaded."""
        meta = {**self.meta, **changes}
        meta = {k: v for k, v in meta.items() if v is not None}
        return StyledModel(self.free, self.follow, self.name, meta, self.emergency_brake)

    def with_follow_v_des(self, band: tuple[float, float] | None) -> "StyledModel":
        """This model feeding its car-following policy v_des clipped into ``band`` (None: each driver's own);
        the free policy keeps each driver's v_des. Any time-gap map is dropped (it was measured without)."""
        band = None if band is None else list(check_follow_v_des(band, self.follow.style))
        return self._with_meta(follow_v_des=band, time_gap_map=None)

    def without_time_gap_map(self) -> "StyledModel":
        """This model feeding the requested T to its policy unchanged (what the time-gap map is measured on)."""
        return self._with_meta(time_gap_map=None)

    def with_time_gap_map(self, tgm: TimeGapMap) -> "StyledModel":
        """This model with the time-gap map ``tgm`` (recorded in its metadata when saved)."""
        return self._with_meta(time_gap_map=tgm.to_dict())

    def policy_inputs(self, params: RewardParams) -> RewardParams:
        """The style the car-following policy is fed for drivers ``params`` (the requested style): T through the
        time-gap map, v_des clipped into the follow v_des band. The free policy is fed the request."""
        out = params
        if self.follow_v_des is not None:
            out = replace(out, v_des=np.clip(params.v_des, *self.follow_v_des))
        if self.time_gap_map is not None:
            out = replace(out, T=self.time_gap_map.policy_T(params.T, params.g_min, params.v_des))
        return out

    @property
    def style(self) -> StyleRanges:
        """The style parameters the model takes and the range each was trained on."""
        return self.follow.style

    def trained_range(self) -> str:
        return ", ".join(
            f"{k} in [{lo:g}, {hi:g}] {STYLE_UNITS[k]}" for k in self.style.names for lo, hi in [self.style.bounds(k)]
        )

    def style_params(self, n: int | None = None, **style) -> RewardParams:
        """Reward parameters of drivers with this style: each value a scalar or an array ``(n,)``;
        missing ones take the Table 3 defaults. Raises ``ValueError`` for unknown names, wrong shapes,
        NaNs and values outside the trained range."""
        unknown = set(style) - set(STYLE_FIELDS)
        if unknown:
            raise ValueError(f"unknown style parameter(s) {sorted(unknown)}; the model takes {list(self.style.names)}")
        values = {}
        for k, x in style.items():
            if x is None:
                continue
            if k not in self.style.names:
                raise ValueError(f"style parameter {k} is not an input of this model (trained with {k}={getattr(self.params, k)}); "
                                 f"it takes {list(self.style.names)}")
            arr = np.asarray(x, dtype=float)
            if arr.ndim > 1 or (arr.ndim == 1 and n is not None and arr.shape != (n,)):
                raise ValueError(f"style {k} must be a scalar or an array of shape ({n},), got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"style {k} contains NaN or inf")
            lo, hi = self.style.bounds(k)
            bad = self.outside_trained(k, arr)
            if np.any(bad):
                raise ValueError(f"style {k}={np.atleast_1d(arr)[np.atleast_1d(bad)][:5].tolist()} is outside the trained range "
                                 f"[{lo:g}, {hi:g}] {STYLE_UNITS[k]} (model trained on {self.trained_range()})")
            values[k] = float(arr) if arr.ndim == 0 else arr.copy()
        return style_params(self.params, values)

    def outside_trained(self, name: str, value) -> np.ndarray:
        """Mask of the values of style parameter ``name`` outside the range it was trained on (1e-9 tolerance)."""
        lo, hi = self.style.bounds(name)
        arr = np.asarray(value, dtype=float)
        return (arr < lo - 1e-9) | (arr > hi + 1e-9)

    def acceleration(self, speed, accel, leader_speed, gap, *, T=None, g_min=None, b_comf=None, v_des=None, a_max=None,
                     gap_sd_frac=None, j_comf=None, style: dict | None = None) -> np.ndarray:
        """Arbitrated acceleration, m/s^2, ``(n,)``, of drivers with the given style.

        Inputs as ``Model.acceleration``; ``T`` s, ``g_min`` m, ``b_comf`` m/s^2, ``v_des`` m/s,
        ``a_max`` m/s^2, ``gap_sd_frac`` (the gap tolerance) and ``j_comf`` m/s^3 if the model takes them, each a scalar or ``(n,)``
        (or all in ``style``, a dict); default Table 3.
        """

        v, a, vl, g = _check_inputs(speed, accel, leader_speed, gap)
        kw = {"T": T, "g_min": g_min, "b_comf": b_comf, "v_des": v_des, "a_max": a_max, "gap_sd_frac": gap_sd_frac,
              "j_comf": j_comf}
        if style:
            clash = [k for k in style if kw.get(k) is not None]
            if clash:
                raise ValueError(f"style parameter(s) {clash} given twice (keyword and style=)")
            kw.update(style)
        n = v.shape[0]
        params = self.style_params(n, **kw)
        if n <= BLOCK_ROWS:
            return self._accel_fn(params)(v, a, vl, g)
        out = np.empty(n)
        for s, e in chunks(n, BLOCK_ROWS):  # the time-gap map and the policies block by block: bounded memory
            out[s:e] = self._accel_fn(param_rows(params, s, e, n))(v[s:e], a[s:e], vl[s:e], g[s:e])
        return out

    def with_style(self, **style):
        """``accel_fn(speed, accel, leader_speed, gap)`` of drivers with this style, for rollouts
        (``sumo_rlcf.eval.gate``, calibration): the style is checked once here, the per-step inputs are not;
        arrays fix the number of rows."""
        return self._accel_fn(self.style_params(None, **style))

    def _accel_fn(self, params: RewardParams):
        """The styled arbitration for drivers ``params``, with this model's emergency brake."""
        return self.accel_fn_fed(params, self.policy_inputs(params))

    def accel_fn_fed(self, params: RewardParams, follow_params: RewardParams):
        """The arbitration for drivers ``params`` whose car-following policy is fed ``follow_params`` instead of
        ``policy_inputs(params)`` (what the time-gap map is measured with), with the emergency brake."""
        fn = styled_accel_fn(self.follow, self.free, params, follow_params)
        return lambda v, a, vl, g: self._braked(fn(v, a, vl, g), v, vl, g)


class FixedStyle:
    """A style-conditioned model driving one style, with the interface of a fixed-parameter ``Model`` that the
    validation and the stress suite use: ``name``, ``params`` (Table 3 with the style), ``acceleration(speed,
    accel, leader_speed, gap)``, ``emergency_brake`` and ``policies_only()``. The style is checked against the
    trained ranges here (``StyledModel.style_params``)."""

    def __init__(self, model: StyledModel, **style: float) -> None:
        self.model = model
        self.style = {k: float(v) for k, v in style.items()}
        self.params = model.style_params(None, **self.style)
        self._fn = model.with_style(**self.style)
        self.name = " ".join([model.name] + [f"{k}={v:g}" for k, v in self.style.items()])
        self.meta = model.meta
        self.emergency_brake = model.emergency_brake

    def acceleration(self, speed, accel, leader_speed, gap) -> np.ndarray:
        return self._fn(speed, accel, leader_speed, gap)

    def policies_only(self) -> "FixedStyle":
        """This driver without the emergency brake (``Model.policies_only``)."""
        return FixedStyle(self.model.policies_only(), **self.style)


def check_follow_v_des(band, style: StyleRanges) -> tuple[float, float]:
    """A follow v_des band ``(lo, hi)``, m/s, within the policy's trained v_des range; else ``ValueError``."""
    try:
        lo, hi = (float(x) for x in band)
    except (TypeError, ValueError):
        raise ValueError(f"follow v_des band must be two numbers (lo, hi) in m/s, got {band!r}") from None
    if "v_des" not in style.input_names:
        raise ValueError("a follow v_des band needs a car-following policy that takes v_des as an input")
    vlo, vhi = style.bounds("v_des")
    if not (vlo <= lo <= hi <= vhi):
        raise ValueError(f"follow v_des band [{lo:g}, {hi:g}] m/s must lie within the trained v_des range [{vlo:g}, {vhi:g}] m/s")
    return lo, hi



def styled_accel_fn(follow: Policy, free: Policy | None, params: RewardParams, follow_params: RewardParams | None = None):
    """``accel_fn(speed, accel, leader_speed, gap)`` of the styled arbitration for drivers ``params`` (fields
    scalars or ``(n,)``): ``min(free, follow)`` as in the paper, except that with no leader within ``g_max``
    the free policy alone drives. ``follow_params``: the style fed to the car-following policy, if not ``params``
    (``StyledModel.policy_inputs``).

    The car-following policy observes ``g_max`` whether the leader is 200 m ahead or absent, and its reward
    pays nothing for starting from rest there (r_gap is 0 beyond ``g_lim = v T_lim + 2 g_min`` until
    ``v`` > 13 m/s): measured on 135 styles, the plain min left 68 of them standing on an empty road.
    """

    fp = params if follow_params is None else follow_params

    def fn(v, a, vl, g):
        acc = follow.drive(v, a, vl, g, params=fp)
        if free is not None:
            a_free = free.drive(v, a, params=params)
            acc = arbitrate(a_free, acc, g, params.g_max)
        return acc

    return fn


