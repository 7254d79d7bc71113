"""Trained actors as pure numpy: loading, batched inference and arbitration.

A *policy* file holds one actor (free driving or car following); a *model*
file holds a free + follow pair. Both are safetensors files whose metadata
(key ``sumo_rlcf``, JSON) records the reward parameters, architecture,
algorithm, seed, steps and package version, so a file alone reproduces its
actions. No torch needed.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from safetensors import safe_open
from safetensors.numpy import save_file
from threadpoolctl import ThreadpoolController, threadpool_limits

from sumo_rlcf.core.observation import (
    FOLLOW_OBS_DIM,
    FREE_OBS_DIM,
    StyleRanges,
    action_to_accel,
    follow_observation,
    follow_observation_into,
    free_observation,
)
from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.core.safety import EMERGENCY_MARGIN_M, EMERGENCY_TRIGGER_MPS2, emergency_brake

META_KEY = "sumo_rlcf"
POLICY_FORMAT = "sumo_rlcf.model.policy/1"
MODEL_FORMAT = "sumo_rlcf.model/1"
KINDS = ("free", "follow")
OBS_DIM = {"free": FREE_OBS_DIM, "follow": FOLLOW_OBS_DIM}

CHUNK_ROWS = 2048
"""Rows per pass through a policy's layers (a multiple of 16, see ``chunks``): a chunk's hidden activations stay in
the core's cache."""
BLOCK_ROWS = 16384
"""Rows per pass of the work around the layers (observation, action mapping, emergency brake; a multiple of
``CHUNK_ROWS``): long enough that numpy's cost per call vanishes, short enough that the memory beyond the inputs
and the result stays a few MB at any batch size."""
ONE_THREAD_GEMM_MNK = 65536 * 4
"""OpenBLAS runs a matrix product ``(m, k) @ (k, n)`` on the calling thread when ``m k n`` is at most this
(``SMP_THRESHOLD_MIN * GEMM_MULTITHREAD_THRESHOLD``), a matrix-vector product ``(m, k) @ (k,)`` when ``m k`` is
below ``ONE_THREAD_GEMV_MK``; above, it splits the product over its threads."""
ONE_THREAD_GEMV_MK = 2304 * 4
BIAS_TILE_ROWS = 16
"""Rows a bias is added to in one go: ``h + b`` loops over 16 rows at once instead of once per row."""


class _Layers:
    """A policy's layers prepared for batched float64 inference: each hidden layer's weight as ``(in, out)`` and
    its bias, also repeated for ``BIAS_TILE_ROWS`` rows, and the output layer's weight as a contiguous vector.
    Activations go into per-thread buffers (``scratch``) reused chunk after chunk and call after call; biases and
    ReLUs are applied in place. The operations and their order are those of ``h = max(h @ W.T + b, 0)`` and
    ``h @ w.T + b``, so the results are those of the whole-batch products (to the bit with OpenBLAS's Haswell
    kernels on one thread, as tested)."""

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]]) -> None:
        # W.T as a view of W (out, in), not a copy: BLAS then takes the same kernels as for ``h @ W.T``; a copy
        # would take others for one row (a matrix-vector product), rounded otherwise in the last bit
        self.hidden = [(np.asarray(w, dtype=np.float64).T, np.asarray(b, dtype=np.float64)) for w, b in weights[:-1]]
        self.bias_tiles = [np.tile(b, BIAS_TILE_ROWS) for _, b in self.hidden]
        w, b = weights[-1]
        self.w_out = np.ascontiguousarray(np.asarray(w, dtype=np.float64)[0])
        self.b_out = np.asarray(b, dtype=np.float64)
        self.widths = [w.shape[1] for w, _ in self.hidden]
        rows = [ONE_THREAD_GEMM_MNK // (w.shape[0] * w.shape[1]) for w, _ in self.hidden]
        self.one_thread_rows = min(rows + [(ONE_THREAD_GEMV_MK - 1) // self.w_out.size])
        """Rows up to which OpenBLAS computes every product on the calling thread."""

    def forward(self, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The actor's output before its tanh for the rows ``x`` ``(c, in)``, written into ``out`` ``(c,)``, in
        chunks of ``CHUNK_ROWS`` rows."""
        bufs = [scratch(key, min(x.shape[0], CHUNK_ROWS), k) for key, k in zip(_HIDDEN_KEYS, self.widths)]
        for s, e in chunks(x.shape[0]):
            self._forward(x[s:e], out[s:e], bufs)
        return out

    def _forward(self, x: np.ndarray, out: np.ndarray, bufs: list[np.ndarray]) -> np.ndarray:
        c = x.shape[0]
        tiled = c - c % BIAS_TILE_ROWS if c >= 8 * BIAS_TILE_ROWS else 0  # few rows: one call is cheaper
        h = x
        for (w, b), tile, buf in zip(self.hidden, self.bias_tiles, bufs):
            o = buf[:c]
            np.matmul(h, w, out=o)
            if tiled:  # h + b as one long loop over whole tiles of rows, not one short loop per row
                t = o[:tiled].reshape(-1, tile.size)
                np.add(t, tile, out=t)
            if tiled < c:
                np.add(o[tiled:], b, out=o[tiled:])
            np.maximum(o, 0.0, out=o)
            h = o
        np.matmul(h, self.w_out, out=out)
        return np.add(out, self.b_out, out=out)


def chunks(n: int, size: int | None = None) -> list[tuple[int, int]]:
    """``(start, stop)`` of the chunks of at most ``size`` rows (a multiple of 16; default ``CHUNK_ROWS``) covering
    ``n`` rows, starting at multiples of 16 rows. A product's rows are then grouped into BLAS's register blocks (4, 8
    or 16 rows) as in one product over all ``n`` rows, so each result is the same to the bit. The last chunk never
    has one row unless ``n`` is 1 (BLAS would take it as a matrix-vector product, rounded otherwise): it takes 16
    more rows then."""
    size = CHUNK_ROWS if size is None else size
    bounds = [(s, min(n, s + size)) for s in range(0, n, size)]
    if len(bounds) > 1 and bounds[-1][1] - bounds[-1][0] == 1:
        bounds[-2:] = [(bounds[-2][0], n - 17), (n - 17, n)]
    return bounds


_scratch = threading.local()
_HIDDEN_KEYS = tuple(f"hidden{i}" for i in range(16))


def scratch(name: str, rows: int, cols: int = 0, dtype=np.float64) -> np.ndarray:
    """A work array of this thread, ``(rows, cols)`` (``cols`` 0: ``(rows,)``), kept from call to call: fresh arrays of
    a few hundred kB cost the kernel's page faults every time (measured: a third of a call at n = 10^4). Contents
    are undefined; up to ``BLOCK_ROWS`` rows are kept (larger ones are allocated each time)."""
    if rows > BLOCK_ROWS:
        return np.empty((rows, cols) if cols else rows, dtype)
    store = _scratch.__dict__.setdefault("arrays", {})
    key = (name, cols, dtype)
    buf = store.get(key)
    if buf is None or buf.shape[0] < rows:
        buf = store[key] = np.empty((max(rows, 64), cols) if cols else max(rows, 64), dtype)
    return buf[:rows]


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
        self._layers = _Layers(self.weights)
        self._layers_of = self.weights

    @property
    def hidden(self) -> list[int]:
        return [w.shape[0] for w, _ in self.weights[:-1]]

    @property
    def layers(self) -> _Layers:
        """The weights prepared for inference (prepared again if ``weights`` was replaced)."""
        if self._layers_of is not self.weights:
            self._layers, self._layers_of = _Layers(self.weights), self.weights
        return self._layers

    def action(self, obs: np.ndarray) -> np.ndarray:
        """Actor output in ``[-1, 1]`` for observations ``(n, obs_dim)``: in chunks of ``CHUNK_ROWS`` rows, on one
        BLAS thread (``one_blas_thread``)."""
        x = np.asarray(obs, dtype=np.float64)
        layers = self.layers
        n = x.shape[0]
        out = np.empty(n)
        with one_blas_thread(min(n, CHUNK_ROWS) > layers.one_thread_rows):
            layers.forward(x, out)
        return np.tanh(out, out=out)

    def accel(self, obs: np.ndarray) -> np.ndarray:
        """Acceleration in m/s^2 for observations ``(n, obs_dim)``."""
        return action_to_accel(self.action(obs), self.params)

    def drive(self, speed, accel, leader_speed=None, gap=None, params: RewardParams | None = None) -> np.ndarray:
        """Acceleration (m/s^2) of drivers with ``params`` (default: the trained ones; fields scalars or
        ``(n,)``): the observation, the style inputs if the policy takes them, the action mapping with
        each driver's a_max. Inputs as ``Model.acceleration``. In blocks of ``BLOCK_ROWS`` rows, on one BLAS
        thread."""
        p = self.params if params is None else params
        xs = [None if x is None else np.asarray(x, dtype=float) for x in (speed, accel, leader_speed, gap)]
        shapes = {x.shape for x in xs if x is not None} | {getattr(getattr(p, k), "shape", ()) for k in PARAM_FIELDS}
        shapes.discard(())
        shape = shapes.pop() if len(shapes) == 1 else np.broadcast_shapes(*shapes, ())  # the common case, cheaply
        if len(shape) != 1:
            raise ValueError(f"drive takes speeds, accelerations, gaps and parameters of shape (n,) or scalars, "
                             f"which broadcast to shape {shape}")
        n = shape[0]
        out = np.empty(n)
        with one_blas_thread(min(n, CHUNK_ROWS) > self.layers.one_thread_rows):
            if n <= BLOCK_ROWS:
                return self._drive_rows(xs, p, out)
            xs = [None if x is None else np.broadcast_to(x, shape) for x in xs]
            for s, e in chunks(n, BLOCK_ROWS):
                self._drive_rows([None if x is None else x[s:e] for x in xs], param_rows(p, s, e, n), out[s:e])
        return out

    def _drive_rows(self, xs: list, p: RewardParams, out: np.ndarray) -> np.ndarray:
        v, a, vl, g = xs
        if self.kind == "free":
            obs = free_observation(v, a, p)
        else:
            obs = follow_observation(v, a, vl, g, p, self.style.speed_scale or None)
        if self.style:
            rows = out.shape
            g_in = None if g is None else np.broadcast_to(g, rows)
            obs = np.concatenate([obs, self.style.inputs(p, np.broadcast_to(v, rows), g_in)], axis=1)
        u = np.tanh(self.layers.forward(obs, out), out=out)
        np.multiply(u, -np.asarray(p.a_min, dtype=float), out=u)  # action_to_accel, in place
        return np.minimum(u, p.a_max, out=u)

    # -- files -------------------------------------------------------------------------------------------------
    def tensors(self, prefix: str = "") -> dict[str, np.ndarray]:
        out = {}
        for i, (w, b) in enumerate(self.weights):
            out[f"{prefix}layers.{i}.weight"] = np.ascontiguousarray(w, dtype=np.float32)
            out[f"{prefix}layers.{i}.bias"] = np.ascontiguousarray(b, dtype=np.float32)
        return out

    def save(self, path: str | Path) -> None:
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


def arbitrate(a_free: np.ndarray, a_follow: np.ndarray, gap: np.ndarray | None = None, g_max=None,
              out: np.ndarray | None = None) -> np.ndarray:
    """The arbitration of the free and the car-following policy: the smaller of their accelerations (the paper's).

    With ``g_max`` (a style-conditioned pair, ``model.styled.styled_accel_fn``): where no leader is within
    ``g_max`` (``gap >= g_max``) the free policy alone drives, since the car-following policy observes the same
    capped gap whether the leader is 200 m ahead or absent. ``out``: write the minimum there (only without
    ``g_max``). Monotone maps of both inputs commute with it, so it also takes the policies' pre-tanh outputs."""
    acc = np.minimum(a_free, a_follow, out=out)
    if g_max is None:
        return acc
    return np.where(np.asarray(gap) >= g_max, a_free, acc)


SHARED_PARAMS = ("v_des", "a_min", "a_max", "dt")
"""The driver parameters both halves of a model must share."""


def halves_disagree(free: RewardParams, follow: RewardParams) -> str:
    """``"key: free vs follow"`` for the first of ``SHARED_PARAMS`` on which a free and a follow half's drivers
    differ, else ``""``."""
    for key in SHARED_PARAMS:
        if getattr(free, key) != getattr(follow, key):
            return f"{key}: {getattr(free, key)} vs {getattr(follow, key)}"
    return ""


class Model:
    """The arbitrated car-following model: ``a = min(a_free, a_follow)`` (the paper), and, unless
    ``emergency_brake`` is False, the emergency brake of ``sumo_rlcf.core.safety.emergency_brake`` in the minimum."""

    def __init__(self, free: Policy, follow: Policy, name: str = "", meta: dict | None = None, emergency_brake: bool = True) -> None:
        if free.kind != "free" or follow.kind != "follow":
            raise ValueError(f"Model needs a free and a follow policy, got {free.kind!r} and {follow.kind!r}")
        problem = halves_disagree(free.params, follow.params)
        if problem:
            raise ValueError(f"free and follow policies disagree on {problem}")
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
        if np.size(acc) >= BRAKE_SCREEN_ROWS:
            acc, v, vl, g = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (acc, v, vl, g)))
            if acc.ndim == 1:
                return _brake_in_place(acc.copy(), v, vl, g, self.params.a_min)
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
        n = v.shape[0]
        free, follow = self.free.layers, self.follow.layers
        fp = self.follow.params  # v_des, a_min and a_max as the free policy's (checked in __init__)
        out = np.empty(n)
        rows = min(n, BLOCK_ROWS)
        obs, z_free = scratch("obs", rows, FOLLOW_OBS_DIM), scratch("z_free", rows)
        with one_blas_thread(min(n, CHUNK_ROWS) > min(free.one_thread_rows, follow.one_thread_rows)):
            for s, e in chunks(n, BLOCK_ROWS):
                c = e - s
                x = follow_observation_into(obs[:c], v[s:e], a[s:e], vl[s:e], g[s:e], fp)
                zf = free.forward(x[:, :FREE_OBS_DIM], z_free[:c])  # free_observation: the first columns
                acc = follow.forward(x, out[s:e])
                # min(map(tanh(z_free)), map(tanh(z_follow))) as map(tanh(min(z_free, z_follow))): both policies
                # map their action alike (a_min, a_max checked in __init__), and tanh and the map are monotone
                arbitrate(zf, acc, out=acc)
                np.tanh(acc, out=acc)
                np.multiply(acc, -fp.a_min, out=acc)  # action_to_accel, in place
                np.minimum(acc, fp.a_max, out=acc)
                if self.emergency_brake:
                    _brake_in_place(acc, v[s:e], vl[s:e], g[s:e], fp.a_min)
        return out

    def save(self, path: str | Path) -> None:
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


BRAKE_SCREEN_ROWS = 2048
"""From this many rows on, ``_brake_in_place`` first screens for the rows that can brake (below, numpy's cost per
call outweighs what the screen saves)."""


def _brake_in_place(acc: np.ndarray, v: np.ndarray, vl: np.ndarray, g: np.ndarray, a_min: float) -> np.ndarray:
    """``acc = min(acc, emergency_brake(g, v, vl, a_min))`` for arrays ``(n,)``, the brake evaluated only on the
    rows where it can fire.

    The brake fires where ``required_deceleration`` reaches the trigger ``D``: where its closing term does,
    ``max(v - v_l, 0)^2 >= 2 D g'``, or its stopping term, ``v^2 >= 2 D (g' + v_l^2 / (2 b))`` (``g'`` the gap less
    the margin, at least 1 mm; ``b = -a_min``). These two tests, with ``D`` lowered by 1e-9 against rounding, pick
    the candidates; no leader (gap inf) is none. The candidates (rare in traffic: cut-ins, fast approaches, standing
    leaders close ahead) get ``emergency_brake`` itself, so the result is the same to the bit."""
    if acc.size < BRAKE_SCREEN_ROWS:
        return np.minimum(acc, emergency_brake(g, v, vl, a_min, EMERGENCY_TRIGGER_MPS2, EMERGENCY_MARGIN_M), out=acc)
    d2 = 2.0 * EMERGENCY_TRIGGER_MPS2 * (1.0 - 1e-9)
    room = np.subtract(g, EMERGENCY_MARGIN_M, out=scratch("brake_room", acc.size))
    np.maximum(room, 1e-3, out=room)
    np.multiply(room, d2, out=room)
    closing = np.subtract(v, vl, out=scratch("brake_closing", acc.size))
    np.maximum(closing, 0.0, out=closing)
    np.multiply(closing, closing, out=closing)
    can = np.greater_equal(closing, room, out=scratch("brake_can", acc.size, dtype=bool))
    stopping = np.multiply(vl, vl, out=closing)
    np.multiply(stopping, d2 / (2.0 * -a_min), out=stopping)
    np.add(stopping, room, out=stopping)
    np.multiply(v, v, out=room)
    can |= room >= stopping
    k = np.count_nonzero(can)
    if k == 0:
        return acc
    if 8 * k > acc.size:  # many: all rows, rather than a gather and a scatter
        return np.minimum(acc, emergency_brake(g, v, vl, a_min, EMERGENCY_TRIGGER_MPS2, EMERGENCY_MARGIN_M), out=acc)
    idx = np.flatnonzero(can)
    acc[idx] = np.minimum(acc[idx], emergency_brake(g[idx], v[idx], vl[idx], a_min, EMERGENCY_TRIGGER_MPS2,
                                                    EMERGENCY_MARGIN_M))
    return acc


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
    """Cap BLAS threads process-wide, for the other numpy work of a process sharing its cores (training runs,
    parallel workers). The model API needs no cap: its products run on one thread (``one_blas_thread``)."""
    threadpool_limits(n)


_blas_lock = threading.Lock()
_blas_libraries: list | None = None
_blas_users = 0
_blas_saved: list = []


def _blas_after_fork() -> None:
    global _blas_lock, _blas_users, _blas_saved
    _blas_lock, _blas_users, _blas_saved = threading.Lock(), 0, []


os.register_at_fork(after_in_child=_blas_after_fork)


def _blas_controllers() -> list:
    global _blas_libraries
    if _blas_libraries is None:
        try:
            _blas_libraries = [c for c in ThreadpoolController().lib_controllers if c.user_api == "blas"]
        except Exception:  # no threadpoolctl, or a library it cannot drive: products as BLAS threads them
            _blas_libraries = []
    return _blas_libraries


class one_blas_thread:  # noqa: N801 - used as a function, ``with one_blas_thread(): ...``
    """BLAS on one thread inside, restored after (``active`` False: nothing changes).

    The policies' products are small, ``(n, 4) @ (4, 32)``, ``(n, 32) @ (32, 32)``: on several threads BLAS spends
    more on starting and joining them than on the arithmetic, and on cores other work holds it waits for them. The
    cap is process-wide while it holds, so BLAS calls of other Python threads in that time run on one thread too;
    overlapping uses (threads) share one cap, restored when the last ends. Costs about 10 us."""

    __slots__ = ("active",)

    def __init__(self, active: bool = True) -> None:
        self.active = bool(active) and bool(_blas_controllers())

    def __enter__(self) -> None:
        global _blas_users, _blas_saved
        if self.active:
            with _blas_lock:
                if _blas_users == 0:
                    _blas_saved = [(c, k) for c in _blas_libraries if (k := c.get_num_threads()) not in (None, 1)]
                    for c, _ in _blas_saved:
                        c.set_num_threads(1)
                _blas_users += 1

    def __exit__(self, *exc) -> None:
        global _blas_users, _blas_saved
        if self.active:
            with _blas_lock:
                _blas_users -= 1
                if _blas_users == 0:
                    for c, k in _blas_saved:
                        c.set_num_threads(k)
                    _blas_saved = []


PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(RewardParams))


def param_rows(p: RewardParams, start: int, stop: int, n: int) -> RewardParams:
    """``p`` for the drivers ``start:stop`` of ``n``: its ``(n,)`` array fields cut to those rows, the rest as they
    are. Not validated again (rows of valid arrays are valid)."""
    cut = {k: x[start:stop] for k in PARAM_FIELDS if getattr(x := getattr(p, k), "shape", ()) == (n,)}
    if not cut:
        return p
    q = copy.copy(p)
    for k, x in cut.items():
        object.__setattr__(q, k, x)
    return q


