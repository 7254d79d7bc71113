"""What makes a SUMO driver stop or slow down besides the vehicle ahead, as standing or moving obstacles.

Pure functions of SUMO's readings (link states, distances, lane speeds), no
SUMO calls: the controller asks SUMO, these decide, and each obstacle becomes
one more leader ``(gap, speed)`` of the vehicle. The model's acceleration is
the minimum over the real leader and every obstacle, the paper's arbitration
rule (``min``) carried over to several constraints.

Link states are SUMO's (``vehicle.getNextLinks``): ``G`` green, ``g`` green
but yield, ``r`` red, ``u`` red-yellow, ``y``/``Y`` yellow, ``s`` stop sign or
right-turn-on-red arrow, ``w`` all-way stop, ``m`` minor road, ``M`` major
road, ``=`` right before left (equal rank), ``Z`` zipper, ``o`` blinking
(yield), ``O`` signal off (priority), ``-`` dead end.
"""

from __future__ import annotations

import math

import numpy as np

from sumo_rlcf.core.safety import EMERGENCY_MARGIN_M, required_deceleration

RED_STATES = frozenset("ru")
"""Signal states a vehicle must not pass (red, red-yellow)."""
YELLOW_STATES = frozenset("yY")
"""Yellow: stop where the vehicle can still do so at its comfortable deceleration (or SUMO's
``tls.yellow.min-decel`` if larger), as SUMO's drivers do."""
YIELD_STATES = frozenset("gmsw=Zo")
"""Links where SUMO's right-of-way logic may make the vehicle wait (``isOpen`` says whether it may go now)."""
PASS_STATES = frozenset("GMO")
"""Links with priority: no stop."""
ALLWAY_STOP = "w"
"""All-way stop: every vehicle halts, then they go in the order they halted."""
MUST_STOP_STATES = frozenset("s" + ALLWAY_STOP)
"""Stop sign and all-way stop: SUMO lets a vehicle go only once it has halted before the line (its waiting time
above 0); one that has, stays let go as it sets off, until it enters the junction."""
STOP_ZONE_M = 2.5
"""A vehicle before a stop-sign or all-way-stop line and farther than this from it has not halted there yet: it
enters only after it has (SUMO's drivers halt within a metre of the line, the RL ones within about two)."""
DEAD_END = "-"
FOE_VISIBILITY_M = 4.5
"""SUMO's default foe visibility: a driver on a minor road approaches as if it had to stop until it is this close
to the stop line, then goes if the junction is free (``netconvert``'s ``visibility`` default)."""
LIMIT_DECEL_FRACTION = 0.95
"""A lower speed limit ahead is met braking at most this fraction of b_comf (the cap's curve is sampled each step)."""
STOP_OVERSHOOT_M = -1.0
"""A ``<stop>``'s obstacle stands ``g_min - 1 m`` beyond its end position: the policy halts about its standstill
gap short of a standing obstacle, so the vehicle comes to rest just before the end position, inside the stop."""
SHARED_START_M = 5.0
"""Movements that leave one lane share the first metres of the junction: a slow vehicle whose back is within this
of its internal lane's start blocks the other movements of its lane."""
QUEUE_SPEED_MPS = 2.0
"""A leader beyond the junction slower than this is a queue the vehicle must not drive into the junction behind."""


def link_stops(state: str, is_open: bool, dist_m: float, speed_mps: float, b_comf: float,
               passing_yellow: bool = False, visibility_m: float = FOE_VISIBILITY_M) -> bool:
    """Whether the stop line of a link ahead is a standing obstacle now.

    Red: always. Yellow: if the vehicle can still stop before the line braking at ``b_comf`` (and did not already
    decide to pass). Yield links: until the vehicle is within ``visibility_m`` of the line and SUMO's junction model
    says the link is open. Priority links: never.
    """
    if state in RED_STATES or state == DEAD_END:
        return True
    if state in YELLOW_STATES:
        return not passing_yellow and speed_mps * speed_mps <= 2.0 * b_comf * max(dist_m, 1e-6)
    if state in YIELD_STATES:
        return not (is_open and dist_m <= visibility_m)
    return False


def queue_blocks(leader_gap_m: float, leader_speed_mps: float, link_dist_m: float, junction_m: float,
                 length_m: float, g_min_m: float) -> bool:
    """Whether a slow leader beyond the junction leaves too little room behind it for the vehicle to clear the
    junction: then the stop line is the obstacle, so no vehicle stops inside a junction and blocks it."""
    if not np.isfinite(leader_gap_m) or leader_gap_m <= link_dist_m:
        return False
    room = leader_gap_m - link_dist_m - junction_m
    return leader_speed_mps < QUEUE_SPEED_MPS and room < length_m + g_min_m


def room_behind_standing(back_m: np.ndarray, speed_mps: np.ndarray, length_m: np.ndarray, spacing_m: float,
                         standing_mps: float) -> float | None:
    """SUMO's room behind a queue on the lane beyond a junction (its ``getSpaceTillLastStanding``): the back of the
    rearmost vehicle standing there, less the length plus ``spacing_m`` of each moving vehicle behind it, which
    will queue there first. Vehicles sorted from the lane's start; ``None`` if none stands."""
    standing = np.flatnonzero(np.asarray(speed_mps) < standing_mps)
    if standing.size == 0:
        return None
    k = int(standing[0])
    return float(back_m[k] - np.sum(np.asarray(length_m[:k]) + spacing_m))


def limit_cap(dist_m: float, speed_mps: float, limit_mps: float, b_comf: float, dt_s: float) -> float:
    """The highest speed (m/s) from which a vehicle reaches a zone of limit ``limit_mps`` starting ``dist_m``
    ahead at or below the limit, braking at :data:`LIMIT_DECEL_FRACTION` of ``b_comf``: ``sqrt(v_lim^2 + 2 b
    (d - v dt))``, the distance less the one step it drives before the cap acts."""
    b = LIMIT_DECEL_FRACTION * b_comf
    return math.sqrt(limit_mps * limit_mps + 2.0 * b * max(dist_m - speed_mps * dt_s, 0.0))


def speed_cap(speed_mps: np.ndarray, limit_mps: np.ndarray, b_comf, dt_s: float) -> np.ndarray:
    """The highest speed to set next: the lane's limit, but never more than ``b_comf dt`` below the current speed
    (a vehicle that entered a zone too fast slows down at ``b_comf``, not at once)."""
    return np.maximum(np.asarray(limit_mps, dtype=float), np.asarray(speed_mps) - np.asarray(b_comf) * dt_s)


def stop_leader(dist_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A standing obstacle ``dist_m`` ahead (a stop line, a stop position, a lane's end): gap and speed 0."""
    if type(dist_m) is float:  # the controller's one-vehicle case, without NumPy's per-call cost
        return (dist_m if dist_m > 0.0 else 0.0), 0.0
    d = np.asarray(dist_m, dtype=float)
    return np.maximum(d, 0.0), np.zeros_like(d)


def close_stop_accel(gap_m: np.ndarray, speed_mps: np.ndarray, obstacle_speed_mps: np.ndarray, g_min_m, b_comf,
                     a_min: float) -> np.ndarray:
    """A standing obstacle nearer than g_min (where the policy stands behind one) that the vehicle, still moving,
    can no longer stop for at ``b_comf``: the constant deceleration that stops it the emergency brake's margin short
    of it (at most ``-a_min``), as SUMO's drivers brake as hard as a stop needs; ``+inf`` (no constraint)
    elsewhere, m/s^2. A car creeping off its line and told to stop again meets its line that close; the policy,
    trained with a jerk penalty, brakes about 1 m/s^2 at first, and the emergency brake then fired at ``a_min`` a
    step later where about 6 m/s^2 sufficed."""
    g = np.asarray(gap_m, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    need = required_deceleration(g, v, np.zeros_like(g), -a_min, EMERGENCY_MARGIN_M)
    close = (np.asarray(obstacle_speed_mps) == 0.0) & (g < g_min_m) & (v > 0.0) & (need >= b_comf)
    return np.where(close, -np.minimum(need, -a_min), np.inf)


def min_over_constraints(n: int, base_accel: np.ndarray, rows: np.ndarray, extra_accel: np.ndarray) -> np.ndarray:
    """``base_accel`` (one per vehicle) lowered to the accelerations of the extra constraints: ``rows[j]`` is the
    vehicle of constraint ``j``; a vehicle's acceleration is the minimum over its leader and its constraints."""
    out = np.array(base_accel, dtype=float, copy=True)
    if rows.size:
        np.minimum.at(out, rows, extra_accel)
    return out


CONFLICT_GAP_S = 1.0
"""Time a yielding vehicle keeps between clearing a conflict area and a priority foe's arrival there (SUMO's
junction model asks for about as much)."""
FOE_ACCEL_MPS2 = 2.6
"""A vehicle inside a junction may accelerate this hard toward a crossing (SUMO's default passenger car accel)."""
FOE_TOP_SPEED_MPS = 15.0
"""...up to this speed (a junction's turns and its crossings are driven slower)."""
CONFLICT_MARGIN_M = 1.0
"""A vehicle waiting for a foe stops this far before the conflict area."""
COMMIT_DECEL_MPS2 = 4.5
"""A vehicle that could stop before a conflict area only by braking harder than this is committed and goes on."""
HARD_STOP_DECEL_MPS2 = 7.0
"""A vehicle too close to stop comfortably for a crossing it must not enter (two movements with priority; a
SUMO-driven car in its path) stops short of it if it can at this deceleration (the emergency brake's trigger);
braking harder would leave it in the other's path."""


def time_to_cover(dist_m: float, speed_mps: float, a_max: float, v_cap_mps: float) -> float:
    """Seconds to drive ``dist_m`` from ``speed_mps``, accelerating at ``a_max`` up to ``v_cap_mps``."""
    if dist_m <= 0:
        return 0.0
    v, a = max(speed_mps, 0.0), max(a_max, 1e-3)
    v_top = max(v_cap_mps, v, 0.1)
    d_acc = (v_top * v_top - v * v) / (2.0 * a)
    if dist_m <= d_acc:
        return (math.sqrt(v * v + 2.0 * a * dist_m) - v) / a
    return (v_top - v) / a + (dist_m - d_acc) / v_top


START_SPEED_MPS = 3.0
"""A vehicle slower than this on a link with priority may be setting off (a queue released by a green): its
earliest arrival is taken accelerating at :data:`FOE_ACCEL_MPS2`, not at its speed."""


def approach_arrival_s(dist_m: float, speed_mps: float, starting: bool) -> float | None:
    """When a vehicle approaching a crossing link reaches the crossing ``dist_m`` ahead, s: at its speed, or, for
    one ``starting`` (at the head of its lane, on a link with priority, taking that link) and slower than
    :data:`START_SPEED_MPS`, at its earliest (it may set off at once; SUMO's drivers at a line turning green do);
    ``None`` for one standing otherwise (behind another, or for another link)."""
    if starting and speed_mps < START_SPEED_MPS:
        return time_to_cover(dist_m, speed_mps, FOE_ACCEL_MPS2, FOE_TOP_SPEED_MPS)
    if speed_mps < 0.5:
        return None
    return max(dist_m, 0.0) / speed_mps


ZIPPER = "Z"
"""Zipper merge: SUMO's drivers never stop at its line; each follows the foe that reaches the merge first."""


ZIPPER_SWAP_M = 3.0
"""At a zipper merge the order of two vehicles changes only once the one behind is this much nearer the merge: no
swapping back and forth while they drive side by side."""


def zipper_first(ego_dist_m: float, foe_dist_m: float, vid: str, foe: str, first_before: str | None) -> str:
    """Which of two vehicles at a zipper merge goes first (its id): the one whose front is nearer the merge (equal:
    the smaller id), the order of the step before kept until the other is ``ZIPPER_SWAP_M`` nearer."""
    if first_before == vid and foe_dist_m >= ego_dist_m - ZIPPER_SWAP_M:
        return vid
    if first_before == foe and ego_dist_m >= foe_dist_m - ZIPPER_SWAP_M:
        return foe
    if abs(ego_dist_m - foe_dist_m) <= 1e-6:
        return min(vid, foe)
    return vid if ego_dist_m < foe_dist_m else foe


def zipper_follow(ego_dist_m: float, foe_dist_m: float, foe_length_m: float, foe_speed_mps: float,
                  speed_mps: float, g_min_m: float, T_s: float) -> tuple[float | None, float]:
    """How a vehicle follows a foe that merges first at a zipper: ``(gap m, speed cap m/s)``. The gap the two will
    have on the merged lane is the vehicle's distance to the merge less the foe's and its length; once that is at
    least ``g_min + T v / 2`` the foe is a leader at that gap. Before (side by side, or just behind), it is none:
    the vehicle is capped at the speed that brings it to the merge only once the foe's back is that far past it
    (``speed_cap`` slows it at b_comf at most), where a leader a few metres ahead at speed would take the emergency
    brake to keep behind."""
    gap = ego_dist_m - foe_dist_m - foe_length_m
    want = g_min_m + 0.5 * T_s * speed_mps
    if gap >= want:
        return gap, np.inf
    t_foe_past = (max(foe_dist_m, 0.0) + foe_length_m + want) / max(foe_speed_mps, 0.1)
    return None, max(ego_dist_m, 0.0) / t_foe_past


def allway_goes_first(foe_wait_s: float, foe_id: str, wait_s: float, vid: str) -> bool:
    """Whether a foe halted at its all-way-stop line goes before the vehicle halted at its own: SUMO's rule, the
    longer wait first (``vehicle.getWaitingTime``); on equal waits the smaller id, where SUMO's own order would be the
    order it happens to process the two in."""
    return foe_wait_s > wait_s + 1e-6 or (abs(foe_wait_s - wait_s) <= 1e-6 and foe_id < vid)


def conflict_stop(ego_dist_m: float, ego_exit_m: float, foe_dist_m: float, foe_exit_m: float, foe_speed_mps: float,
                  ego_must_yield: bool, speed_mps: float, length_m: float, a_max: float, v_cap_mps: float,
                  foe_length_m: float = 5.0) -> float | None:
    """Where the vehicle must stop for one junction foe (m ahead, before the conflict area), or ``None``.

    A foe inside the conflict area blocks it for everyone. A foe the vehicle must yield to (SUMO's answer)
    blocks it if it arrives before the vehicle has cleared the area with :data:`CONFLICT_GAP_S` to spare. A
    vehicle already inside the area, or too close to stop at :data:`COMMIT_DECEL_MPS2`, goes on.
    """
    if ego_dist_m <= 0.0 or speed_mps * speed_mps > 2.0 * COMMIT_DECEL_MPS2 * max(ego_dist_m - CONFLICT_MARGIN_M, 0.0):
        return None
    stop_at = max(ego_dist_m - CONFLICT_MARGIN_M, 0.0)
    if foe_dist_m <= 0.0 < foe_exit_m + foe_length_m:
        return stop_at
    if not ego_must_yield or foe_dist_m <= 0.0:
        return None
    t_foe = foe_dist_m / max(foe_speed_mps, 0.1)
    t_clear = time_to_cover(ego_exit_m + length_m, speed_mps, a_max, v_cap_mps)
    return stop_at if t_foe < t_clear + CONFLICT_GAP_S else None


def sure_to_meet(ego_in_m: float, ego_out_m: float, ego_speed_mps: float, foe_in_m: float, foe_out_m: float,
                 foe_speed_mps: float) -> bool:
    """Whether two moving vehicles would be in a conflict area at once (each one's distance to where it enters
    and where it has left the area, m), the vehicle keeping its speed and the foe in the area at least from
    when it gets there at its speed until it has left accelerating at :data:`FOE_ACCEL_MPS2`: a meeting only
    braking by the foe could avoid."""
    if ego_out_m <= 0.0 or foe_out_m <= 0.0 or ego_speed_mps < 0.1 or foe_speed_mps < 0.1:
        return False
    e_in, e_out = max(ego_in_m, 0.0) / ego_speed_mps, ego_out_m / ego_speed_mps
    f_in = max(foe_in_m, 0.0) / foe_speed_mps
    f_out = time_to_cover(foe_out_m, foe_speed_mps, FOE_ACCEL_MPS2, FOE_TOP_SPEED_MPS)
    return e_in < f_out and f_in < e_out


CONFLICT_HALF_WIDTH_M = 2.0
"""Half the length of path two crossing vehicles share around their lanes' crossing point."""


CONFLICT_WIDTH_M = 2.2
"""Centre lines of two paths closer than this put the vehicles on them in each other's way (a car's width and
a margin)."""


def crossing_point(shape_a, shape_b, step_m: float = 0.5) -> tuple[float, float, float] | None:
    """Where two lane centre lines are within :data:`CONFLICT_WIDTH_M` of each other (they cross, merge or pass
    close): the middle of that stretch along each (m) and half its length along ``a``; ``None`` if nowhere."""
    pa, la = _resample(np.asarray(shape_a, dtype=float), step_m)
    pb, lb = _resample(np.asarray(shape_b, dtype=float), step_m)
    if pa is None or pb is None:
        return None
    dist = np.hypot(pa[:, None, 0] - pb[None, :, 0], pa[:, None, 1] - pb[None, :, 1])
    close = np.flatnonzero((dist < CONFLICT_WIDTH_M).any(axis=1))
    if close.size == 0:
        return None
    i = (int(close[0]) + int(close[-1])) // 2  # the middle of the stretch of a that is close to b
    return float(la[i]), float(lb[int(np.argmin(dist[i]))]), 0.5 * float(la[close[-1]] - la[close[0]])


def _resample(shape: np.ndarray, step_m: float) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Points every ``step_m`` along a polyline and their distances from its start."""
    if len(shape) < 2:
        return None, None
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(shape, axis=0).T))])
    s = np.append(np.arange(0.0, cum[-1], step_m), cum[-1])
    return np.column_stack([np.interp(s, cum, shape[:, 0]), np.interp(s, cum, shape[:, 1])]), s
