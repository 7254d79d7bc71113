"""Trained actors as pure numpy: loading, batched inference and arbitration.

A *policy* file holds one actor (free driving or car following); a *model*
file holds a free + follow pair. Both are safetensors files whose metadata
(key ``sumo_rlcf``, JSON) records the reward parameters, architecture,
algorithm, seed, steps and package version, so a file alone reproduces its
actions. No torch needed.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from sumo_rlcf.observation import (
    FOLLOW_OBS_DIM,
    FREE_OBS_DIM,
    StyleRanges,
    action_to_accel,
    follow_observation,
    free_observation,
)
from sumo_rlcf.reward import RewardParams
from sumo_rlcf.safety import emergency_brake

META_KEY = "sumo_rlcf"
POLICY_FORMAT = "sumo_rlcf.policy/1"
MODEL_FORMAT = "sumo_rlcf.model/1"
KINDS = ("free", "follow")
OBS_DIM = {"free": FREE_OBS_DIM, "follow": FOLLOW_OBS_DIM}


@dataclass
class Policy:
    """One actor: ReLU hidden layers, tanh output, mapped to an acceleration."""

    kind: str
    weights: list[tuple[np.ndarray, np.ndarray]]
    """``(W, b)`` per layer, ``W`` of shape ``(out, in)`` as in torch."""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"policy kind {self.kind!r} is not one of {KINDS}")
        self.style = StyleRanges.from_dict(self.meta.get("style", {}))
        """Style inputs appended to the observation (empty: a policy for one driver, ``params``)."""
        dim = OBS_DIM[self.kind] + self.style.n_inputs
        for i, (w, b) in enumerate(self.weights):
            if w.ndim != 2 or b.shape != (w.shape[0],) or w.shape[1] != dim:
                raise ValueError(
                    f"{self.kind} policy layer {i}: weight {w.shape} / bias {b.shape} do not chain from input size {dim}"
                )
            dim = w.shape[0]
        if dim != 1:
            raise ValueError(f"{self.kind} policy must end in 1 output, got {dim}")
        self.params = RewardParams.from_dict(self.meta.get("reward_params", {}))

    @property
    def hidden(self) -> list[int]:
        return [w.shape[0] for w, _ in self.weights[:-1]]

    def action(self, obs: np.ndarray) -> np.ndarray:
        """Actor output in ``[-1, 1]`` for observations ``(n, obs_dim)``."""
        h = np.asarray(obs, dtype=np.float64)
        for w, b in self.weights[:-1]:
            h = np.maximum(h @ w.T + b, 0.0)
        w, b = self.weights[-1]
        return np.tanh(h @ w.T + b)[:, 0]

    def accel(self, obs: np.ndarray) -> np.ndarray:
        """Acceleration in m/s^2 for observations ``(n, obs_dim)``."""
        return action_to_accel(self.action(obs), self.params)

    def drive(self, speed, accel, leader_speed=None, gap=None, params: RewardParams | None = None) -> np.ndarray:
        """Acceleration (m/s^2) of drivers with ``params`` (default: the trained ones; fields scalars or
        ``(n,)``): the observation, the style inputs if the policy takes them, the action mapping with
        each driver's a_max. Inputs as ``Model.acceleration``."""
        p = self.params if params is None else params
        if self.kind == "free":
            obs = free_observation(speed, accel, p)
        else:
            obs = follow_observation(speed, accel, leader_speed, gap, p, self.style.speed_scale or None)
        if self.style:
            n = obs.shape[:1]
            v_in = np.broadcast_to(np.asarray(speed, dtype=float), n)
            g_in = None if gap is None else np.broadcast_to(np.asarray(gap, dtype=float), n)
            obs = np.concatenate([obs, self.style.inputs(p, v_in, g_in)], axis=1)
        return action_to_accel(self.action(obs), p)

    # -- files -------------------------------------------------------------------------------------------------
    def tensors(self, prefix: str = "") -> dict[str, np.ndarray]:
        out = {}
        for i, (w, b) in enumerate(self.weights):
            out[f"{prefix}layers.{i}.weight"] = np.ascontiguousarray(w, dtype=np.float32)
            out[f"{prefix}layers.{i}.bias"] = np.ascontiguousarray(b, dtype=np.float32)
        return out

    def save(self, path: str | Path) -> None:
        from safetensors.numpy import save_file

        meta = dict(self.meta, format=POLICY_FORMAT, kind=self.kind, hidden=self.hidden)
        _atomic_save(save_file, self.tensors(), Path(path), {META_KEY: json.dumps(meta, sort_keys=True)})

    @classmethod
    def from_tensors(cls, kind: str, tensors: dict[str, np.ndarray], meta: dict, prefix: str = "") -> "Policy":
        weights = []
        i = 0
        while f"{prefix}layers.{i}.weight" in tensors:
            w = tensors[f"{prefix}layers.{i}.weight"].astype(np.float64)
            bkey = f"{prefix}layers.{i}.bias"
            if bkey not in tensors:
                raise ValueError(f"tensor {bkey!r} missing")
            weights.append((w, tensors[bkey].astype(np.float64)))
            i += 1
        if not weights:
            raise ValueError(f"no tensors '{prefix}layers.0.weight' found for the {kind} policy")
        for w, b in weights:
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise ValueError(f"{kind} policy weights contain NaN or inf")
        return cls(kind, weights, meta)


def _atomic_save(save_file, tensors: dict, path: Path, metadata: dict) -> None:
    """Write next to ``path`` and rename, so a failure never leaves a half-written file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    save_file(tensors, str(tmp), metadata=metadata)
    tmp.replace(path)


def _read(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    from safetensors import safe_open

    if not path.is_file():
        raise ValueError(f"policy file {path} does not exist")
    try:
        with safe_open(str(path), framework="numpy") as f:
            meta_raw = (f.metadata() or {}).get(META_KEY)
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as exc:  # safetensors raises its own error types for corrupt headers
        raise ValueError(f"{path} is not a readable safetensors file: {exc}") from None
    if meta_raw is None:
        raise ValueError(f"{path} has no '{META_KEY}' metadata: not a sumo_rlcf policy or model")
    try:
        meta = json.loads(meta_raw)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: metadata is not valid JSON ({exc})") from None
    return tensors, meta


def load_policy(path: str | Path) -> Policy:
    """Load one actor written by the trainer."""
    tensors, meta = _read(Path(path))
    if meta.get("format") != POLICY_FORMAT:
        raise ValueError(f"{path}: format {meta.get('format')!r} is not {POLICY_FORMAT!r}")
    return Policy.from_tensors(meta.get("kind", "?"), tensors, meta)


class Model:
    """The arbitrated car-following model: ``a = min(a_free, a_follow)`` (the paper), and, unless
    ``emergency_brake`` is False, the emergency brake of ``sumo_rlcf.safety.emergency_brake`` in the minimum."""

    def __init__(self, free: Policy, follow: Policy, name: str = "", meta: dict | None = None, emergency_brake: bool = True) -> None:
        if free.kind != "free" or follow.kind != "follow":
            raise ValueError(f"Model needs a free and a follow policy, got {free.kind!r} and {follow.kind!r}")
        for key in ("v_des", "a_min", "a_max", "dt"):
            if getattr(free.params, key) != getattr(follow.params, key):
                raise ValueError(
                    f"free and follow policies disagree on {key}: "
                    f"{getattr(free.params, key)} vs {getattr(follow.params, key)}"
                )
        self.free = free
        self.follow = follow
        self.name = name
        self.meta = meta or {}
        self.emergency_brake = emergency_brake

    def policies_only(self) -> "Model":
        """This model without the emergency brake: the paper's arbitration of the two policies alone."""
        other = copy.copy(self)
        other.emergency_brake = False
        return other

    def _braked(self, acc: np.ndarray, v: np.ndarray, vl: np.ndarray, g: np.ndarray) -> np.ndarray:
        if not self.emergency_brake:
            return acc
        return np.minimum(acc, emergency_brake(g, v, vl, self.params.a_min))

    @property
    def params(self) -> RewardParams:
        """The driver parameters the car-following policy was trained with."""
        return self.follow.params

    def acceleration(
        self, speed: np.ndarray, accel: np.ndarray, leader_speed: np.ndarray, gap: np.ndarray
    ) -> np.ndarray:
        """Arbitrated acceleration, m/s^2, shape ``(n,)``.

        ``speed`` m/s, ``accel`` the previous applied acceleration m/s^2,
        ``leader_speed`` m/s, ``gap`` bumper-to-bumper m (``np.inf``: no
        leader; its leader speed is then ignored and may be NaN).
        """
        v, a, vl, g = _check_inputs(speed, accel, leader_speed, gap)
        a_free = self.free.accel(free_observation(v, a, self.free.params))
        a_follow = self.follow.accel(follow_observation(v, a, vl, g, self.follow.params))
        return self._braked(np.minimum(a_free, a_follow), v, vl, g)

    def save(self, path: str | Path) -> None:
        from safetensors.numpy import save_file

        tensors = {**self.free.tensors("free."), **self.follow.tensors("follow.")}
        meta = dict(
            self.meta,
            format=MODEL_FORMAT,
            name=self.name,
            free=dict(self.free.meta, kind="free", hidden=self.free.hidden),
            follow=dict(self.follow.meta, kind="follow", hidden=self.follow.hidden),
        )
        _atomic_save(save_file, tensors, Path(path), {META_KEY: json.dumps(meta, sort_keys=True)})

    def __repr__(self) -> str:
        return f"Model({self.name!r}, free={self.free.hidden}, follow={self.follow.hidden}, params={self.params})"


def _check_inputs(speed, accel, leader_speed, gap) -> tuple[np.ndarray, ...]:
    arrays = []
    for name, x in (("speed", speed), ("accel", accel), ("leader_speed", leader_speed), ("gap", gap)):
        arr = np.asarray(x)
        if np.iscomplexobj(arr):  # a float conversion would drop the imaginary part silently
            idx = np.flatnonzero(np.atleast_1d(arr).imag != 0)[:5].tolist()
            raise ValueError(f"{name} must be real, got complex values" + (f" at index {idx}" if idx else ""))
        arr = np.asarray(arr, dtype=float)
        if arr.ndim != 1:
            raise ValueError(f"{name} must be a 1-d array of shape (n,), got shape {arr.shape}")
        arrays.append(arr)
    v, a, vl, g = arrays
    if not (v.shape == a.shape == vl.shape == g.shape):
        raise ValueError(
            f"speed, accel, leader_speed and gap must have the same shape, got {v.shape}, {a.shape}, {vl.shape}, {g.shape}"
        )
    has_leader = np.isfinite(g)
    for name, arr, ok in (
        ("speed", v, np.isfinite(v)),
        ("accel", a, np.isfinite(a)),
        ("leader_speed", vl, np.isfinite(vl) | ~has_leader),
        ("gap", g, ~np.isnan(g)),
    ):
        if not ok.all():
            idx = np.flatnonzero(~ok)[:5].tolist()
            raise ValueError(f"{name} contains NaN or inf at index {idx}")
    for name, arr, bad in (("speed", v, v < 0), ("leader_speed", vl, has_leader & (vl < 0))):
        if bad.any():
            idx = np.flatnonzero(bad)[:5].tolist()
            raise ValueError(f"{name} must be non-negative, got {arr[idx].tolist()} at index {idx}")
    if (g == -np.inf).any():
        raise ValueError("gap must not be -inf; use np.inf for 'no leader'")
    return v, a, vl, g


def limit_blas_threads(n: int = 1) -> None:
    """Cap BLAS threads process-wide: the policies' small batched matmuls run 2-100x slower on several
    BLAS threads than on one (measured here on 2 cores), and training runs share the cores."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional speed-up only
        return
    threadpool_limits(n)


def shipped_models() -> list[str]:
    """Names of the models shipped inside the package."""
    root = resources.files("sumo_rlcf") / "models"
    return sorted(p.name[: -len(".safetensors")] for p in root.iterdir() if p.name.endswith(".safetensors"))


def load_model(name_or_path: str | Path = "default") -> Model:
    """Load a shipped model by name (``default``, ``T1.0``, ``T2.0``) or a model file by path."""
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith(".safetensors") or path.is_file()):
        names = shipped_models()
        if text not in names:
            raise ValueError(f"unknown policy {text!r}: shipped models are {names}, or give a path to a .safetensors file")
        path = Path(str(resources.files("sumo_rlcf") / "models" / f"{text}.safetensors"))
    tensors, meta = _read(path)
    fmt = meta.get("format")
    if fmt == POLICY_FORMAT:
        raise ValueError(f"{path} holds a single {meta.get('kind')} policy; pack a free and a follow policy into a model with 'python -m sumo_rlcf.pack'")
    if fmt != MODEL_FORMAT:
        raise ValueError(f"{path}: format {fmt!r} is not {MODEL_FORMAT!r}")
    for kind in KINDS:
        if kind not in meta:
            raise ValueError(f"{path}: metadata has no '{kind}' policy")
    free = Policy.from_tensors("free", tensors, meta["free"], prefix="free.")
    follow = Policy.from_tensors("follow", tensors, meta["follow"], prefix="follow.")
    extra = {k: v for k, v in meta.items() if k not in ("free", "follow", "format", "name")}
    cls = Model
    if follow.style:  # a style-conditioned pair: acceleration() takes the style per vehicle
        from sumo_rlcf.styled import StyledModel

        cls = StyledModel
    return cls(free, follow, name=meta.get("name", path.stem), meta=extra)
