"""Which vehicles the RL policies drive, with which model, and the per-step command.

Selection, the SUMO-native way: a vType carrying ``<param key="rlcf.policy"
value="NAME_OR_PATH"/>`` (a shipped model name such as ``default``, ``T1.0``,
``T2.0``, or a ``.safetensors`` path relative to the ``.sumocfg``'s folder),
plus every vType, vTypeDistribution, vehicle or flow named with
``--control``. ``--policy`` overrides the model of every selected vehicle;
without it, ``--control`` selections get ``default``.

A style-conditioned model (``rlcf.policy="styled"``) takes each vehicle's driver
style from its vType, the SUMO way (:func:`vtype_style`): ``tau`` -> T,
``minGap`` -> g_min, ``decel`` -> b_comf, ``desiredMaxSpeed`` (else ``maxSpeed``)
-> v_des, ``accel`` -> a_max; a ``<param key="rlcf.T" .../>`` (``rlcf.g_min``,
``rlcf.b_comf``, ``rlcf.v_des``, ``rlcf.a_max``) on the vType or on the vehicle
/ flow overrides it. An attribute the vType does not set takes the model's
Table 3 default, not SUMO's default (which describes SUMO's Krauss driver).

No SUMO calls here: the command is a pure function of arrays.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sumo_rlcf.core.reward import RewardParams
from sumo_rlcf.model.policy import Model
from sumo_rlcf.model.registry import load_model
from sumo_rlcf.sumo.obstacles import close_stop_accel, min_over_constraints
from sumo_rlcf.sumo.scenario import DEFAULT_VTYPE, POLICY_KEY, Scenario, ScenarioError, VType

DEFAULT_POLICY = "default"
IDM_SUFFIX = "@rlcf_idm"
"""vType id suffix of the IDM stand-ins of controlled vTypes (``--compare-idm``)."""
IDM_DELTA = 4.0
MIN_MODEL_GAP_M = 1e-6
"""Gap handed to the model when vehicles overlap (as the internal environment does)."""


@dataclass(frozen=True)
class Selection:
    """Controlled vehicles and their policy (a shipped name or an absolute path)."""

    by_type: dict[str, str]
    """vType id -> policy."""
    by_vehicle: dict[str, str]
    """Vehicle or flow id -> policy (vehicles named with ``--control``)."""

    def policy_for(self, vehicle: str, vtype: str) -> str | None:
        """The policy that drives this vehicle, or ``None`` (SUMO drives it)."""
        if vehicle in self.by_vehicle:
            return self.by_vehicle[vehicle]
        flow = vehicle.rpartition(".")[0]
        if flow and flow in self.by_vehicle:
            return self.by_vehicle[flow]
        return self.by_type.get(vtype)

    def policies(self) -> list[str]:
        return sorted(set(self.by_type.values()) | set(self.by_vehicle.values()))

    def types(self, scenario: Scenario) -> dict[str, str]:
        """Every vType a controlled vehicle can have -> its policy (for the IDM stand-ins)."""
        out = dict(self.by_type)
        for name, pol in self.by_vehicle.items():
            t = scenario.vehicles.get(name) or scenario.flows.get(name)
            for member in scenario.member_types(t):
                out.setdefault(member, pol)
        return out


def in_rl_share(vehicle: str, share_pct: float, seed: int) -> bool:
    """Whether a selected vehicle is among the ``share_pct`` % that the policy drives (``--rl-share``).

    A stable draw per vehicle id and seed, the same in the RL and the IDM run
    and on every machine; the other selected vehicles keep their vType's own
    SUMO model.
    """
    if share_pct >= 100.0:
        return True
    if share_pct <= 0.0:
        return False
    digest = hashlib.blake2b(f"{seed}:{vehicle}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big") / 2.0**64 < share_pct / 100.0


def resolve_policy(value: str, base_dir: Path) -> str:
    """A shipped model name stays a name; anything that looks like a file becomes an absolute path."""
    text = value.strip()
    path = Path(text)
    if text.endswith(".safetensors") or "/" in text or "\\" in text:
        return str((base_dir / path).resolve() if not path.is_absolute() else path)
    return text


def select(scenario: Scenario, control: tuple[str, ...] = (), policy: str | None = None) -> Selection:
    """Resolve the selection; raises :class:`ScenarioError` when nothing or something unknown is named."""
    by_type: dict[str, str] = {}
    by_vehicle: dict[str, str] = {}
    for vt in scenario.vtypes.values():
        if POLICY_KEY in vt.params:
            if not vt.params[POLICY_KEY].strip():
                raise ScenarioError(f"{vt.file}: vType {vt.id!r} has an empty {POLICY_KEY} param")
            by_type[vt.id] = policy or resolve_policy(vt.params[POLICY_KEY], scenario.folder)
    for name in control:
        pol = policy or DEFAULT_POLICY
        if name in scenario.vtypes or name in scenario.distributions or name == DEFAULT_VTYPE:
            for member in scenario.member_types(name):
                by_type.setdefault(member, pol)
        elif name in scenario.vehicles or name in scenario.flows:
            by_vehicle[name] = pol
        else:
            raise ScenarioError(
                f"--control {name!r}: no vType, vTypeDistribution, vehicle or flow of that id in {scenario.path.name}'s files"
            )
    if not by_type and not by_vehicle:
        raise ScenarioError(
            f"{scenario.path.name}: no vehicle selected for RL control: give a vType "
            f'<param key="{POLICY_KEY}" value="default"/> or name vTypes / vehicles with --control'
        )
    if not by_vehicle and not (set(by_type) & scenario.used_types()):
        raise ScenarioError(
            f"{scenario.path.name}: vType(s) {sorted(by_type)} are selected for RL control but no vehicle or flow uses them"
        )
    return Selection(by_type, by_vehicle)


def load_policies(selection: Selection) -> dict[str, Model]:
    """Load every model the selection names once; raises :class:`ScenarioError` naming the one that fails."""
    models = {}
    for name in selection.policies():
        try:
            models[name] = load_model(name)
        except ValueError as exc:
            msg = str(exc)
            raise ScenarioError(msg if name in msg else f"policy {name!r}: {msg}") from None
        if abs(models[name].params.dt - 0.1) > 1e-9:
            raise ScenarioError(f"policy {name!r} was trained with dt={models[name].params.dt} s; SUMO runs at 0.1 s")
    return models


def next_speeds(
    model: Model,
    speed_mps: np.ndarray,
    accel_mps2: np.ndarray,
    leader_speed_mps: np.ndarray,
    gap_m: np.ndarray,
    dt_s: float,
    style: dict[str, np.ndarray] | None = None,
    obstacles: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Speeds (m/s) to set for the next step: ``max(0, v + a dt)`` with the model's arbitrated ``a``.

    ``gap_m`` bumper-to-bumper, ``inf`` for no leader; overlapping vehicles
    (gap <= 0, a collision already counted) are shown a tiny positive gap.
    ``style``: per-vehicle style arrays for a style-conditioned model.
    ``obstacles``: ``(rows, gap m, speed m/s)``, more leaders of vehicle ``rows[j]`` (stop lines, speed limits,
    stops, ``sumo_rlcf.sumo.obstacles``); each vehicle takes the minimum acceleration over all its leaders,
    all evaluated in one batch; a standing one met inside the standstill gap also through
    :func:`~sumo_rlcf.sumo.obstacles.close_stop_accel` (with the emergency brake on).
    """
    v, a, vl, g = speed_mps, accel_mps2, leader_speed_mps, gap_m
    n = v.shape[0]
    rows = obstacles[0] if obstacles is not None else np.zeros(0, dtype=int)
    if rows.size:
        v, a = np.concatenate([v, v[rows]]), np.concatenate([a, a[rows]])
        vl, g = np.concatenate([vl, obstacles[2]]), np.concatenate([g, obstacles[1]])
        if style:
            style = {k: np.concatenate([x, x[rows]]) for k, x in style.items()}
    gap = np.where(g > 0, g, MIN_MODEL_GAP_M)
    if style:
        acc = model.acceleration(v, a, vl, gap, style=style)
    else:
        acc = model.acceleration(v, a, vl, gap)
    if rows.size and getattr(model, "emergency_brake", True):
        # a standing obstacle met inside the standstill gap: braked for as hard as the stop needs, not at a_min
        p = model.params
        g_min = style["g_min"][n:] if style and "g_min" in style else p.g_min
        b_comf = style["b_comf"][n:] if style and "b_comf" in style else p.b_comf
        acc[n:] = np.minimum(acc[n:], close_stop_accel(g[n:], v[n:], vl[n:], g_min, b_comf, p.a_min))
    acc = min_over_constraints(n, acc[:n], rows, acc[n:])
    return np.maximum(speed_mps + acc * dt_s, 0.0)


STYLE_ATTRS = {"T": ("tau",), "g_min": ("minGap",), "b_comf": ("decel",), "v_des": ("desiredMaxSpeed", "maxSpeed"), "a_max": ("accel",),
               "gap_sd_frac": (), "j_comf": ()}
"""Style parameter -> the vType attributes it is read from (first one set wins); the gap tolerance and the
comfortable jerk have no SUMO attribute, only their ``rlcf.gap_sd_frac`` / ``rlcf.j_comf`` params."""


def is_styled(model: Model) -> bool:
    return bool(getattr(model, "style", None))


def vtype_style(model: Model, vtype: VType | None, overrides: dict[str, str] | None = None, owner: str = "") -> dict[str, float]:
    """The driver style of a vType for a style-conditioned model: its attributes, then its ``rlcf.*``
    params, then ``overrides`` (a vehicle's or flow's params). Parameters it leaves unset take the
    model's Table 3 defaults. Raises :class:`ScenarioError` naming the vType for non-numbers and
    values outside the model's trained range."""
    owner = owner or (f"vType {vtype.id!r}" if vtype is not None else "the default vType")
    out: dict[str, float] = {}
    for k in model.style.names:
        sources = [(a, (vtype.attrib if vtype else {}).get(a)) for a in STYLE_ATTRS[k]]
        sources += [(f"rlcf.{k}", (vtype.params if vtype else {}).get(f"rlcf.{k}")), (f"rlcf.{k}", (overrides or {}).get(f"rlcf.{k}"))]
        for name, text in sources:
            if text is None or (name.startswith("rlcf.") is False and k in out):
                continue
            try:
                out[k] = float(text)
            except ValueError:
                raise ScenarioError(f"{owner}: {name}={text!r} is not a number") from None
    try:
        model.style_params(None, **out)
    except ValueError as exc:
        raise ScenarioError(f"{owner}: {exc}") from None
    return {k: out.get(k, float(getattr(model.params, k))) for k in model.style.names}


def vtype_styles(scenario: Scenario, selection: Selection, models: dict[str, Model]) -> dict[str, dict[str, float]]:
    """vType id -> style for every vType a style-conditioned model drives (checked before SUMO starts);
    vehicle- and flow-level ``rlcf.*`` overrides are checked against each of their vTypes too."""
    out = {}
    for vtype, pol in selection.types(scenario).items():
        if is_styled(models[pol]):
            out[vtype] = vtype_style(models[pol], scenario.vtypes.get(vtype))
    for name, params in scenario.vehicle_params.items():
        if not any(k.startswith("rlcf.") and k[5:] in STYLE_ATTRS for k in params):
            continue
        t = scenario.vehicles.get(name) or scenario.flows.get(name) or DEFAULT_VTYPE
        for member in scenario.member_types(t):
            pol = selection.policy_for(name, member)
            if pol is not None and is_styled(models[pol]):
                vtype_style(models[pol], scenario.vtypes.get(member), params, f"vehicle/flow {name!r} (vType {member!r})")
    return out


def idm_params(params: RewardParams) -> dict[str, str]:
    """SUMO IDM vType attributes equal to the model's driver parameters."""
    return {
        "carFollowModel": "IDM",
        "accel": repr(params.a_max),
        "decel": repr(params.b_comf),
        "tau": repr(params.T),
        "minGap": repr(params.g_min),
        "maxSpeed": repr(params.v_des),
        "delta": repr(IDM_DELTA),
        "speedFactor": "1",
        "speedDev": "0",
    }


# attributes of the original vType that describe another car-following model and must not be copied
_CF_ATTRS = {
    "carFollowModel",
    "sigma",
    "tau",
    "accel",
    "decel",
    "minGap",
    "maxSpeed",
    "desiredMaxSpeed",
    "delta",
    "stepping",
    "speedFactor",
    "speedDev",
    "id",
}


def idm_vtypes_xml(types: dict[str, str], scenario: Scenario, models: dict[str, Model],
                   styles: dict[str, dict[str, float]] | None = None) -> str:
    """An additional file defining ``<vType id="ORIG@rlcf_idm" carFollowModel="IDM" .../>`` per controlled vType.

    Length, vClass, colour and the rest are copied from the original vType;
    the car-following attributes come from the model (:func:`idm_params`),
    for a style-conditioned model from the vType's style (``styles``).
    """
    root = ET.Element("additional")
    for vtype, pol in sorted(types.items()):
        orig: VType | None = scenario.vtypes.get(vtype)
        attrib = {k: v for k, v in (orig.attrib if orig else {}).items() if k not in _CF_ATTRS}
        params = models[pol].params
        if styles and vtype in styles:
            params = models[pol].style_params(None, **styles[vtype])
        attrib = {"id": vtype + IDM_SUFFIX, **attrib, **idm_params(params)}
        el = ET.SubElement(root, "vType", attrib)
        for key, val in (orig.params if orig else {}).items():
            if not key.startswith("rlcf."):
                ET.SubElement(el, "param", {"key": key, "value": val})
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


VTYPE_ATTRS = {k: attrs[-1] for k, attrs in STYLE_ATTRS.items() if attrs}
"""Style parameter -> the SUMO vType attribute written for it: the last of those ``sumo_rlcf.sumo.control`` reads
(``maxSpeed`` for v_des); a style parameter without one is written as its ``rlcf.*`` param."""


def vtype_snippet(style: dict[str, float], vtype_id: str = "rlcf_calibrated", policy: str = "styled") -> str:
    """A SUMO ``<vType>`` that drives with the styled policy and the given style."""
    attrib = {"id": vtype_id, **{VTYPE_ATTRS[k]: f"{v:.4g}" for k, v in style.items() if k in VTYPE_ATTRS}}
    el = ET.Element("vType", attrib)
    ET.SubElement(el, "param", {"key": "rlcf.policy", "value": policy})
    for k, v in style.items():  # style inputs without a SUMO attribute (the gap tolerance): rlcf.* params
        if k not in VTYPE_ATTRS:
            ET.SubElement(el, "param", {"key": f"rlcf.{k}", "value": f"{v:.4g}"})
    root = ET.Element("additional")
    root.append(el)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"
