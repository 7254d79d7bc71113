"""Reading a ``.sumocfg`` and the files it names, before SUMO starts.

Checked here so that bad input fails at once with a one-line message, before
any output is written: the config, network, route and additional files must
exist and be well-formed XML; vTypes, vehicles, flows, their ``rlcf.*``
params and the induction loops are collected for the controller. SUMO itself
still checks the semantics (unknown edges, ...) when it loads them.
"""

from __future__ import annotations

import gzip
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

POLICY_KEY = "rlcf.policy"
PROFILE_KEY = "rlcf.speed_profile"
DEFAULT_VTYPE = "DEFAULT_VEHTYPE"
VEHICLE_TAGS = ("vehicle", "trip", "flow")
LOOP_TAGS = ("inductionLoop", "e1Detector")


class ScenarioError(ValueError):
    """A scenario that cannot run; the message says which file and what is wrong."""


@dataclass
class VType:
    id: str
    attrib: dict[str, str]
    """The ``<vType>`` element's XML attributes."""
    params: dict[str, str]
    """Its ``<param key= value=/>`` children."""
    file: Path


@dataclass
class Scenario:
    """A parsed ``.sumocfg`` with everything the controller needs to know up front."""

    path: Path
    net_file: Path
    route_files: list[Path]
    additional_files: list[Path]
    begin_s: float
    end_s: float | None
    """``None``: the config sets no end."""
    step_length_s: float | None
    """As the config says (``None``: not set); the run forces 0.1 s."""
    ballistic: bool | None
    """As the config says; the run forces the ballistic update."""
    time_to_teleport_s: float | None
    check_junctions: bool | None = None
    """The config's ``collision.check-junctions`` (``None``: not set; runs then check junctions)."""
    yellow_min_decel: float = 3.0
    """The config's ``tls.yellow.min-decel`` (SUMO's default 3 m/s^2): drivers stop at yellow if they can with this."""
    gui_only: tuple[str, ...] = ()
    """The options of the config's ``<gui_only>`` section (e.g. ``osg-view``), which the headless ``sumo`` refuses."""
    vtypes: dict[str, VType] = field(default_factory=dict)
    distributions: dict[str, list[str]] = field(default_factory=dict)
    """vTypeDistribution id -> member vType ids."""
    vehicles: dict[str, str] = field(default_factory=dict)
    """Vehicle / trip id -> vType (or distribution) id."""
    flows: dict[str, str] = field(default_factory=dict)
    """Flow id -> vType (or distribution) id; its vehicles are ``FLOW.N``."""
    vehicle_params: dict[str, dict[str, str]] = field(default_factory=dict)
    """Vehicle or flow id -> its ``<param>`` children."""
    loops: list[str] = field(default_factory=list)
    """Induction loop ids."""
    unregulated_junctions: int = 0
    """Junctions of type ``unregulated`` (no right-of-way logic: libsumo's getJunctionFoes crashes on them)."""
    unsupported: dict[str, int] = field(default_factory=dict)
    """Network features the RL drivers do not obey yet -> how many the network has (each a warning)."""

    @property
    def folder(self) -> Path:
        return self.path.parent

    @property
    def name(self) -> str:
        return self.path.stem

    def member_types(self, type_or_dist: str) -> list[str]:
        """vType ids a vehicle of this type attribute can have."""
        return self.distributions.get(type_or_dist, [type_or_dist])

    def used_types(self) -> set[str]:
        """vType ids some vehicle or flow in the files can have."""
        out: set[str] = set()
        for t in (*self.vehicles.values(), *self.flows.values()):
            out.update(self.member_types(t))
        return out


def load_scenario(path: str | Path) -> Scenario:
    """Parse and check a ``.sumocfg`` and the files it names; raises :class:`ScenarioError`."""
    cfg = Path(path)
    if cfg.suffix != ".sumocfg" and not cfg.name.endswith(".sumocfg.xml"):
        raise ScenarioError(f"{cfg}: not a .sumocfg file")
    root = _parse(cfg, "SUMO config")
    if root.tag not in ("configuration", "sumoConfiguration"):
        raise ScenarioError(f"{cfg}: root element <{root.tag}> is not <configuration>")
    opts = {el.tag: el.get("value", "") for el in root.iter() if el is not root and "value" in el.attrib}
    base = cfg.resolve().parent

    def files(key: str) -> list[Path]:
        return _paths(opts.get(key, ""), base)

    nets = files("net-file")
    if len(nets) != 1:
        raise ScenarioError(f"{cfg}: needs exactly one <net-file value=.../>, found {len(nets)}")
    sc = Scenario(
        path=cfg.resolve(),
        net_file=nets[0],
        route_files=files("route-files"),
        additional_files=files("additional-files"),
        begin_s=_number(cfg, opts, "begin", 0.0),
        end_s=_number(cfg, opts, "end", None),
        step_length_s=_number(cfg, opts, "step-length", None),
        ballistic=_bool(cfg, opts, "step-method.ballistic"),
        time_to_teleport_s=_number(cfg, opts, "time-to-teleport", None),
        check_junctions=_bool(cfg, opts, "collision.check-junctions"),
        yellow_min_decel=_number(cfg, opts, "tls.yellow.min-decel", 3.0),
        gui_only=tuple(el.tag for sec in root.iter("gui_only") for el in sec),
    )
    if sc.end_s is not None and sc.end_s <= sc.begin_s:
        raise ScenarioError(f"{cfg}: end {sc.end_s} s is not after begin {sc.begin_s} s")
    for el, depth in _stream(sc.net_file, "network", cfg):
        if depth == -1 and el.tag != "net":
            raise ScenarioError(f"network file {sc.net_file}: root element <{el.tag}> is not <net>")
        if depth == 1:
            if el.tag == "junction" and el.get("type") == "unregulated":
                sc.unregulated_junctions += 1
            feature = _unsupported(el)
            if feature:
                sc.unsupported[feature] = sc.unsupported.get(feature, 0) + 1
    if opts.get("lateral-resolution", "") not in ("", "-1"):
        sc.unsupported["the sublane model (lateral-resolution)"] = 1
    for f in sc.additional_files + sc.route_files:
        _collect(sc, f, cfg)
    for dist, members in sc.distributions.items():
        missing = [m for m in members if m not in sc.vtypes]
        if missing:
            raise ScenarioError(f"vTypeDistribution {dist!r} refers to unknown vType(s) {missing}")
    return sc


def headless_config(sc: Scenario, file_options: frozenset[str]) -> str:
    """The scenario's config without its ``<gui_only>`` section, for a headless run from another folder: the
    values of ``file_options`` (SUMO's file-valued options) made absolute against the config's own folder, so
    inputs and outputs stay where the original config puts them."""
    root = _parse(sc.path, "SUMO config")
    for sec in list(root):
        if sec.tag == "gui_only":
            root.remove(sec)
    base = sc.path.parent
    for el in root.iter():
        if el.tag in file_options and el.get("value"):
            el.set("value", ",".join(map(str, _paths(el.get("value"), base))))
    return ET.tostring(root, encoding="unicode")


def _paths(value: str, base: Path) -> list[Path]:
    """The paths of a file option's value (comma- or space-separated), relative ones against ``base``."""
    return [Path(p) if Path(p).is_absolute() else base / p for p in re.split(r"[,\s]+", value) if p]


def _missing(path: Path, what: str, cfg: Path | None) -> ScenarioError:
    ref = f" (named in {cfg})" if cfg else ""
    readme = cfg.parent / "README.md" if cfg else None
    hint = f"; see {readme}" if readme is not None and readme.is_file() else ""
    return ScenarioError(f"{what} file {path} does not exist{ref}{hint}")


def _parse(path: Path, what: str, cfg: Path | None = None) -> ET.Element:
    """The whole tree of a small file (the config)."""
    if not path.is_file():
        raise _missing(path, what, cfg)
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ScenarioError(f"{what} file {path} is not well-formed XML: {exc}") from None


def _stream(path: Path, what: str, cfg: Path | None = None):
    """``(element, depth)`` at each element's end, streaming: a city network or a day of routes never sits in
    memory whole (children of the root are cleared once handled). The root comes first, as ``(root, -1)``."""
    if not path.is_file():
        raise _missing(path, what, cfg)
    depth = 0
    try:
        for event, el in ET.iterparse(_open(path), events=("start", "end")):
            if event == "start":
                if depth == 0:
                    yield el, -1
                depth += 1
                continue
            depth -= 1
            yield el, depth
            if depth == 1:
                el.clear()
    except ET.ParseError as exc:
        raise ScenarioError(f"{what} file {path} is not well-formed XML: {exc}") from None


def _open(path: Path):
    """A file for reading, gzip-compressed ones (``.gz``, as SUMO reads them) unpacked on the fly."""
    return gzip.open(path, "rb") if path.suffix == ".gz" else open(path, "rb")


def _number(cfg: Path, opts: dict, key: str, default):
    if key not in opts or opts[key] == "":
        return default
    try:
        return float(opts[key])
    except ValueError:
        raise ScenarioError(f"{cfg}: <{key} value={opts[key]!r}/> is not a number (give seconds)") from None


def _bool(cfg: Path, opts: dict, key: str) -> bool | None:
    if key not in opts:
        return None
    val = opts[key].strip().lower()
    if val in ("true", "1", "yes", "on", "x"):
        return True
    if val in ("false", "0", "no", "off", "-"):
        return False
    raise ScenarioError(f"{cfg}: <{key} value={opts[key]!r}/> is not a boolean")


UNSUPPORTED_JUNCTIONS = {
    "rail_crossing": "rail crossings (RL vehicles do not stop for trains)",
    "rail_signal": "rail signals",
}


def _unsupported(el: ET.Element) -> str | None:
    """The unsupported feature a top-level network element is, if any."""
    if el.tag == "junction":
        return UNSUPPORTED_JUNCTIONS.get(el.get("type", ""))
    if el.tag == "edge" and el.get("function") == "crossing":
        return "pedestrian crossings (RL drivers see pedestrians only through SUMO's link state; not tested)"
    return None


def _params(el: ET.Element) -> dict[str, str]:
    return {p.get("key", ""): p.get("value", "") for p in el.findall("param")}


def _collect(sc: Scenario, path: Path, cfg: Path) -> None:
    for el, depth in _stream(path, "route" if path in sc.route_files else "additional", cfg):
        tag = el.tag
        if depth == -1:
            continue
        if tag == "vType":
            vid = el.get("id")
            if not vid:
                raise ScenarioError(f"{path}: a <vType> has no id")
            sc.vtypes[vid] = VType(vid, dict(el.attrib), _params(el), path)
        elif tag == "vTypeDistribution":
            did = el.get("id", "")
            members = [v.get("id", "") for v in el.findall("vType")]
            members += el.get("vTypes", "").split()
            sc.distributions[did] = members
        elif tag in VEHICLE_TAGS:
            vid = el.get("id")
            if not vid:
                raise ScenarioError(f"{path}: a <{tag}> has no id")
            (sc.flows if tag == "flow" else sc.vehicles)[vid] = el.get("type", DEFAULT_VTYPE)
            params = _params(el)
            if params:
                sc.vehicle_params[vid] = params
        elif tag in LOOP_TAGS:
            sc.loops.append(el.get("id", ""))
