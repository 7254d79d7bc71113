"""Style-conditioned policies: one free and one car-following actor for every driver style.

The paper trains one policy per driver (section 5.4) and per calibration (section 5.5). Here the
driver parameters that define the reward (T, g_min, b_comf, v_des; a_max, which the action mapping
``min(9 u, a_max)`` takes per vehicle) are drawn per training episode from ``StyleRanges`` and
appended, normalised to [-1, 1], to the observation of actor and critic. The reward and the
observation are the paper's formulas (``sumo_rlcf.reward``, ``sumo_rlcf.observation``) evaluated
with per-environment parameter arrays.

Leaders: the paper's OU process (mu 7.5, clip [0, 16.6] m/s) only covers v_des = 15 m/s. A styled
episode scales the OU mean and upper clip with its v_des, ``mu = 7.5 v_des / 15``,
``v_max = 16.6 v_des / 15`` (theta, sigma and the lagged share ``smooth_frac`` as configured), so a
driver with v_des = 35 m/s meets leaders up to 38.7 m/s around a mean of 17.5 m/s.

``StyledModel`` is the shipped pair (``load_model("styled")``): ``acceleration(..., T=, g_min=,
b_comf=, v_des=, a_max=)`` takes the style per vehicle (scalars or ``(n,)`` arrays; default Table 3).
A model packed by ``python -m sumo_rlcf.pack`` feeds its car-following policy each driver's v_des clipped into a
band (``time_gap_map.FOLLOW_V_DES_BAND``: the follow reward has no v_des, and the policy keeps its equilibrium
best fed 20-25 m/s) and carries a time-gap map (``sumo_rlcf.time_gap_map``): the requested T is the time gap the
driver keeps, and the policy is fed the T input that keeps it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import replace

import numpy as np

from sumo_rlcf.env import EnvConfig, FollowEnv, FreeEnv
from sumo_rlcf.leader import OUParams, ou_speed_profile
from sumo_rlcf.observation import FOLLOW_OBS_DIM, FREE_OBS_DIM, STYLE_FIELDS, StyleRanges, follow_observation
from sumo_rlcf.policy import Model, Policy
from sumo_rlcf.reward import RewardParams
from sumo_rlcf.time_gap_map import TimeGapMap

STYLE_UNITS = {"T": "s", "g_min": "m", "b_comf": "m/s^2", "v_des": "m/s", "a_max": "m/s^2", "gap_sd_frac": "of g_opt", "j_comf": "m/s^3"}


def scaled_ou(ou: OUParams, v_des_mps: float, base_v_des_mps: float = RewardParams().v_des) -> OUParams:
    """The OU leader of a driver with desired speed ``v_des``: mean and upper clip scaled by ``v_des / 15``."""
    s = float(v_des_mps) / base_v_des_mps
    return replace(ou, mu=ou.mu * s, v_max=ou.v_max * s)


def style_params(base: RewardParams, values: dict[str, np.ndarray]) -> RewardParams:
    """``base`` with the given fields replaced (scalars or arrays, one driver per row)."""
    return replace(base, **values)


class _StyleDraw:
    """Per-environment styles drawn at every reset; mixed into the environments below."""

    def _init_style(self, n_envs: int, params: RewardParams, style: StyleRanges) -> None:
        if not style:
            raise ValueError("a styled environment needs at least one style range")
        self.style, self.base = style, params
        self._values = {k: np.full(int(n_envs), float(getattr(params, k))) for k in style.names}

    def _draw(self, mask: np.ndarray | None) -> None:
        idx = np.arange(self.n) if mask is None else np.flatnonzero(mask)
        for k in self.style.names:
            lo, hi = self.style.draw_bounds(k)
            self._values[k][idx] = self.rng.uniform(lo, hi, idx.size)
        self.params = style_params(self.base, {k: v.copy() for k, v in self._values.items()})

    def reset(self, mask=None):
        """Draw new styles for the environments in ``mask`` (all if None), then reset them."""
        self._draw(mask)
        return super().reset(mask)

    def _with_style(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([obs, self.style.inputs(self.params, self.v)], axis=1)


class StyledFollowEnv(_StyleDraw, FollowEnv):
    """``FollowEnv`` with a driver style per episode (observation: the paper's 4 + the style inputs)."""

    def __init__(self, n_envs=1, params=RewardParams(), ou=OUParams(), config=EnvConfig(), seed=None,
                 style: StyleRanges = StyleRanges()) -> None:  # fmt: skip
        self._init_style(n_envs, params, style)
        self.obs_dim = FOLLOW_OBS_DIM + style.n_inputs
        super().__init__(n_envs, params, ou, config, seed)

    def observe(self) -> np.ndarray:
        obs = follow_observation(self.v, self.a, self.leader_speed, self.gap, self.params, self.style.speed_scale or None)
        return np.concatenate([obs, self.style.inputs(self.params, self.v, self.gap)], axis=1)

    def _leader_profiles(self, idx, vl0_mps):
        v_des = np.broadcast_to(self.params.v_des, (self.n,))
        steps = self.config.episode_steps
        return np.concatenate([
            ou_speed_profile(self.rng, vl0_mps[j : j + 1], steps, scaled_ou(self.ou, v_des[i], self.base.v_des), self.params.dt)
            for j, i in enumerate(idx)
        ])  # fmt: skip


class StyledFreeEnv(_StyleDraw, FreeEnv):
    """``FreeEnv`` with a driver style (v_des, a_max) per episode."""

    def __init__(self, n_envs=1, params=RewardParams(), ou=None, config=EnvConfig(), seed=None,
                 style: StyleRanges = StyleRanges()) -> None:  # fmt: skip
        self._init_style(n_envs, params, style)
        self.obs_dim = FREE_OBS_DIM + style.n_inputs
        super().__init__(n_envs, params, ou, config, seed)

    def observe(self) -> np.ndarray:
        return self._with_style(super().observe())


def make_env(cfg, seed: int):
    """The training environment of a ``TrainConfig``: styled when ``cfg.style`` names any parameter."""
    from sumo_rlcf.env import ENVS

    if not cfg.style:
        return ENVS[cfg.kind](cfg.n_envs, cfg.reward, cfg.leader, cfg.env, seed=seed)
    if cfg.kind == "free" and set(cfg.style.names) - {"v_des", "a_max"}:
        raise ValueError(
            f"a free policy's reward depends on v_des and a_max only, not on {sorted(set(cfg.style.names) - {'v_des', 'a_max'})}"
        )
    if cfg.kind == "free" and (cfg.style.hidden or cfg.style.speed_scale):
        raise ValueError("a free policy's reward depends on v_des and a_max: neither can be hidden, and its observation "
                         "is v / v_des (no speed_scale)")  # fmt: skip
    env_cls = StyledFreeEnv if cfg.kind == "free" else StyledFollowEnv
    return env_cls(cfg.n_envs, cfg.reward, cfg.leader, cfg.env, seed=seed, style=cfg.style)


# -- the shipped model ------------------------------------------------------------------------------------------


class StyledModel(Model):
    """An arbitrated free + follow pair conditioned on the driver style; see the module docstring."""

    def __init__(self, free: Policy, follow: Policy, name: str = "", meta: dict | None = None, emergency_brake: bool = True) -> None:
        super().__init__(free, follow, name, meta, emergency_brake)
        if not follow.style:
            raise ValueError("a StyledModel needs a style-conditioned car-following policy")
        for k in free.style.names:
            if free.style.bounds(k) != follow.style.bounds(k):
                raise ValueError(f"free and follow policies were trained on different {k} ranges: "
                                 f"{free.style.bounds(k)} vs {follow.style.bounds(k)}")  # fmt: skip
        tgm = self.meta.get("time_gap_map")
        # sumo_rlcf.time_gap_map: requested time gap -> the policy's T input (None: the request is the input)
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
                                 f"it takes {list(self.style.names)}")  # fmt: skip
            arr = np.asarray(x, dtype=float)
            if arr.ndim > 1 or (arr.ndim == 1 and n is not None and arr.shape != (n,)):
                raise ValueError(f"style {k} must be a scalar or an array of shape ({n},), got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"style {k} contains NaN or inf")
            lo, hi = self.style.bounds(k)
            bad = self.outside_trained(k, arr)
            if np.any(bad):
                raise ValueError(f"style {k}={np.atleast_1d(arr)[np.atleast_1d(bad)][:5].tolist()} is outside the trained range "
                                 f"[{lo:g}, {hi:g}] {STYLE_UNITS[k]} (model trained on {self.trained_range()})")  # fmt: skip
            values[k] = float(arr) if arr.ndim == 0 else arr.copy()
        return style_params(self.params, values)

    def outside_trained(self, name: str, value) -> np.ndarray:
        """Mask of the values of style parameter ``name`` outside the range it was trained on (1e-9 tolerance)."""
        lo, hi = self.style.bounds(name)
        arr = np.asarray(value, dtype=float)
        return (arr < lo - 1e-9) | (arr > hi + 1e-9)

    def acceleration(self, speed, accel, leader_speed, gap, *, T=None, g_min=None, b_comf=None, v_des=None, a_max=None,
                     gap_sd_frac=None, j_comf=None, style: dict | None = None) -> np.ndarray:  # fmt: skip
        """Arbitrated acceleration, m/s^2, ``(n,)``, of drivers with the given style.

        Inputs as ``Model.acceleration``; ``T`` s, ``g_min`` m, ``b_comf`` m/s^2, ``v_des`` m/s,
        ``a_max`` m/s^2, ``gap_sd_frac`` (the gap tolerance) and ``j_comf`` m/s^3 if the model takes them, each a scalar or ``(n,)``
        (or all in ``style``, a dict); default Table 3.
        """
        from sumo_rlcf.policy import BLOCK_ROWS, _check_inputs, chunks, param_rows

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
        (``sumo_rlcf.gate``, calibration): the style is checked once here, the per-step inputs are not;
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


def parse_model_spec(text: str):
    """A model by name or path, optionally with a style: ``NAME[:KEY=VALUE[:KEY=VALUE...]]``, e.g. ``styled:T=1.0``
    (a ``FixedStyle``). ``ValueError`` naming the problem for an unknown model, a style given to a model that
    takes none, a malformed or unknown key, a non-number, or a value outside the trained range."""
    from sumo_rlcf.policy import load_model

    name, *items = str(text).split(":")
    model = load_model(name)
    if not items:
        return model
    if not isinstance(model, StyledModel):
        raise ValueError(f"model {name!r} takes no style (it was trained with fixed parameters); {text!r} gives one")
    style = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{text!r}: style item {item!r} is not KEY=VALUE")
        try:
            style[key] = float(value)
        except ValueError:
            raise ValueError(f"{text!r}: style {key}={value!r} is not a number") from None
    return FixedStyle(model, **style)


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


def params_rows(params: RewardParams) -> RewardParams:
    """Array fields ``(n,)`` reshaped to ``(n, 1)``, so they broadcast over trajectories ``(n, T+1)``."""
    return replace(params, **{f.name: np.asarray(getattr(params, f.name))[:, None]
                              for f in dataclasses.fields(params) if np.ndim(getattr(params, f.name)) == 1})  # fmt: skip


# -- gates evaluated during training (checkpoint choice) ---------------------------------------------------------

FREE_GATE_STYLES = ((10.0, 1.0), (10.0, 4.0), (15.0, 2.0), (22.5, 3.0), (35.0, 1.25), (35.0, 4.0))
"""(v_des m/s, a_max m/s^2) at which the free gate checks settling at v_des (clipped into the trained ranges)."""
TIME_GAP_STYLES = ((0.6, 15.0), (1.0, 15.0), (1.5, 15.0), (2.0, 15.0), (2.5, 15.0), (1.0, 30.0), (2.0, 30.0))
"""(T s, v_des m/s) at which the follow gate checks the time gap behind smooth leaders (scaled by v_des / 15)."""
TIME_GAP_REL_TOL = 0.15
"""Issue 5: mean following time gap within 15 % of T."""


def _clip_style(style: StyleRanges, name: str, value: float, base: RewardParams) -> float:
    if name not in style.names:
        return float(getattr(base, name))
    lo, hi = style.bounds(name)
    return float(np.clip(value, lo, hi))


def styled_free_gate(pol: Policy, base: RewardParams):
    """``evaluate_free_gate`` at each of ``FREE_GATE_STYLES``: settles within 0.3 m/s of v_des; score: mean return."""
    from sumo_rlcf.gate import FreeGateLimits, GateResult, evaluate_free_gate

    checks, figures, scores = {}, {}, []
    for v_des, a_max in FREE_GATE_STYLES:
        p = style_params(base, {"v_des": _clip_style(pol.style, "v_des", v_des, base),
                                "a_max": _clip_style(pol.style, "a_max", a_max, base)})  # fmt: skip
        # from rest, reaching v_des takes v_des / a_max: settle after that plus 10 s (at most 45 s of the 50)
        limits = FreeGateLimits(settle_s=min(45.0, 10.0 + 1.2 * p.v_des / p.a_max), n_episodes=100)
        g = evaluate_free_gate(lambda v, a, p=p: pol.drive(v, a, params=p), p, limits)
        tag = f"v{p.v_des:g}_a{p.a_max:g}"
        checks[f"settles_{tag}"] = g.passed
        figures[f"speed_err_{tag}"] = g.figures["settled_speed_err"]
        scores.append(g.figures["score"])
    figures["score"] = float(np.mean(scores))
    return GateResult(all(checks.values()), checks, figures, {"styles": FREE_GATE_STYLES})


def draw_styles(rng: np.random.Generator, style: StyleRanges, base: RewardParams, n: int) -> RewardParams:
    """``n`` drivers with styles uniform over the trained ranges (arrays ``(n,)``)."""
    return style_params(base, {k: rng.uniform(*style.bounds(k), n) for k in style.names})


def ou_leaders(
    rng: np.random.Generator, params: RewardParams, ou: OUParams, steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Fresh episodes as in styled training: ``(leader speed (n, steps+1), follower speed0 (n,))``."""
    v_des = np.asarray(params.v_des, dtype=float)
    v0 = rng.uniform(0.0, v_des)
    vl0 = rng.uniform(0.0, v_des)
    prof = np.concatenate(
        [ou_speed_profile(rng, vl0[i : i + 1], steps, scaled_ou(ou, v_des[i]), params.dt) for i in range(v_des.size)]
    )
    return prof, v0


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
            acc = np.where(np.asarray(g) >= params.g_max, a_free, np.minimum(acc, a_free))
        return acc

    return fn


def styled_follow_gate(follow: Policy, free: Policy | None, base: RewardParams, n_episodes: int = 300, seed: int = 12345,
                       ou: OUParams = OUParams(), fed=None):  # fmt: skip
    """The training gate of a style-conditioned follow policy.

    Checks: no collision in ``n_episodes`` OU episodes with styles uniform over the trained ranges (the
    paper's unlagged process, scaled by v_des); the section 5.1 scenario at Table 3 without a collision;
    the mean following time gap behind smooth leaders within 15 % of T at each of ``TIME_GAP_STYLES``.
    Advisory: the 5.1 standstill gap within 1 m of g_min. Score: mean OU return.

    ``fed(params) -> params``: what the car-following policy is fed for the requested styles (a packed model's
    ``StyledModel.policy_inputs``: its time-gap map and follow v_des band); default the request itself, as in
    training, where no map exists yet.
    """
    feed = (lambda q: q) if fed is None else fed
    from sumo_rlcf.gate import GateResult, episode_return, external_leader_run, following_time_gap, smooth_leaders
    from sumo_rlcf.simulate import follow_speed_profile

    rng = np.random.default_rng(seed)
    checks, figures, adv = {}, {}, {}
    p = draw_styles(rng, follow.style, base, n_episodes)
    prof, v0 = ou_leaders(rng, p, ou, EnvConfig().episode_steps)
    tr = follow_speed_profile(
        styled_accel_fn(follow, free, p, feed(p)), prof, v0, np.full(n_episodes, EnvConfig().init_gap_m), 0.0, base.dt
    )
    figures["ou_collisions"] = float(tr.collided.sum())
    figures["ou_min_gap_m"] = float(tr.gap.min())
    figures["score"] = figures["ou_mean_return"] = float(episode_return(tr, prof, params_rows(p)).mean())
    checks["ou_no_collision"] = figures["ou_collisions"] == 0

    t, _, ext = external_leader_run(styled_accel_fn(follow, free, base, feed(base)), base.dt)
    figures["external_min_gap_m"] = float(ext.gap.min())
    figures["standstill_gap_m"] = float(ext.gap[0, np.searchsorted(t, 29.95)])
    checks["external_no_collision"] = figures["external_min_gap_m"] > 0
    adv["standstill_gap"] = abs(figures["standstill_gap_m"] - base.g_min) <= 1.0

    smooth = smooth_leaders(base.dt, seed + 1)
    for T, v_des in TIME_GAP_STYLES:
        T, v_des = _clip_style(follow.style, "T", T, base), _clip_style(follow.style, "v_des", v_des, base)
        ps = style_params(base, {"T": T, "v_des": v_des})
        lv_s = smooth * v_des / base.v_des
        start = lv_s[:, 0]
        fn = styled_accel_fn(follow, free, ps, feed(ps))
        tr_s = follow_speed_profile(fn, lv_s, start, ps.g_min + T * start, 0.0, base.dt)
        tg, _ = following_time_gap(tr_s, lv_s, ps)
        tag = f"T{T:g}_v{v_des:g}"
        figures[f"time_gap_{tag}"] = tg
        checks[f"time_gap_{tag}"] = bool(
            np.isfinite(tg) and abs(tg - T) <= TIME_GAP_REL_TOL * T and not tr_s.collided.any()
        )
    return GateResult(
        all(checks.values()), checks, figures, {"n_episodes": n_episodes, "time_gap_rel_tol": TIME_GAP_REL_TOL}, adv
    )


def make_styled_gate(cfg, free: Policy | None = None):
    """The gate evaluated every ``eval_every`` steps of a styled training run."""
    if cfg.kind == "free":
        return lambda pol: styled_free_gate(pol, cfg.reward)
    return lambda pol: styled_follow_gate(pol, free, cfg.reward, cfg.eval_episodes)
