"""The one module that talks to SUMO: libsumo (or traci for ``--gui``) behind plain Python.

SUMO's camelCase API stays in here. Every wrapped call says what it returns
and in which unit; batched helpers take a sequence of vehicle ids and return
numpy arrays in SI units (m, m/s, m/s^2, s). SUMO is found through the pip
packages (``eclipse-sumo``: ``sumo.SUMO_HOME``; ``libsumo``), never through a
``SUMO_HOME`` environment variable.

Semantics worth knowing (SUMO 1.28):

* ``vehicle.getLeader(id, dist)`` returns ``(leader_id, gap)`` where ``gap`` is
  measured from the ego's front *plus its minGap* to the leader's back, i.e.
  bumper-to-bumper gap minus the ego's minGap; ``None`` (legacy) or
  ``('', -1)`` (after ``setLegacyGetLeader(False)``) when there is no leader.
  ``dist`` is the minimum look-ahead: a leader further away may still be
  returned. :meth:`Simulation.leaders` turns this into bumper-to-bumper gaps.
* ``vehicle.getAcceleration`` is ``(v_t - v_{t-dt}) / dt`` under the ballistic
  update: the realized acceleration the model observes.
* ``vehicle.setSpeed(id, v)`` with speed mode 32 (safe-speed, acceleration,
  deceleration, right-of-way and red-light checks off) makes the vehicle drive
  at exactly ``v`` over the next step; ``v = -1`` hands control back to SUMO.
* ``simulation.getCollisions()`` lists every colliding pair in every step the
  overlap lasts (with ``--collision.action warn``), so new events are the pairs
  that were not colliding the step before.
* Teleporting vehicles leave ``vehicle.getIDList()`` between
  ``getStartingTeleportIDList()`` and ``getEndingTeleportIDList()``.
"""

from __future__ import annotations

import contextlib
import re
import shutil
from itertools import repeat
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Self

import numpy as np

SPEED_MODE_ALL_CHECKS_OFF = 32
"""Speed mode bit 5 only: no safe-speed, acceleration, deceleration, right-of-way or red-light checks."""
SPEED_MODE_DEFAULT = 31
"""SUMO's default speed mode (all checks on)."""


class SumoError(RuntimeError):
    """SUMO refused to start or failed while running; the message is SUMO's own."""


def sumo_binary(name: str = "sumo") -> str:
    """Path of a SUMO executable (``sumo``, ``sumo-gui``, ``netconvert``) from the pip packages.

    Looks in ``sumo.SUMO_HOME/bin`` (package ``eclipse-sumo``) first, then on PATH.
    """
    try:
        import sumo  # the eclipse-sumo package (not this subpackage), asked only for its binaries' folder

        candidate = Path(sumo.SUMO_HOME) / "bin" / name
        if candidate.is_file():
            return str(candidate)
    except ImportError:
        pass
    found = shutil.which(name)
    if found is None:
        raise SumoError(f"SUMO executable {name!r} not found: install the pip package eclipse-sumo (see README)")
    return found


def sumo_file_options() -> frozenset[str]:
    """SUMO's file-valued options (``fileOptionType`` in the config schema of the eclipse-sumo package)."""
    try:
        import sumo  # the eclipse-sumo package, asked only for its data folder

        xsd = Path(sumo.SUMO_HOME) / "data" / "xsd" / "types" / "sumoConfigurationType.xsd"
        text = xsd.read_text()
    except (ImportError, OSError) as exc:
        raise SumoError(f"SUMO's config schema not found ({exc}): install the pip package eclipse-sumo (see README)") from None
    return frozenset(re.findall(r'<xsd:element name="([^"]+)" type="fileOptionType"', text))


def _api(gui: bool):
    """The TraCI API module (libsumo, or traci for sumo-gui) and the exceptions it raises."""
    if gui:
        import traci  # only for sumo-gui: the pure-Python client is slower and not needed otherwise

        return traci, (traci.TraCIException, traci.FatalTraCIError)
    import libsumo  # loaded with the first simulation, so the modules above it import without SUMO's library

    return libsumo, (libsumo.TraCIException, libsumo.FatalTraCIError)


@dataclass(frozen=True)
class Collision:
    """One colliding pair in one step."""

    collider: str
    """The vehicle that drove into the other (SUMO's ``collider``)."""
    victim: str
    type: str
    """SUMO's collision type, e.g. ``'collision'`` (rear-end on a lane) or ``'swap'``."""
    lane: str
    pos_m: float
    """Lane position of the collision, m."""


class Simulation:
    """One running SUMO simulation (libsumo is a singleton: one per process).

    ``args`` are SUMO command-line arguments without the binary name.
    """

    def __init__(self, args: Sequence[str], gui: bool = False) -> None:
        self._gui = gui
        self._t, self._errors = _api(gui)
        binary = sumo_binary("sumo-gui" if gui else "sumo")
        try:
            self._t.start([binary, *args], **({"numRetries": 2} if gui else {}))
        except self._errors as exc:
            raise SumoError(str(exc) or type(exc).__name__) from None
        self._closed = False
        v = self._t.vehicle
        # Called for every vehicle every step: bind them once, and with libsumo take SWIG's raw
        # functions, skipping a Python wrapper frame each (the raw getLeader returns ('', -1) for none).
        raw = getattr(self._t, "_libsumo", None)

        def fast(name: str, wrapper):
            return getattr(raw, f"vehicle_{name}", wrapper) if raw is not None else wrapper

        self._get_speed = fast("getSpeed", v.getSpeed)
        self._get_accel = fast("getAcceleration", v.getAcceleration)
        self._get_leader = fast("getLeader", v.getLeader)
        self._get_lane = fast("getLaneID", v.getLaneID)
        self._get_lane_pos = fast("getLanePosition", v.getLanePosition)
        self._set_speed = fast("setSpeed", v.setSpeed)
        self._next_links = fast("getNextLinks", v.getNextLinks)
        self._lane_cache: dict[str, tuple[float, float]] = {}
        self._succ_cache: dict[str, frozenset[str]] = {}
        self._via_cache: dict[str, tuple[str, ...]] = {}
        self._next_cache: dict[str, str] = {}
        self._foes_cache: dict[str, tuple[str, ...]] = {}
        self._shape_cache: dict[str, tuple[tuple[float, float], ...]] = {}
        self._parallel_cache: dict[str, tuple[str, ...]] = {}
        self._origin_of: dict[str, tuple[str, int]] | None = None
        self._listed_by: dict[str, tuple[str, ...]] | None = None
        self._step = self._t.simulationStep

    # -- time ------------------------------------------------------------------------------------------------
    def step(self) -> None:
        """Advance one simulation step (``simulationStep``)."""
        try:
            self._step()
        except self._errors as exc:
            raise SumoError(str(exc) or type(exc).__name__) from None

    def time_s(self) -> float:
        """Current simulation time (``simulation.getTime``), s."""
        return self._t.simulation.getTime()

    def step_length_s(self) -> float:
        """Step length (``simulation.getDeltaT``), s."""
        return self._t.simulation.getDeltaT()

    def expected_vehicles(self) -> int:
        """Vehicles running or still to be inserted (``simulation.getMinExpectedNumber``)."""
        return self._t.simulation.getMinExpectedNumber()

    # -- vehicle life cycle ------------------------------------------------------------------------------------
    def departed(self) -> tuple[str, ...]:
        """Vehicles inserted in the last step (``simulation.getDepartedIDList``)."""
        return self._t.simulation.getDepartedIDList()

    def arrived(self) -> tuple[str, ...]:
        """Vehicles that left the network in the last step (``simulation.getArrivedIDList``)."""
        return self._t.simulation.getArrivedIDList()

    def teleport_started(self) -> tuple[str, ...]:
        """Vehicles that started a teleport in the last step (``simulation.getStartingTeleportIDList``)."""
        return self._t.simulation.getStartingTeleportIDList()

    def teleport_ended(self) -> tuple[str, ...]:
        """Vehicles back on the road after a teleport (``simulation.getEndingTeleportIDList``)."""
        return self._t.simulation.getEndingTeleportIDList()

    def running(self) -> tuple[str, ...]:
        """Vehicles on the road now (``vehicle.getIDList``)."""
        return self._t.vehicle.getIDList()

    def collisions(self) -> list[Collision]:
        """Colliding pairs of the last step (``simulation.getCollisions``)."""
        return [
            Collision(c.collider, c.victim, c.type, c.lane, float(c.pos)) for c in self._t.simulation.getCollisions()
        ]

    # -- per-vehicle attributes (read once, at departure) ------------------------------------------------------
    def vehicle_type(self, veh: str) -> str:
        """The vehicle's vType id (``vehicle.getTypeID``)."""
        return self._t.vehicle.getTypeID(veh)

    def min_gap_m(self, veh: str) -> float:
        """The vehicle's minGap (``vehicle.getMinGap``), m."""
        return self._t.vehicle.getMinGap(veh)

    def length_m(self, veh: str) -> float:
        """The vehicle's length (``vehicle.getLength``), m."""
        return self._t.vehicle.getLength(veh)

    def max_speed_mps(self, veh: str) -> float:
        """The vehicle's maximum speed (``vehicle.getMaxSpeed``), m/s; setSpeed never exceeds it."""
        return self._t.vehicle.getMaxSpeed(veh)

    def depart_delay_s(self, veh: str) -> float:
        """How much later than its ``depart`` time SUMO inserted the vehicle (``vehicle.getDepartDelay``), s."""
        return self._t.vehicle.getDepartDelay(veh)

    def vehicle_param(self, veh: str, key: str) -> str:
        """A ``<param>`` of the vehicle (``vehicle.getParameter``); ``''`` when unset."""
        return self._t.vehicle.getParameter(veh, key)

    def type_param(self, vtype: str, key: str) -> str:
        """A ``<param>`` of a vType (``vehicletype.getParameter``); ``''`` when unset."""
        return self._t.vehicletype.getParameter(vtype, key)

    def set_type(self, veh: str, vtype: str) -> None:
        """Switch the vehicle to another loaded vType (``vehicle.setType``)."""
        self._t.vehicle.setType(veh, vtype)

    def set_speed_mode(self, veh: str, mode: int) -> None:
        """``vehicle.setSpeedMode``; :data:`SPEED_MODE_ALL_CHECKS_OFF` for full external control."""
        self._t.vehicle.setSpeedMode(veh, mode)

    # -- one vehicle's state now (the lookahead's per-vehicle reads, without NumPy's per-call cost) ------------
    def speed_mps(self, veh: str) -> float:
        """``vehicle.getSpeed``, m/s."""
        return self._get_speed(veh)

    def lane(self, veh: str) -> str:
        """``vehicle.getLaneID`` (``''`` while it is not on a lane)."""
        return self._get_lane(veh)

    def lane_position_m(self, veh: str) -> float:
        """``vehicle.getLanePosition``: the front bumper's distance from the lane start, m."""
        return self._get_lane_pos(veh)

    def positions_and_speeds(self, vehs: Sequence[str]) -> list[tuple[str, float, float]]:
        """``(vehicle, lane position m, speed m/s)`` of each vehicle, as plain floats."""
        return list(zip(vehs, map(self._get_lane_pos, vehs), map(self._get_speed, vehs)))

    # -- batched state, every step ------------------------------------------------------------------------------
    def speeds_mps(self, vehs: Sequence[str]) -> np.ndarray:
        """``vehicle.getSpeed`` of each vehicle, m/s."""
        return np.fromiter(map(self._get_speed, vehs), dtype=float, count=len(vehs))

    def speed_if_present_mps(self, veh: str) -> float | None:
        """``vehicle.getSpeed`` of one vehicle, ``None`` if it has left the network."""
        try:
            return float(self._get_speed(veh))
        except self._errors:
            return None

    def speeds_without_traci_mps(self, vehs: Sequence[str]) -> np.ndarray:
        """``vehicle.getSpeedWithoutTraCI``: the speed SUMO's own models (car following, lane changing) chose for
        each vehicle in the last step, before the set speed replaced it, m/s."""
        get = self._t.vehicle.getSpeedWithoutTraCI
        return np.fromiter(map(get, vehs), dtype=float, count=len(vehs))

    def accelerations_mps2(self, vehs: Sequence[str]) -> np.ndarray:
        """``vehicle.getAcceleration`` of each vehicle: realized over the last step, m/s^2."""
        return np.fromiter(map(self._get_accel, vehs), dtype=float, count=len(vehs))

    def leaders(self, vehs: Sequence[str], min_gaps_m: np.ndarray, lookahead_m: float) -> tuple[list[str], np.ndarray]:
        """Leader id and bumper-to-bumper gap (m) of each vehicle (``vehicle.getLeader``).

        SUMO's gap excludes the ego's minGap, so ``min_gaps_m`` (the egos')
        is added back. No leader: id ``''`` and gap ``inf``. A gap below 0
        means the two overlap (a collision).
        """
        if not vehs:
            return [], np.zeros(0)
        res = map(self._get_leader, vehs, repeat(lookahead_m))
        ids, raw = zip(*(r if r is not None else ("", -1.0) for r in res))
        gaps = np.array(raw, dtype=float)
        maybe_none = np.flatnonzero(gaps == -1.0)  # SUMO's 'no leader'; an overlap can give -1 too
        gaps += min_gaps_m
        gaps[[i for i in maybe_none.tolist() if not ids[i]]] = np.inf
        for i in np.flatnonzero(np.asarray(raw) == 0.0).tolist():
            # SUMO reports 0 for a leader closer than the ego's minGap whose back is still on the ego's lane while
            # its front is on the next one (entering a junction): measured along the route instead
            gap = self._gap_along_route(vehs[i], ids[i])
            if gap is not None:
                gaps[i] = gap
        return list(ids), gaps

    def _gap_along_route(self, veh: str, leader: str) -> float | None:
        """Bumper-to-bumper gap (m, negative: overlap) from the ego's front to the leader's back, from the
        driving distance to the leader's front (``vehicle.getDrivingDistance``); ``None`` if SUMO has none."""
        v = self._t.vehicle
        lane = v.getLaneID(leader)
        if not lane:
            return None
        edge, _, index = lane.rpartition("_")
        dist = v.getDrivingDistance(veh, edge, v.getLanePosition(leader), int(index))
        if dist < -1e6:  # SUMO's invalid value: not on the ego's route
            return None
        return dist - self.length_m(leader)

    def lanes(self, vehs: Sequence[str]) -> list[str]:
        """``vehicle.getLaneID`` of each vehicle."""
        return list(map(self._get_lane, vehs))

    def lane_positions_m(self, vehs: Sequence[str]) -> np.ndarray:
        """``vehicle.getLanePosition``: the front bumper's distance from the lane start, m."""
        return np.fromiter(map(self._get_lane_pos, vehs), dtype=float, count=len(vehs))

    def set_speeds(self, vehs: Sequence[str], speeds_mps: np.ndarray) -> None:
        """``vehicle.setSpeed``: each vehicle drives at this speed (m/s) over the next step."""
        for _ in map(self._set_speed, vehs, speeds_mps.tolist()):
            pass

    def release(self, veh: str) -> None:
        """Hand the vehicle back to its SUMO car-following model (``setSpeed(-1)``, default speed mode)."""
        self._set_speed(veh, -1.0)
        self._t.vehicle.setSpeedMode(veh, SPEED_MODE_DEFAULT)

    def next_links(self, veh: str) -> list[tuple]:
        """``vehicle.getNextLinks``: the links ahead on the vehicle's best lanes, nearest first, each
        ``(approached_lane, has_priority, is_open, has_foe, via_internal_lane, state, direction, length)``;
        ``is_open`` is SUMO's junction model's answer for now (signal and foes), ``state`` SUMO's link state."""
        return [tuple(c) for c in self._next_links(veh)]

    def lane_links(self, lane: str) -> list[tuple]:
        """``lane.getLinks``: a lane's links now, in ``next_links``' format (``is_open`` for a default vehicle
        that has not waited)."""
        return [tuple(c) for c in self._t.lane.getLinks(lane)]

    def junction_foes(self, veh: str, dist_m: float) -> list[tuple]:
        """``vehicle.getJunctionFoes``: vehicles whose paths cross or merge with the ego's at junctions within
        ``dist_m``, each ``(foe, ego_dist, foe_dist, ego_exit_dist, foe_exit_dist, ego_lane, foe_lane,
        ego_must_yield, foe_must_yield)``: distances (m) of each front to the conflict area's start and end, and
        SUMO's right-of-way answer for the pair."""
        return [tuple(f) for f in self._t.vehicle.getJunctionFoes(veh, dist_m)]

    def lane_info(self, lane: str) -> tuple[float, float]:
        """``(length m, speed limit m/s)`` of a lane (``lane.getLength``, ``lane.getMaxSpeed``), read once."""
        info = self._lane_cache.get(lane)
        if info is None:
            info = self._lane_cache[lane] = (self._t.lane.getLength(lane), self._t.lane.getMaxSpeed(lane))
        return info

    def lane_successors(self, lane: str) -> frozenset[str]:
        """Edges a lane's own links lead to (``lane.getLinks``), read once; empty for a lane that ends."""
        succ = self._succ_cache.get(lane)
        if succ is None:
            succ = self._succ_cache[lane] = frozenset(c[0].rpartition("_")[0] for c in self._t.lane.getLinks(lane))
        return succ

    def lane_vias(self, lane: str) -> tuple[str, ...]:
        """The junction-internal lanes a lane's links drive through (``lane.getLinks``), read once."""
        vias = self._via_cache.get(lane)
        if vias is None:
            vias = self._via_cache[lane] = tuple(c[4] for c in self._t.lane.getLinks(lane) if c[4])
        return vias

    def lane_next(self, lane: str) -> str:
        """The lane a junction-internal lane leads to (its one link), read once; ``''`` if none."""
        nxt = self._next_cache.get(lane)
        if nxt is None:
            links = self._t.lane.getLinks(lane)
            nxt = self._next_cache[lane] = (links[0][4] or links[0][0]) if links else ""  # via an internal junction
        return nxt

    def parallel_lanes(self, lane: str) -> tuple[str, ...]:
        """The other lanes of a lane's edge (``edge.getLaneNumber``), read once: a vehicle on one of them may
        change onto this lane, inside a junction too."""
        got = self._parallel_cache.get(lane)
        if got is None:
            edge, _, index = lane.rpartition("_")
            n = self._t.edge.getLaneNumber(edge)
            got = self._parallel_cache[lane] = tuple(f"{edge}_{i}" for i in range(n) if str(i) != index)
        return got

    def lane_shape(self, lane: str) -> tuple[tuple[float, float], ...]:
        """A lane's centre line (``lane.getShape``), m, read once."""
        shape = self._shape_cache.get(lane)
        if shape is None:
            shape = self._shape_cache[lane] = tuple(self._t.lane.getShape(lane))
        return shape

    def internal_foes(self, lane: str) -> tuple[str, ...]:
        """Junction-internal lanes whose paths cross or merge with this internal lane's (``lane.getInternalFoes``,
        SUMO's conflict table), read once."""
        foes = self._foes_cache.get(lane)
        if foes is None:
            foes = self._foes_cache[lane] = tuple(self._t.lane.getInternalFoes(lane))
        return foes

    def foes_listing(self, lane: str) -> tuple[str, ...]:
        """Junction-internal lanes whose conflict table lists this one: SUMO's table is one-sided where one
        movement has priority (it does not list the ones that yield to it); built from every internal lane's
        table on first use."""
        if self._listed_by is None:
            listed: dict[str, list[str]] = {}
            for other in self._t.lane.getIDList():
                if other.startswith(":"):
                    for f in self.internal_foes(other):
                        listed.setdefault(f, []).append(other)
            self._listed_by = {k: tuple(v) for k, v in listed.items()}
        return self._listed_by.get(lane, ())

    def via_origin(self, via: str) -> tuple[str, int] | None:
        """The lane and link index whose link drives through this internal lane (``None`` for an internal lane
        entered from another one); the table is built from every lane's links on first use."""
        if self._origin_of is None:
            self._origin_of = {}
            for lane in self._t.lane.getIDList():
                if not lane.startswith(":"):
                    for k, c in enumerate(self._t.lane.getLinks(lane)):
                        if c[4]:
                            self._origin_of[c[4]] = (lane, k)
        return self._origin_of.get(via)

    def lane_vehicles(self, lane: str) -> tuple[str, ...]:
        """Vehicles on a lane in the last step (``lane.getLastStepVehicleIDs``)."""
        return self._t.lane.getLastStepVehicleIDs(lane)

    def lane_halting(self, lane: str) -> int:
        """Vehicles on a lane slower than 0.1 m/s in the last step (``lane.getLastStepHaltingNumber``)."""
        return self._t.lane.getLastStepHaltingNumber(lane)

    def lane_occupied_m(self, lane: str) -> tuple[int, float]:
        """Number of vehicles on a lane in the last step and the sum of their lengths, m
        (``lane.getLastStepVehicleNumber`` times ``getLastStepLength``, their mean length)."""
        n = self._t.lane.getLastStepVehicleNumber(lane)
        return n, (n * self._t.lane.getLastStepLength(lane) if n else 0.0)

    def lane_change_mode(self, veh: str) -> int:
        """``vehicle.getLaneChangeMode``: the bits saying which lane changes SUMO's model may make for it."""
        return self._t.vehicle.getLaneChangeMode(veh)

    def set_lane_change_mode(self, veh: str, mode: int) -> None:
        """``vehicle.setLaneChangeMode``."""
        self._t.vehicle.setLaneChangeMode(veh, mode)

    def waiting_time_s(self, veh: str) -> float:
        """``vehicle.getWaitingTime``: how long the vehicle has stood (below 0.1 m/s) since it last moved, s."""
        return self._t.vehicle.getWaitingTime(veh)

    def speed_factor(self, veh: str) -> float:
        """The vehicle's speed factor (``vehicle.getSpeedFactor``): it drives up to this times a lane's limit."""
        return self._t.vehicle.getSpeedFactor(veh)

    def route_edges(self, veh: str) -> tuple[str, ...]:
        """The vehicle's route (``vehicle.getRoute``)."""
        return tuple(self._t.vehicle.getRoute(veh))

    def next_stop(self, veh: str) -> tuple[str, float, bool] | None:
        """The next ``<stop>`` (``vehicle.getStops(veh, 1)``): ``(lane, end position m, reached)``, or ``None``."""
        stops = self._t.vehicle.getStops(veh, 1)
        if not stops:
            return None
        s = stops[0]
        return s.lane, float(s.endPos), bool(s.stopFlags & 1)

    def is_stopped(self, veh: str) -> bool:
        """Whether the vehicle is at one of its stops now (``vehicle.getStopState`` bit 0)."""
        return bool(self._t.vehicle.getStopState(veh) & 1)

    def driving_distance_m(self, veh: str, edge: str, pos_m: float) -> float:
        """Distance along the route to ``pos_m`` on ``edge`` (``vehicle.getDrivingDistance``), m; huge if unreachable."""
        return self._t.vehicle.getDrivingDistance(veh, edge, pos_m)

    def next_signal(self, veh: str) -> tuple[str, float] | None:
        """The next traffic light on the vehicle's way (``vehicle.getNextTLS``): its id and distance, m."""
        tls = self._t.vehicle.getNextTLS(veh)
        return (tls[0][0], float(tls[0][2])) if tls else None

    def signal_switch_in_s(self, tls: str) -> float:
        """Seconds until the traffic light switches to its next phase (``trafficlight.getNextSwitch``)."""
        return self._t.trafficlight.getNextSwitch(tls) - self._t.simulation.getTime()

    def traffic_light_count(self) -> int:
        """Signalised junctions in the network (``trafficlight.getIDCount``)."""
        return self._t.trafficlight.getIDCount()

    # -- network ------------------------------------------------------------------------------------------------
    def dead_end_lanes(self) -> dict[str, float]:
        """Lanes that end while another lane of their edge goes on (a lane drop): id -> length, m.

        ``lane.getLinks`` is empty for such a lane; a vehicle on it must change
        lanes before the end. Internal (junction) lanes are skipped.
        """
        lane = self._t.lane
        by_edge: dict[str, list[tuple[str, bool]]] = {}
        for lid in lane.getIDList():
            if lid.startswith(":"):
                continue
            by_edge.setdefault(lane.getEdgeID(lid), []).append((lid, bool(lane.getLinks(lid))))
        out = {}
        for lanes in by_edge.values():
            if any(has for _, has in lanes):
                out.update({lid: lane.getLength(lid) for lid, has in lanes if not has})
        return out

    # -- induction loops ------------------------------------------------------------------------------------------
    def loops(self) -> tuple[str, ...]:
        """Induction loop ids (``inductionloop.getIDList``)."""
        return self._t.inductionloop.getIDList()

    def loop_vehicles(self, loop: str) -> tuple[str, ...]:
        """Vehicles on the loop during the last step (``inductionloop.getLastStepVehicleIDs``)."""
        return self._t.inductionloop.getLastStepVehicleIDs(loop)

    def loop_lane(self, loop: str) -> str:
        """The loop's lane (``inductionloop.getLaneID``)."""
        return self._t.inductionloop.getLaneID(loop)

    def lane_edge(self, lane: str) -> str:
        """The edge a lane belongs to (``lane.getEdgeID``)."""
        return self._t.lane.getEdgeID(lane)

    def loop_position_m(self, loop: str) -> float:
        """The loop's lane position (``inductionloop.getPosition``), m."""
        return self._t.inductionloop.getPosition(loop)

    def close(self) -> None:
        """End the simulation (``close``); safe to call twice."""
        if not self._closed:
            self._closed = True
            with contextlib.suppress(*self._errors):  # already closed by SUMO after a fatal error
                self._t.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
