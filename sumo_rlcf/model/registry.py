"""The models shipped inside the package (``sumo_rlcf/models/*.safetensors``) and loading a model by name, path
or ``NAME:KEY=VALUE`` spec: a plain ``Model``, or a ``StyledModel`` where the car-following policy takes a style."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from sumo_rlcf.model.policy import KINDS, MODEL_FORMAT, POLICY_FORMAT, Model, Policy, _read, load_policy
from sumo_rlcf.model.styled import FixedStyle, StyledModel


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

        cls = StyledModel
    return cls(free, follow, name=meta.get("name", path.stem), meta=extra)


def parse_model_spec(text: str):
    """A model by name or path, optionally with a style: ``NAME[:KEY=VALUE[:KEY=VALUE...]]``, e.g. ``styled:T=1.0``
    (a ``FixedStyle``). ``ValueError`` naming the problem for an unknown model, a style given to a model that
    takes none, a malformed or unknown key, a non-number, or a value outside the trained range."""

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


KIND_WORDS = {"free": "free-driving", "follow": "car-following"}


def load_kind_policy(path: str | Path, kind: str) -> Policy:
    """A policy of ``kind`` (``"free"`` or ``"follow"``) from a policy file or from that half of a model (file or
    shipped name)."""
    p = Path(path)
    if p.is_file():
        try:
            pol = load_policy(p)
        except ValueError:
            return getattr(load_model(p), kind)
        if pol.kind != kind:
            raise ValueError(f"{p} holds a {pol.kind} policy, not a {KIND_WORDS[kind]} one")
        return pol
    return getattr(load_model(str(path)), kind)


def load_free_policy(path: str | Path) -> Policy:
    """A free-driving policy from a policy file or from the free half of a model (file or shipped name)."""
    return load_kind_policy(path, "free")
