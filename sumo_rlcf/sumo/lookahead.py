"""The road ahead of each observed vehicle: signals, right of way, queues beyond junctions, speed limits, stops.

Each step, for the vehicles close enough to their lane's end to need it, SUMO
is asked for the links ahead (``getNextLinks``: state, whether SUMO's
junction model lets the vehicle go now, the internal lane's length) and the
lane position; the decisions are ``sumo_rlcf.sumo.obstacles``'. A vehicle far
from its lane's end is asked again only when it could have come within its
attention distance, so long edges cost nothing. The same scan counts, for RL
vehicles and their IDM stand-ins alike, entries into a link while it shows red
and time spent standing inside a junction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sumo_rlcf.sumo import obstacles as ob
from sumo_rlcf.sumo.adapter import Simulation

STANDING_MPS = 0.1
"""Below this speed a vehicle counts as standing (SUMO's halting threshold)."""
JUNCTION_WATCH_M = 30.0
"""Junction foes are looked at from the comfortable stopping distance plus this before the stop line, and as far
beyond it (the junction itself)."""
NO_LANE_CHANGES = 0
"""SUMO's lane-change mode in which its model changes no lane by itself."""
ATTENTION_EXTRA_S = 3.0
"""Attention distance beyond the comfortable stopping distance, in seconds at the vehicle's top speed."""
QUEUE_MARGIN_M = 1.0
"""A vehicle standing behind a standing leader whose back is at least this short of the lane's end is queued:
everything the scan could find lies beyond that leader, so it is not scanned until one of them moves."""


@dataclass
class Driver:
    """What the scan needs to know of one observed vehicle, set at departure."""

    length_m: float
    g_min_m: float
    T_s: float
    b_comf: float
    a_max: float
    v_cap_mps: float
    """The model's desired speed: a limit at or above it changes nothing."""
    speed_factor: float
    route: tuple[str, ...]
    """The route's edges: a lane that does not lead to the next one must be left before its end."""
    has_stops: bool
    route_index: int = 0
    move_via: str = ""
    move_state: str = ""
    """The first internal lane and the link state of the junction movement the vehicle is in or about to make."""
    move_yield_state: str = ""
    """The yielding state (``g``, ``m``, ...) that movement last had before the vehicle entered it, '' if none: a
    permissive turn caught by yellow at the line still yields to oncoming traffic passing on yellow."""
    origin: str = ""
    """The last lane outside a junction."""
    green_yield: str = ""
    """The vehicle it lets go first where two movements with priority cross (until that one has passed)."""
    next_check_s: float = -np.inf
    edge: str = ""
    lane: str = ""
    first_state: str = ""
    """State of the first link ahead at the last scan (for the red-light count)."""
    limit_now_mps: float = np.inf
    """The highest speed it may be set to: its lane's limit (times its speed factor) and the braking curves of
    lower limits ahead, at the last scan."""
    junction_standing_s: float = 0.0
    max_junction_standing_s: float = 0.0
    max_crossing_standing_s: float = 0.0
    """The longest of its junction stands on an internal lane that crosses or merges with another movement's (where
    standing blocks that movement; a plain joint of two edges has none)."""
    must_change: bool = False
    """Its lane does not lead on along the route (at the last scan): SUMO's lane-change model must move it."""
    lane_change_mode: int | None = None
    """Its lane-change mode while it is held on its lane on a junction's multi-lane internal edge (``None``: not
    held)."""
    to_end_m: float = -np.inf
    """Distance from its front to its lane's end at the last scan (``-inf``: inside a junction, or not known)."""
    stopped_for: str = ""
    """The internal lane of the stop-sign or all-way-stop link SUMO let it go through after it halted ('' if none):
    as in SUMO, that permission holds while it sets off, though its waiting time, and with it ``isOpen``, fall
    back to 0 once it moves."""
    chain_key: tuple = ()
    chain: tuple = ()
    """The links along its route from a lane (:meth:`Lookahead._chain`), and the lane and route index they were
    built for (the route is fixed at departure)."""

    @property
    def attention_m(self) -> float:
        v = self.v_cap_mps
        return v * v / (2.0 * self.b_comf) + ATTENTION_EXTRA_S * v + 20.0


@dataclass
class _Binding:
    ids: list[str]
    drivers: list[Driver | None]
    known: np.ndarray
    next_check: np.ndarray
    limit: np.ndarray
    b_comf: np.ndarray
    inside: np.ndarray
    must_change: np.ndarray
    to_end: np.ndarray
    has_stops: np.ndarray


def _edge(lane: str) -> str:
    return lane.rpartition("_")[0]


@dataclass
class Lookahead:
    """Per-vehicle scan state and the run's red-light and junction figures."""

    sim: Simulation
    dt_s: float
    yellow_decel: float = 3.0
    """SUMO's ``tls.yellow.min-decel``: at yellow a driver stops if it can with ``max(b_comf, this)``."""
    foe_pairs: bool = True
    """Ask SUMO for junction foe pairs (``getJunctionFoes``); off in networks with unregulated junctions, where
    libsumo 1.28's call dereferences their missing junction logic and crashes the process."""
    drivers: dict[str, Driver] = field(default_factory=dict)
    red_light_violations: int = 0
    violation_events: list[dict] = field(default_factory=list)
    _lengths: dict[str, float] = field(default_factory=dict)
    _bound: dict[int, _Binding] = field(default_factory=dict)
    _cache_t: float = -1.0
    _conflicts: dict = field(default_factory=dict)
    _movements: dict = field(default_factory=dict)
    _now: float = 0.0
    _lane_cache: dict = field(default_factory=dict)
    _state_cache: dict = field(default_factory=dict)
    _switch_cache: dict = field(default_factory=dict)
    _links_cache: dict = field(default_factory=dict)
    _link_to: dict = field(default_factory=dict)
    _crossing_cache: dict = field(default_factory=dict)
    _via_cache: dict = field(default_factory=dict)
    _room_cache: dict = field(default_factory=dict)
    _green_static: dict = field(default_factory=dict)
    _green_now: dict = field(default_factory=dict)
    _obey: bool = True
    _mirror_t: float = -1.0
    _mirror_cur: dict[str, list[tuple]] = field(default_factory=dict)
    _mirror_prev: dict[str, list[tuple]] = field(default_factory=dict)
    inside: set[str] = field(default_factory=set)
    """The vehicles on a junction's internal lane at their last scan."""
    _zipper_order: dict[tuple[str, str], str] = field(default_factory=dict)
    """For each pair of vehicles at a zipper merge (ids sorted), the one that goes first."""

    def add(self, vid: str, driver: Driver) -> None:
        self.drivers[vid] = driver

    def remove(self, vid: str) -> None:
        self.drivers.pop(vid, None)
        self.inside.discard(vid)

    def teleported(self, vid: str) -> None:
        """A teleport is no drive through a red light: forget where the vehicle was."""
        d = self.drivers.get(vid)
        if d is not None:
            d.edge, d.lane, d.first_state, d.next_check_s, d.to_end_m = "", "", "", -np.inf, -np.inf
        self.inside.discard(vid)

    def unbind(self) -> None:
        """The controller's vehicle lists changed: drop the arrays built for the old ones."""
        self._bound.clear()

    def _binding(self, ids: list[str]) -> _Binding:
        """Per-vehicle arrays for one of the controller's id lists (built once per list, kept in step with the
        drivers by ``_scan_one``), so the vehicles not due for a scan cost no Python per step."""
        b = self._bound.get(id(ids))
        if b is None or b.ids is not ids:
            ds = [self.drivers.get(v) for v in ids]
            known = np.array([d is not None for d in ds], dtype=bool)

            def arr(name: str, missing: float) -> np.ndarray:
                return np.array([getattr(d, name) if d is not None else missing for d in ds], dtype=float)

            b = self._bound[id(ids)] = _Binding(
                ids, ds, known,
                np.where(known, arr("next_check_s", np.inf), np.inf),
                arr("limit_now_mps", np.inf), arr("b_comf", 1.0),
                np.array([d is not None and d.lane.startswith(":") for d in ds], dtype=bool),
                np.array([d is not None and d.must_change for d in ds], dtype=bool),
                arr("to_end_m", -np.inf),
                np.array([d is not None and d.has_stops for d in ds], dtype=bool),
            )
        return b

    def scan(self, t: float, ids: list[str], idx: np.ndarray, speed: np.ndarray, gap: np.ndarray,
             leader_speed: np.ndarray, obey: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Obstacles of the vehicles ``ids`` (rows ``idx`` of the step's arrays): ``(rows, gap m, speed m/s)``,
        one entry per obstacle, ``rows`` indexing ``ids``. ``obey=False`` (an IDM run) only counts."""
        self._now, self._obey = t, obey
        self._step_cache(t)
        b = self._binding(ids)
        # a standing vehicle queued on its lane behind a standing leader short of the lane's end finds nothing
        # nearer than that leader (signals, junctions, lane ends lie beyond it; one with stops to serve is always
        # scanned): in a city queue most vehicles are such, and each scan costs several SUMO calls
        queued = ((speed[idx] < STANDING_MPS) & (leader_speed[idx] < STANDING_MPS)
                  & (gap[idx] + QUEUE_MARGIN_M < b.to_end) & ~b.has_stops)
        due_mask = b.known & ((b.next_check <= t) | b.inside) & ~queued
        rows: list[int] = []
        gaps: list[float] = []
        speeds: list[float] = []
        sim = self.sim
        for j in np.flatnonzero(due_mask).tolist():
            d, i = b.drivers[j], idx[j]
            self._scan_one(t, ids[j], d, j, float(speed[i]), float(gap[i]), float(leader_speed[i]), rows, gaps, speeds, sim)
            b.next_check[j], b.limit[j], b.inside[j] = d.next_check_s, d.limit_now_mps, d.lane.startswith(":")
            b.must_change[j], b.to_end[j], b.has_stops[j] = d.must_change, d.to_end_m, d.has_stops
        if not obey:
            return np.zeros(0, dtype=int), np.zeros(0), np.zeros(0)
        return np.array(rows, dtype=int), np.array(gaps), np.array(speeds)

    def speed_caps(self, ids: list[str], speed: np.ndarray) -> np.ndarray:
        """The highest speed each vehicle may be set to next (:func:`obstacles.speed_cap`; ``inf``: no limit)."""
        b = self._binding(ids)
        cap = ob.speed_cap(speed, b.limit, b.b_comf, self.dt_s)
        change = np.flatnonzero(b.must_change)
        if change.size:
            # SUMO's lane-change model slows a vehicle that must change lanes to fit into a gap beside it: its
            # speed without the set one (its own models' choice) is one more cap while the change is due
            cap[change] = np.minimum(cap[change], self.sim.speeds_without_traci_mps([ids[j] for j in change.tolist()]))
        return cap

    def _scan_one(self, t, vid, d: Driver, j, v, gap, vl, rows, gaps, speeds, sim) -> None:
        lane = sim.lane(vid)
        if not lane:
            return
        edge = _edge(lane)
        if edge != d.edge:
            if d.edge and not d.lane.startswith(":") and self._entered_on_red(lane, d.first_state):
                self.red_light_violations += 1
                if len(self.violation_events) < 1000:
                    self.violation_events.append({"time": round(t, 3), "vehicle": vid, "from_lane": d.lane, "to_lane": lane})
        inside = lane.startswith(":")
        held = self._obey and inside and bool(sim.parallel_lanes(lane))
        if held != (d.lane_change_mode is not None):
            # no lane changes on a junction's multi-lane internal edges: a car changing lanes there hit RL left
            # turners standing across the lane it moved to (SUMO's model judges the change by the speeds it plans,
            # not the ones the plugin sets)
            if held:
                d.lane_change_mode = sim.lane_change_mode(vid)
                sim.set_lane_change_mode(vid, NO_LANE_CHANGES)
            else:
                sim.set_lane_change_mode(vid, d.lane_change_mode)
                d.lane_change_mode = None
        if inside and v < STANDING_MPS:
            d.junction_standing_s += self.dt_s
            d.max_junction_standing_s = max(d.max_junction_standing_s, d.junction_standing_s)
            if sim.internal_foes(lane):
                d.max_crossing_standing_s = max(d.max_crossing_standing_s, d.junction_standing_s)
        else:
            d.junction_standing_s = 0.0
        d.edge, d.lane = edge, lane
        if inside:
            self.inside.add(vid)
        else:
            self.inside.discard(vid)
        d.must_change = False
        if not inside:
            d.origin = lane
        pos = sim.lane_position_m(vid)
        length, limit = sim.lane_info(lane)
        d.limit_now_mps = limit * d.speed_factor
        to_end = length - pos
        d.to_end_m = -np.inf if inside else to_end
        attention = d.attention_m
        found = []  # (gap, speed) of this vehicle's obstacles
        allway = False  # halted at an all-way stop's line, not yet let go
        d.first_state = ""
        links: list[tuple] = []
        near = to_end <= attention or inside
        if near:
            dist = to_end + (self._rest_of_junction(lane) if inside else 0.0)
            # an IDM run only counts: the first link's state (for entries on red) is all it needs of the road ahead
            links = self._route_links(vid, d, lane, edge, inside, attention - dist if self._obey else -1.0, v, dist)
            d.first_state = links[0][5] if links else ""
        if not self._obey:
            if d.has_stops and sim.next_stop(vid) is None:
                d.has_stops = False
            self._schedule(t, d, to_end, attention, inside, v)
            return
        if near:
            for k, (approached, _prio, is_open, _foe, via, state, _dir, _len) in enumerate(links):
                if dist > attention:
                    break
                # yellow is decided anew each step: a vehicle slowed by a turn's or zone's limit may become able to stop
                b_stop = max(d.b_comf, self.yellow_decel)
                if k == 0 and state in ob.MUST_STOP_STATES and not inside:
                    if via == d.stopped_for:
                        is_open = True  # let go after its halt: setting off resets SUMO's waiting time, not the permission
                    else:
                        d.stopped_for = ""
                        halted = v < STANDING_MPS and dist <= ob.STOP_ZONE_M
                        if halted and state == ob.ALLWAY_STOP:
                            allway = is_open = True  # SUMO's all-way order, decided with the foes below
                        elif halted and is_open:
                            d.stopped_for = via
                stops = state != ob.ZIPPER and ob.link_stops(state, is_open, dist, v, b_stop,
                                                             visibility_m=ob.FOE_VISIBILITY_M + d.g_min_m)
                if state in ob.YELLOW_STATES and not stops and k == 0:
                    stops = self._late_for_yellow(vid, dist, v, sim.lane_info(via)[1] * d.speed_factor if via else v)
                via_len = sim.lane_info(via)[0] if via else 0.0
                if not stops and k == 0 and via and sim.internal_foes(via):
                    # only where the junction has crossing paths to block (a plain joint of two edges has none)
                    stops = ob.queue_blocks(gap, vl, dist, via_len, d.length_m, d.g_min_m)
                    if not stops and v * v <= 2.0 * ob.COMMIT_DECEL_MPS2 * dist:
                        # the leader may still move while the queue it joins stands: SUMO's own count of the room
                        ahead = [] if inside else [w for w in self._on_lane(lane) if w[1] > pos]
                        stops = self._room_beyond(links, ahead, d.g_min_m, d.length_m + d.g_min_m) is not None
                if stops:
                    found.append(ob.stop_leader(dist))
                    break
                next_len, next_limit = sim.lane_info(approached)
                for zone_dist, zone_limit in ((dist, sim.lane_info(via)[1] if via else np.inf), (dist + via_len, next_limit)):
                    cap = ob.limit_cap(zone_dist, v, zone_limit * d.speed_factor, d.b_comf, self.dt_s)
                    d.limit_now_mps = min(d.limit_now_mps, cap)  # a lower limit ahead (a turn, a zone)
                dist += via_len + next_len
            if not inside and self._lane_leaves_route(d, lane, edge):
                found.append(ob.stop_leader(to_end))  # the lane does not go on along the route: change lanes first
                d.must_change = True
        if inside or to_end <= v * v / (2.0 * d.b_comf) + JUNCTION_WATCH_M:
            # SUMO's foe pairs decide before the junction; inside it, the crossings of its own path do (below), which
            # know the waiting points of internal junctions (pairs there had two vehicles wait for each other)
            # SUMO's pair answer is the junction's static right of way; at a signal a green link (G) yields to no
            # approaching foe, only to one inside the conflict area, and a foe facing red will stop
            ego_priority = bool(links) and links[0][5] in ob.PASS_STATES
            zipper = bool(links) and links[0][5] == ob.ZIPPER
            waits_its_turn = False  # at an all-way stop, a foe halted at its own line goes first
            for foe, e_dist, f_dist, e_exit, f_exit, _el, f_lane, e_yield, _f_yield in ([] if inside or not self.foe_pairs else self._foes(t, vid, v, to_end)):
                f_origin, f_state = self._foe_link(f_lane) if f_dist > 0 or zipper else (None, "")
                if zipper and f_state == ob.ZIPPER:
                    # SUMO's zipper: no stop at the line, the vehicle follows the foe that reaches the merge first
                    key = (vid, foe) if vid < foe else (foe, vid)
                    lead = self._zipper_order[key] = ob.zipper_first(e_dist, f_dist, vid, foe, self._zipper_order.get(key))
                    if lead == foe:
                        v_f = sim.speed_mps(foe)
                        zgap, zcap = ob.zipper_follow(e_dist, f_dist, sim.length_m(foe), v_f, v, d.g_min_m, d.T_s)
                        if zgap is not None:
                            found.append((zgap, v_f))
                        d.limit_now_mps = min(d.limit_now_mps, zcap)
                    continue
                if allway and f_dist > 0 and f_state == ob.ALLWAY_STOP:
                    turn = self._allway_first(vid, foe, f_origin)
                    if turn is False:
                        waits_its_turn = True
                        found.append(ob.stop_leader(to_end))
                        break
                    if turn is True:
                        continue
                if f_dist > 0 and (not e_yield or ego_priority or f_state in ob.RED_STATES
                                   or (f_state in ob.MUST_STOP_STATES and self._yet_to_halt(foe, f_origin))):
                    continue
                f_speed = sim.speed_mps(foe) if f_dist > 0 else 0.0
                stop_at = ob.conflict_stop(e_dist, e_exit, f_dist, f_exit, f_speed, e_yield, v, d.length_m, d.a_max, d.v_cap_mps)
                if stop_at is not None:
                    # not yet in the junction: wait at the stop line, where a waiting vehicle blocks no other movement
                    found.append(ob.stop_leader(stop_at if inside else min(stop_at, to_end)))
            if allway and not waits_its_turn:
                d.stopped_for = links[0][4]  # no foe halted at its line goes first: this vehicle's turn
            if not inside and links and links[0][4]:
                if links[0][4] != d.move_via or links[0][5] in ob.PASS_STATES:
                    d.move_yield_state = ""
                d.move_via, d.move_state = links[0][4], links[0][5]
                if d.move_state in ob.YIELD_STATES:
                    d.move_yield_state = d.move_state
                if not self._stops_at_line_anyway(found, to_end, d.move_state, v):
                    found += self._crossing_foes(d, links[0][4], links[0][5], to_end, v)
            elif inside and d.move_via:
                found += self._crossing_foes(d, lane, d.move_state, -pos, v, pos)
            if not inside and links and links[0][4]:
                found += self._sibling_leaders(lane, links[0][4], to_end)
            elif inside and d.origin and lane in sim.lane_vias(d.origin):
                found += self._sibling_leaders(d.origin, lane, -pos)
        if d.has_stops:
            stop = sim.next_stop(vid)
            if stop is None:
                d.has_stops = False
            else:
                stop_lane, end_pos, _reached = stop
                if sim.is_stopped(vid):
                    found.append(ob.stop_leader(0.0))
                else:
                    s_edge = _edge(stop_lane)
                    dist = end_pos - pos if s_edge == edge else sim.driving_distance_m(vid, s_edge, end_pos)
                    if dist < attention + to_end:
                        found.append(ob.stop_leader(dist + d.g_min_m + ob.STOP_OVERSHOOT_M))
        for g, s in found:
            rows.append(j), gaps.append(float(g)), speeds.append(float(s))
        self._schedule(t, d, to_end, attention, inside, v)

    @staticmethod
    def _stops_at_line_anyway(found: list, to_end: float, state: str, v: float) -> bool:
        """Whether a vehicle before the junction already stops at its line for its link's state (red, yellow, a
        yield link not open yet; the first obstacle found) and can stop there at 4.5 m/s^2: then its crossings
        tell it nothing more (outside the junction every wait they impose is at that same line), and their scan,
        about two thirds of the grid's, is skipped."""
        return (bool(found) and found[0][0] == to_end and state not in ob.PASS_STATES
                and v * v <= 2.0 * ob.COMMIT_DECEL_MPS2 * to_end)

    @staticmethod
    def _schedule(t: float, d: Driver, to_end: float, attention: float, inside: bool, v: float) -> None:
        """When to scan the vehicle next: each step near its lane's end, in a junction or with stops to serve;
        else once it could have come within its attention distance."""
        if to_end > attention and not inside and not d.has_stops:
            d.next_check_s = t + (to_end - attention) / max(d.v_cap_mps, v, 1.0)
        else:
            d.next_check_s = t

    def _link_state(self, origin: tuple[str, int]) -> str:
        """The current state of a lane's link ``(lane, index)``, read once a step (with the lane's links)."""
        state = self._state_cache.get(origin)
        if state is None:
            state = self._state_cache[origin] = self._lane_links(origin[0])[origin[1]][5]
        return state

    def _lane_links(self, lane: str) -> list[tuple]:
        """A lane's links now (``lane.getLinks``), read once a step."""
        links = self._links_cache.get(lane)
        if links is None:
            links = self._links_cache[lane] = self.sim.lane_links(lane)
        return links

    def _foe_link(self, via: str) -> tuple[tuple[str, int] | None, str]:
        """The link driving through internal lane ``via`` (``via_origin``) and its state now (``''`` for an internal
        lane entered from another one)."""
        origin = self.sim.via_origin(via)
        return origin, (self._link_state(origin) if origin is not None else "")

    def _entered_on_red(self, lane: str, state_before: str) -> bool:
        """Whether a vehicle that has just left a lane for ``lane`` entered its link on red: the link's state now,
        during the step in which it entered (SUMO switches a light at the start of a step, so a car that set off at
        its line as the light turned green entered on green, and one that crossed as it turned red entered on red);
        the state read before the step where the link is not known (no internal lane)."""
        origin = self.sim.via_origin(lane) if lane.startswith(":") else None
        if origin is None:
            return state_before in ob.RED_STATES
        return self._link_state(origin) in ob.RED_STATES

    def _yet_to_halt(self, foe: str, origin: tuple[str, int]) -> bool:
        """Whether a foe approaching a stop-sign or all-way-stop link (``origin``: its lane and link index) has not
        reached its line's last ``STOP_ZONE_M`` yet: it will halt there before it enters (SUMO opens such a link only
        after a halt), so it is no foe yet."""
        lane = self.sim.lane(foe)
        if lane.startswith(":"):
            return False
        return lane != origin[0] or self.sim.lane_info(lane)[0] - self.sim.lane_position_m(foe) > ob.STOP_ZONE_M

    def _allway_first(self, vid: str, foe: str, origin: tuple[str, int]) -> bool | None:
        """For a vehicle halted at an all-way stop's line, one foe approaching an all-way-stop link (``origin``):
        ``True`` if the vehicle goes before it (the foe has yet to halt, or halted later: SUMO's order by waiting
        time), ``False`` if the foe goes first (it halted earlier, or is setting off from its line), ``None`` if the
        foe is not on that link's lane (the other rules decide)."""
        if self._yet_to_halt(foe, origin):
            return True
        sim = self.sim
        if sim.lane(foe) != origin[0]:
            return None
        if sim.speed_mps(foe) >= STANDING_MPS:
            return False
        return not ob.allway_goes_first(sim.waiting_time_s(foe), foe, sim.waiting_time_s(vid), vid)

    def _late_for_yellow(self, vid: str, dist: float, v: float, v_turn: float) -> bool:
        """A vehicle that cannot stop comfortably for a yellow still stops (up to 4.5 m/s^2) if it would not reach
        the line before red: slowed by a turn's limit, it may arrive later than its speed now says."""
        if v * v > 2.0 * ob.COMMIT_DECEL_MPS2 * dist:
            return False
        sig = self.sim.next_signal(vid)
        if sig is None:
            return False
        left = self._switch_cache.get(sig[0])
        if left is None:
            left = self._switch_cache[sig[0]] = self.sim.signal_switch_in_s(sig[0])
        return dist / max(0.5 * (v + min(v, v_turn)), 0.1) > left

    def _route_links(self, vid: str, d: Driver, lane: str, edge: str, inside: bool, budget: float, v: float,
                     dist: float) -> list[tuple]:
        """The links ahead along the route, nearest first, in ``getNextLinks``' format, as far as ``budget`` m
        past the first: from the lanes' own links (cached for the step). ``getNextLinks`` lists every link to
        the route's end (2 ms a call on a ring route that goes round 20 times), so it is asked only for the
        first link's ``is_open`` where that decides (a yield link within sight), and where the vehicle left
        its route."""
        sim = self.sim
        try:
            i = d.route.index(edge, d.route_index) if not inside else d.route_index
        except ValueError:
            return sim.next_links(vid)
        cur = lane
        if inside:
            cur = self._exit_lane(cur)
            if not cur or cur.startswith(":"):
                return []
            i += 1
        key = (cur, i)
        if d.chain_key != key:
            d.chain_key, d.chain = key, self._chain(d.route, cur, i)
        out: list[tuple] = []
        lane_links = self._lane_links
        for c_lane, k, run in d.chain:
            out.append(lane_links(c_lane)[k])
            if run > budget:
                break
        if out and out[0][5] in ob.YIELD_STATES and dist <= ob.FOE_VISIBILITY_M + d.g_min_m:
            own = sim.next_links(vid)  # SUMO's answer for this vehicle (its waiting time counts at stop signs)
            if own and own[0][0] == out[0][0]:
                out[0] = own[0]
        return out

    def _chain(self, route: tuple[str, ...], cur: str, i: int) -> tuple[tuple[str, int, float], ...]:
        """The links along ``route`` from lane ``cur`` on route edge ``i``, fixed by the network: ``(lane, index of
        its link, distance from the first link's end to this link's start, m)``, at most 8, ending where a lane
        does not lead on (a lane change first: an obstacle at its end)."""
        sim = self.sim
        out = []
        run = 0.0
        while i + 1 < len(route) and len(out) < 8:
            nxt = route[i + 1]
            k = self._link_to.get((cur, nxt), -2)
            if k == -2:  # which of the lane's links leads to the edge: fixed by the network, found once
                k = self._link_to[(cur, nxt)] = next(
                    (n for n, c in enumerate(self._lane_links(cur)) if _edge(c[0]) == nxt), -1)
            if k < 0:
                break
            link = self._lane_links(cur)[k]
            if out:
                run += sim.lane_info(cur)[0]
            out.append((cur, k, run))
            run += sim.lane_info(link[4])[0] if link[4] else 0.0
            cur, i = link[0], i + 1
        return tuple(out)

    def _rest_of_junction(self, lane: str) -> float:
        """From the end of a junction-internal lane to the next link ``getNextLinks`` reports (which skips the
        links inside a junction): the rest of the junction and the lane after it, m."""
        sim, rest = self.sim, 0.0
        for _ in range(8):
            nxt = sim.lane_next(lane)
            if not nxt:
                break
            rest += sim.lane_info(nxt)[0]
            if not nxt.startswith(":"):
                break
            lane = nxt
        return rest

    def _foes(self, t: float, vid: str, v: float, to_end: float) -> list[tuple]:
        """The vehicle's junction foes: SUMO's list for it, and the pairs in which other vehicles named it (SUMO
        lists some conflicts, e.g. a turning vehicle's with oncoming traffic, only on the other side)."""
        if t != self._mirror_t:
            self._mirror_prev, self._mirror_cur, self._mirror_t = self._mirror_cur, {}, t
        own = self.sim.junction_foes(vid, to_end + JUNCTION_WATCH_M)
        for foe, e_dist, f_dist, e_exit, f_exit, e_lane, f_lane, e_yield, f_yield in own:
            self._mirror_cur.setdefault(foe, []).append((vid, f_dist, e_dist, f_exit, e_exit, f_lane, e_lane, f_yield, e_yield))
        seen = {f[0] for f in own}
        out = list(own)
        for f in self._mirror_cur.get(vid, []):
            if f[0] not in seen:
                seen.add(f[0])
                out.append(f)
        step = v * self.dt_s  # a pair named in the previous step: the vehicle has moved on since
        for f in self._mirror_prev.get(vid, []):
            if f[0] not in seen:
                seen.add(f[0])
                out.append((f[0], f[1] - step, f[2], f[3] - step, *f[4:]))
        return out

    def _step_cache(self, t: float) -> None:
        if t != self._cache_t:
            self._cache_t, self._lane_cache, self._state_cache = t, {}, {}
            self._switch_cache = {}
            self._links_cache = {}
            self._crossing_cache = {}
            self._green_now = {}
            self._via_cache = {}
            self._room_cache = {}

    def _next_via(self, veh: str) -> str:
        """The internal lane of the next link of a vehicle before a junction (read once a step)."""
        via = self._via_cache.get(veh)
        if via is None:
            links = self.sim.next_links(veh)
            via = self._via_cache[veh] = links[0][4] if links else ""
        return via

    def _on_lane(self, lane: str) -> list[tuple[str, float, float]]:
        """``(vehicle, position m, speed m/s)`` of the vehicles on a lane this step (cached for the step)."""
        got = self._lane_cache.get(lane)
        if got is None:
            got = self._lane_cache[lane] = self.sim.positions_and_speeds(self.sim.lane_vehicles(lane))
        return got

    def _conflict(self, mine: str, foe: str) -> tuple[float, float] | None:
        """Where two internal lanes cross (distance along each, m), from their shapes; cached per pair."""
        key = (mine, foe)
        if key not in self._conflicts:
            self._conflicts[key] = ob.crossing_point(self.sim.lane_shape(mine), self.sim.lane_shape(foe))
        return self._conflicts[key]

    def _crossing_foes(self, d: Driver, lane: str, state: str, to_end: float, v: float, pos: float = 0.0) -> list:
        """A standing obstacle for the junction movement starting (or going on) with internal lane ``lane``
        (``to_end``: distance to its start, negative inside), if a crossing vehicle is in the way, from SUMO's
        conflict table (``lane.getInternalFoes``), the lanes' shapes and the link states:

        * a vehicle in a crossing path inside the junction (or beside it on the same internal edge, which SUMO's
          lane-change model may move onto it), at or moving toward the crossing point, that the vehicle would
          meet there (their times at the crossing overlap, with 1 s to spare): a vehicle in the junction goes
          first, as in SUMO. One standing short of the crossing at a waiting point is ignored; one standing
          elsewhere is ignored by vehicles inside the junction and may start at any moment for those outside.
          Outside, the vehicle waits at the stop line; inside, short of the nearest such crossing;
        * on a link that must yield (``g``, ``m``, ``s``, ...), a vehicle approaching a crossing link that does
          not yield (green, or yellow or red too close to stop at 4.5 m/s^2) that reaches the crossing before
          this one has cleared it; once its own phase has ended, only those still passing on yellow. The
          vehicle waits at the stop line, or at the waiting point ending its first internal lane.

        One that cannot stop at 4.5 m/s^2 goes on."""
        sim = self.sim
        self._step_cache(self._now)
        total, crossings = self._movement(lane)
        inside = to_end < 0.0
        if inside:
            wait_at = sim.lane_info(lane)[0] - pos if sim.lane_next(lane).startswith(":") else None
            ahead = -pos  # the movement's start lies behind the vehicle
        else:
            wait_at, ahead = to_end, to_end

        def stop(at: float | None) -> list:
            """The obstacle, unless the vehicle can no longer stop there at 4.5 m/s^2 (then it goes on)."""
            if at is None or v * v > 2.0 * ob.COMMIT_DECEL_MPS2 * max(at, 0.0) + 1e-9:
                return []
            return [ob.stop_leader(at)]

        yielding = state in ob.YIELD_STATES or bool(d.move_yield_state)
        phase_over = yielding and state not in ob.YIELD_STATES  # before the line, its yield link turned yellow or red
        if yielding and to_end < 0.0 and d.move_via:
            origin = sim.via_origin(d.move_via)
            # its phase is over: it clears the junction, which the movements turning green must let it do; the
            # ones of its own phase still passing on yellow keep their priority
            phase_over = origin is not None and self._link_state(origin) in ob.RED_STATES | ob.YELLOW_STATES
        # a yielding vehicle goes only if it clears the whole junction before a foe with priority arrives,
        # accelerating at half its a_max (the policy starts gently), so the decision does not flip once taken
        t_clear = None
        best: list = []
        on_lane, crossing_cache, drivers = self._on_lane, self._crossing_cache, self.drivers
        for f, c_mine, c_foe, half, beside_lanes, waits, origin in crossings:
            if ahead + c_mine + half < 0.0:
                continue  # already past this crossing
            foes = crossing_cache.get(f)
            if foes is None:
                # vehicles beside the foe lane too: SUMO's lane-change model may move one onto it inside the junction
                foes = on_lane(f)
                for p in beside_lanes:
                    # not the RL cars there: they change no lane inside a junction (``lane_change_mode``)
                    foes = foes + [x for x in on_lane(p) if x[0] not in drivers]
                crossing_cache[f] = foes
            t_in = t_out = None  # this vehicle's times at the crossing, computed for the first foe that needs them
            for w, w_pos, w_v in foes:
                w_len = self._length(w)
                if w_pos - w_len > c_foe + half:
                    continue  # passed the crossing
                if w_pos < c_foe - half and w_v < 0.5 and (waits or inside):
                    # at a waiting point short of the crossing, or, for a vehicle itself in the junction, any
                    # standing one: only one already moving goes first, so two standing never wait for each other
                    continue
                if inside:
                    w_in = max(c_foe - half - w_pos, 0.0) / max(w_v, 0.1)
                else:  # its earliest arrival: one in the junction may start or speed up at any moment
                    w_in = ob.time_to_cover(c_foe - half - w_pos, w_v, ob.FOE_ACCEL_MPS2, ob.FOE_TOP_SPEED_MPS)
                w_out = (c_foe + half + w_len - w_pos) / max(w_v, 0.1)
                if t_in is None:
                    t_in = ob.time_to_cover(ahead + c_mine - half, v, d.a_max, d.v_cap_mps)
                    t_out = ob.time_to_cover(ahead + c_mine + half + d.length_m, v, d.a_max, d.v_cap_mps)
                if w_in < t_out + ob.CONFLICT_GAP_S and t_in < w_out + ob.CONFLICT_GAP_S:
                    # in the junction already: stop short of this crossing, as SUMO's drivers brake for one
                    got = stop(max(ahead + c_mine - half - 0.5, 0.0) if inside else wait_at)
                    if not got and w not in drivers and ob.sure_to_meet(
                            ahead + c_mine - half, ahead + c_mine + half + d.length_m, v,
                            c_foe - half - w_pos, c_foe + half + w_len - w_pos, w_v):
                        # too close to stop comfortably for a SUMO-driven car in its path that it would hit at
                        # their speeds (one that should have yielded, misjudging the RL car's arrival): it brakes
                        # hard short of the crossing if it can still stop there
                        at = max(ahead + c_mine - half - ob.CONFLICT_MARGIN_M, 0.0)
                        got = [ob.stop_leader(at)] if v * v <= 2.0 * ob.HARD_STOP_DECEL_MPS2 * at else []
                    if got and not inside:
                        return got  # every outside wait is at the stop line
                    if got and (not best or got[0][0] < best[0][0]):
                        best = got  # inside, the nearest of the blocked crossings
                    if got:
                        break
            if not yielding or origin is None or origin[0] == d.origin:
                continue  # a movement from the vehicle's own lane: the vehicle itself, or its leaders (followed)
            f_state = self._link_state(origin)
            if f_state in ob.YIELD_STATES or (phase_over and f_state in ob.PASS_STATES):
                continue  # it yields too, or its green waits for the vehicle to clear the junction
            in_len = sim.lane_info(origin[0])[0]
            approaching = on_lane(origin[0])
            passes = f_state in ob.PASS_STATES
            first = max(approaching, key=lambda x: x[1])[0] if passes and approaching else None
            for w, w_pos, w_v in approaching:
                to_line = in_len - w_pos
                can_stop = self.yellow_decel if f_state in ob.YELLOW_STATES else ob.COMMIT_DECEL_MPS2
                if not passes and w_v * w_v < 2.0 * can_stop * to_line:
                    continue  # able to stop for its yellow (as SUMO's yellow rule asks) or red
                # one at the head of a queue its green releases counts from now: it sets off as the vehicle does,
                # and going first, the vehicle would have to stop again within a step or two (in the grid's
                # permissive left turns)
                starting = passes and w == first and w_v < ob.START_SPEED_MPS and self._next_via(w) == f
                w_at = ob.approach_arrival_s(to_line + c_foe - half, w_v, starting)
                if w_at is None:
                    continue
                if t_clear is None:
                    t_clear = ob.time_to_cover(ahead + total + d.length_m, v, 0.5 * d.a_max, d.v_cap_mps)
                if w_at < t_clear + ob.CONFLICT_GAP_S:
                    got = stop(wait_at)
                    if got:  # the waiting point, unless a blocked crossing comes first
                        return got if not best or got[0][0] < best[0][0] else best
        if not yielding and state in ob.PASS_STATES:
            got = self._green_conflict(d, lane, ahead, v, inside)
            if got and (not best or got[0][0] < best[0][0]):
                best = got
        return best

    def _green_conflict(self, d: Driver, lane: str, ahead: float, v: float, inside: bool) -> list:
        """A standing obstacle where a signal program gives priority to two crossing movements at once (a faulty
        program: SUMO's example ``fkk_in`` has one), so that SUMO's right of way settles nothing: the vehicle
        that would reach the crossing later, both keeping their speeds, lets the other go if their times there
        overlap (1 s to spare), and keeps letting it go until it has passed (slowing down, it would otherwise
        soon seem the later one no more). It waits at the stop line if it can stop there at 4.5 m/s^2, else
        short of the crossing if it can stop there at ``HARD_STOP_DECEL_MPS2``; otherwise it goes on. The
        crossings come from both sides of SUMO's conflict table (the side with static priority lists none of
        these); merges (movements onto the same edge) are left to car following."""
        sim = self.sim
        for f, c_mine, c_foe, half, origin in self._green_crossings(lane, d.origin):
            to_crossing = ahead + c_mine - half
            if to_crossing + 2.0 * half + d.length_m < 0.0:
                continue  # passed it
            t_in = max(to_crossing, 0.0) / max(v, 0.1)
            t_out = (to_crossing + 2.0 * half + d.length_m) / max(v, 0.1)
            in_len = sim.lane_info(origin[0])[0]
            foes = [(w, p - c_foe + half, s) for w, p, s in self._on_lane(f)]  # position past the crossing's start
            foes += [(w, p - in_len - c_foe + half, s) for w, p, s in self._on_lane(origin[0]) if s >= 0.5]
            for w, past, w_v in foes:
                w_len = self._length(w)
                if past - w_len > 2.0 * half:
                    continue  # it has passed the crossing
                w_in = max(-past, 0.0) / max(w_v, 0.1)
                w_out = (2.0 * half + w_len - past) / max(w_v, 0.1)
                if w != d.green_yield and not (
                        w_in < t_in and w_in < t_out + ob.CONFLICT_GAP_S and t_in < w_out + ob.CONFLICT_GAP_S):
                    continue  # no overlap, or this vehicle gets there first and goes
                d.green_yield = w
                if not inside and v * v <= 2.0 * ob.COMMIT_DECEL_MPS2 * max(ahead, 0.0):
                    return [ob.stop_leader(ahead)]  # the stop line
                at = max(to_crossing - ob.CONFLICT_MARGIN_M, 0.0)
                if v * v <= 2.0 * ob.HARD_STOP_DECEL_MPS2 * at:
                    return [ob.stop_leader(at)]
                return []  # too close to stop: it goes on
        d.green_yield = ""
        return []

    def _green_crossings(self, lane: str, own_origin: str) -> list[tuple]:
        """The crossings of the movement through internal lane ``lane`` (both sides of the conflict table) whose
        foe movement has priority now, ``(foe lane, distance along the movement, distance along the foe lane,
        half length, the foe's origin link)``: not from the vehicle's own lane (its leaders) nor onto the same
        edge (a merge). The network's part is built once per lane, the link states' once a step."""
        key = (lane, own_origin)
        got = self._green_now.get(key)
        if got is None:
            static = self._green_static.get(key)
            if static is None:
                crossings = [c for c in self._movement(lane, both_sides=True)[1] if c[6] and c[6][0] != own_origin]
                exit_edge = _edge(self._exit_lane(lane)) if crossings else ""
                static = self._green_static[key] = [
                    (f, c_mine, c_foe, half, origin)
                    for f, c_mine, c_foe, half, _beside, _waits, origin in crossings
                    if _edge(self._exit_lane(f)) != exit_edge
                ]
            got = self._green_now[key] = [c for c in static if self._link_state(c[4]) in ob.PASS_STATES]
        return got

    def _exit_lane(self, lane: str) -> str:
        """The lane a junction movement through internal lane ``lane`` ends on (``''`` if none; an internal lane
        still after four of them)."""
        nxt, hops = lane, 0
        while nxt.startswith(":") and hops < 4:
            nxt, hops = self.sim.lane_next(nxt), hops + 1
        return nxt

    def _movement(self, lane: str, both_sides: bool = False) -> tuple[float, list[tuple]]:
        """The junction movement going on from internal lane ``lane``: its length through the junction and its
        crossings ``(foe lane, distance along the movement, distance along the foe lane, half length, the lanes
        beside the foe lane, whether the foe lane ends at a waiting point, the foe's origin link)``, in SUMO's
        conflict-table order, each foe lane once; built once per lane from the network. ``both_sides``: also the
        movements whose table lists this one (the ones that yield to it)."""
        got = self._movements.get((lane, both_sides))
        if got is not None:
            return got
        sim = self.sim
        chain, offsets, total, nxt = [], [], 0.0, lane
        while nxt.startswith(":") and len(chain) < 4:
            chain.append(nxt)
            offsets.append(total)
            total += sim.lane_info(nxt)[0]
            nxt = sim.lane_next(nxt)
        seen_foes = set(chain)
        crossings = []
        for c_lane, off in zip(chain, offsets):
            for f in sim.internal_foes(c_lane) + (sim.foes_listing(c_lane) if both_sides else ()):
                if f in seen_foes:
                    continue
                cp = self._conflict(c_lane, f)
                if cp is None:
                    continue  # not on this part of the movement (it may cross a later one)
                seen_foes.add(f)
                half = max(ob.CONFLICT_HALF_WIDTH_M, cp[2])
                beside = sim.parallel_lanes(f) if f.startswith(":") else ()
                waits = sim.lane_next(f).startswith(":")  # an internal junction ends the lane: its waiting point
                crossings.append((f, off + cp[0], cp[1], half, beside, waits, sim.via_origin(f)))
        got = self._movements[(lane, both_sides)] = (total, crossings)
        return got

    def _room_beyond(self, links: list[tuple], ahead: list[tuple], spacing_m: float, need_m: float) -> float | None:
        """The room behind the nearest standing vehicle beyond the first junction of ``links`` (the route's links
        ahead), if less than ``need_m``: SUMO's count over the junction and the lanes after it, nearest first, as
        far as a standing vehicle or the stop line of a later junction that blocks in turn; ``None`` if the room
        suffices. ``ahead``: the vehicles ``(id, position, speed)`` ahead of the ego on its lane, which take their
        room first (all of them, as in SUMO)."""
        sim = self.sim
        via0 = links[0][4]
        taken = sum(self._length(w) + spacing_m for w, _p, _v in ahead)
        parts = [(via0, -sim.lane_info(via0)[0], 0)]  # (lane, its start from the junction's exit, link index)
        start = 0.0
        for k, link in enumerate(links):
            if k and link[4]:
                parts.append((link[4], start, k))
                start += sim.lane_info(link[4])[0]
            parts.append((link[0], start, -1))
            start += sim.lane_info(link[0])[0]
        for lane, offset, k in parts:
            if offset - taken >= need_m:
                return None  # the room before this lane suffices, whatever stands beyond
            if k > 0 and sim.internal_foes(lane) and self._room_beyond(links[k:], [], spacing_m, need_m) is not None:
                room = offset - taken  # the vehicles ahead wait at its line
                break
            in_lane, lane_taken = self._lane_room(lane, spacing_m)
            if in_lane is not None:
                room = offset + in_lane - taken
                break
            taken += lane_taken
        else:
            return None
        return room if room < need_m else None

    def _lane_room(self, lane: str, spacing_m: float) -> tuple[float | None, float]:
        """One lane's part of :meth:`_room_beyond` (cached for the step): the room on it behind its rearmost
        standing vehicle (:func:`obstacles.room_behind_standing`; ``None``: none stands) and the length its
        vehicles take with ``spacing_m`` each."""
        key = (lane, spacing_m)
        got = self._room_cache.get(key)
        if got is None:
            if not self.sim.lane_halting(lane):  # nothing stands there: SUMO's counts suffice, no per-vehicle query
                n, occupied = self.sim.lane_occupied_m(lane)
                got = (None, occupied + spacing_m * n)
            else:
                on = sorted(self._on_lane(lane), key=lambda w: w[1])
                lengths = np.array([self._length(w) for w, _p, _v in on])
                backs = np.array([p for _w, p, _v in on]) - lengths
                room = ob.room_behind_standing(backs, np.array([v for _w, _p, v in on]), lengths, spacing_m, STANDING_MPS)
                got = (room, float(lengths.sum()) + spacing_m * len(on))
            self._room_cache[key] = got
        return got

    def _length(self, w: str) -> float:
        if w not in self._lengths:
            self._lengths[w] = self.sim.length_m(w)
        return self._lengths[w]

    def _sibling_leaders(self, lane: str, via: str, to_end: float) -> list[tuple[float, float]]:
        """Vehicles ahead of the ego that left this lane for another movement and whose back is still where the
        movements share the junction (or still on the lane), as leaders ``(gap m, speed m/s)``; ``to_end``: the
        ego's distance to the stop line (negative inside). SUMO counts them as no junction foe, and ``getLeader``
        follows the ego's own movement only."""
        sim = self.sim
        out = []
        for other in sim.lane_vias(lane):
            if other == via:
                continue
            offset = 0.0  # a movement may run through several internal lanes (an internal junction)
            while other.startswith(":") and offset < ob.SHARED_START_M:
                for w, w_pos, w_v in self._on_lane(other):
                    back = offset + w_pos - self._length(w)
                    if back < ob.SHARED_START_M and to_end + back > 0.0:  # ahead of the ego's front, not behind it
                        out.append((to_end + back, w_v))
                offset += sim.lane_info(other)[0]
                other = sim.lane_next(other)
        return out

    def _lane_leaves_route(self, d: Driver, lane: str, edge: str) -> bool:
        """Whether the route goes on beyond this edge but the lane has no link to the next route edge."""
        try:
            d.route_index = d.route.index(edge, d.route_index)
        except ValueError:
            return False  # rerouted or off its route: SUMO's lane-change model decides
        if d.route_index + 1 >= len(d.route):
            return False
        return d.route[d.route_index + 1] not in self.sim.lane_successors(lane)

    def figures(self) -> dict:
        """Run figures: red-light entries and the longest time a vehicle stood inside a junction (anywhere, and
        where its lane crosses another movement's)."""
        return {
            "red_light_violations": self.red_light_violations,
            "red_light_events": self.violation_events,
            "max_junction_standing_s": round(max((d.max_junction_standing_s for d in self.drivers.values()), default=0.0), 3),
            "max_crossing_standing_s": round(max((d.max_crossing_standing_s for d in self.drivers.values()), default=0.0), 3),
        }
