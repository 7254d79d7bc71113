"""One SUMO run with RL-driven vehicles: options, the control loop, start.

Each step, for all observed vehicles at once: speed, realized acceleration,
leader and bumper-to-bumper gap (look-ahead 200 m), leader speed; one batched
``model.acceleration`` call per policy; ``setSpeed(max(0, v + a dt))`` with
speed mode 32. Vehicles that depart, arrive, teleport or change lanes are
picked up from SUMO's own lists every step; vehicles not selected keep SUMO's
model. A vehicle on a lane that ends (a lane drop) sees the lane's end as a
standing obstacle, as SUMO's own models do, until SUMO's lane-change model
moves it over.

``mode='idm'`` runs the same scenario with the selected vehicles switched, at
departure, to an IDM copy of their vType carrying the model's parameters
(``--compare-idm``); they are observed exactly as in the RL run.
"""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from itertools import repeat
from pathlib import Path
from typing import TextIO

import numpy as np
from tqdm import tqdm

from sumo_rlcf.core.dynamics import DT_S
from sumo_rlcf.core.safety import time_to_collision
from sumo_rlcf.model.policy import Model
from sumo_rlcf.sumo.adapter import SPEED_MODE_ALL_CHECKS_OFF, Simulation, sumo_file_options
from sumo_rlcf.sumo.control import (
    IDM_SUFFIX,
    Selection,
    idm_vtypes_xml,
    in_rl_share,
    is_styled,
    load_policies,
    next_speeds,
    resolve_policy,
    vtype_style,
    vtype_styles,
)
from sumo_rlcf.sumo.control import select as select_vehicles
from sumo_rlcf.sumo.lookahead import Driver, Lookahead
from sumo_rlcf.sumo.metrics import LoopCounter, VehicleStats, section_flows, tripinfo_figures
from sumo_rlcf.sumo.profiles import DEFAULT_OU_DURATION_S, CsvProfile, Profile, ProfileError, parse_profile
from sumo_rlcf.sumo.recording import SERIES_VEHICLES, Recorder, Vehicle, fleet_figures, share_figures, vehicle_figures
from sumo_rlcf.sumo.scenario import PROFILE_KEY, Scenario, ScenarioError, headless_config, load_scenario

LOOKAHEAD_M = 200.0
"""Leader search distance, m (the model's g_max)."""
LATE_WARNINGS = 3
"""Late insertions warned about one by one; the rest are counted in one line (in city demand they are routine)."""
KEEP_LEADER_GAP_M = 5.0
"""A leader this close to a vehicle in a junction is kept while it stands, whatever SUMO names next."""
KEPT_LEADER_STANDING_MPS = 0.5
"""Slower than this a kept leader counts as standing."""
MODES = ("rl", "idm")


@dataclass(frozen=True)
class RunOptions:
    """Command-line options of a run (see ``python -m sumo_rlcf.run --help``)."""

    policy: str | None = None
    """Model of every selected vehicle (shipped name or path); ``None``: each vType's ``rlcf.policy``."""
    control: tuple[str, ...] = ()
    """Further vTypes, vTypeDistributions, vehicles or flows to drive with the policy."""
    end_s: float | None = None
    """Simulation end, s; ``None``: the config's end (or until no vehicle is left)."""
    seed: int = 42
    """SUMO's ``--seed`` and the base of derived OU profile seeds."""
    trajectory_period_s: float = DT_S
    """Interval of ``trajectories.csv`` rows, s; 0 writes none."""
    gui: bool = False
    """Run in sumo-gui through traci instead of libsumo."""
    progress: bool = True
    """Show a progress bar (on a terminal)."""
    rl_share_pct: float | None = None
    """Percent of the selected vehicles the policy drives (a stable draw per vehicle and seed); ``None``: all."""
    scale: float | None = None
    """SUMO's ``--scale``: demand multiplied by this factor; ``None``: as the routes say."""
    emergency_brake: bool = True
    """The models' emergency brake (``sumo_rlcf.safety.emergency_brake``); False: the two policies alone."""


@dataclass
class Prepared:
    """A scenario checked in the parent process, ready for a worker."""

    scenario: Scenario
    selection: Selection
    warnings: list[str] = field(default_factory=list)
    styles: dict[str, dict[str, float]] = field(default_factory=dict)
    """vType id -> driver style, for the vTypes a style-conditioned model drives."""


def prepare(path: str | Path, options: RunOptions) -> Prepared:
    """Check a scenario completely before anything runs; raises :class:`ScenarioError`."""
    sc = load_scenario(path)
    policy = resolve_policy(options.policy, Path.cwd()) if options.policy else None
    selection = select_vehicles(sc, tuple(options.control), policy)
    styles = vtype_styles(sc, selection, load_policies(selection))
    for owner, params in [
        *((f"vType {t.id!r}", t.params) for t in sc.vtypes.values()),
        *((f"vehicle {v!r}", p) for v, p in sc.vehicle_params.items()),
    ]:
        if PROFILE_KEY in params:
            try:
                parse_profile(params[PROFILE_KEY], sc.folder)
            except ProfileError as exc:
                raise ScenarioError(f"{sc.path.name}, {owner}: {exc}") from None
    warnings = []
    if sc.step_length_s is not None and abs(sc.step_length_s - DT_S) > 1e-9:
        warnings.append(
            f"{sc.path.name} sets step-length {sc.step_length_s} s: running at {DT_S} s, as the model was trained"
        )
    if sc.ballistic is False:
        warnings.append(
            f"{sc.path.name} asks for the Euler update: running with the ballistic update, as the model was trained"
        )
    if sc.unregulated_junctions:
        warnings.append(
            f"{sc.net_file.name} has {sc.unregulated_junctions} unregulated junctions: SUMO's junction foe pairs are "
            "not asked for in this network (libsumo crashes on them); RL drivers yield by the crossings' geometry only"
        )
    for feature, count in sc.unsupported.items():
        warnings.append(f"{sc.net_file.name} has {count} x {feature}: not obeyed by the RL drivers yet")
    if sc.gui_only and not options.gui:
        warnings.append(
            f"{sc.path.name}'s GUI-only options ({', '.join(sc.gui_only)}) are left out of the headless run "
            f"(the config run: {HEADLESS_CONFIG} in the output folder)"
        )
    return Prepared(sc, selection, warnings, styles)


HEADLESS_CONFIG = "headless.sumocfg"
"""The scenario's config as a headless run loads it, where the original has ``<gui_only>`` options."""


def run_config(sc: Scenario, options: RunOptions, folder: Path) -> Path:
    """The config SUMO loads: the scenario's own, or, for a headless run of one with GUI-only options (which
    SUMO's headless binary refuses), a copy without them written into ``folder``."""
    if not sc.gui_only or options.gui:
        return sc.path
    path = folder / HEADLESS_CONFIG
    path.write_text(headless_config(sc, sumo_file_options()))
    return path


def sumo_args(sc: Scenario, options: RunOptions, extra_additional: list[Path] = (), tripinfo: Path | None = None,
              config: Path | None = None) -> list[str]:
    """SUMO options of a run: the scenario's config (or ``config``, see :func:`run_config`) with 0.1 s ballistic
    steps and collisions only warned, checked inside junctions too unless the config says otherwise; with
    ``tripinfo``, SUMO's trip statistics there."""
    args = [
        "-c",
        str(config or sc.path),
        "--step-length",
        str(DT_S),
        "--step-method.ballistic",
        "true",
        "--collision.action",
        "warn",
        "--collision.mingap-factor",
        "0",
        "--seed",
        str(options.seed),
        "--no-step-log",
        "true",
        "--duration-log.disable",
        "true",
    ]
    if sc.check_junctions is None:
        args += ["--collision.check-junctions", "true"]
    if tripinfo is not None:
        args += ["--tripinfo-output", str(tripinfo)]
    if options.end_s is not None:
        args += ["--end", str(options.end_s)]
    if options.scale is not None:
        args += ["--scale", repr(options.scale)]
    if extra_additional:
        files = [*map(str, sc.additional_files), *map(str, extra_additional)]
        args += ["--additional-files", ",".join(files)]
    return args


class Controller:
    """The control loop of one run: call :meth:`run` once."""

    def __init__(
        self,
        sim: Simulation,
        prep: Prepared,
        models: dict[str, Model],
        mode: str,
        options: RunOptions,
        trajectory_file: TextIO | None = None,
        progress_file: TextIO | None = None,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode {mode!r} is not one of {MODES}")
        self.sim, self.prep, self.models, self.mode, self.opt = sim, prep, models, mode, options
        self.sc = prep.scenario
        self.dt = DT_S
        self.stats = VehicleStats(self.dt)
        self.vehicles: dict[str, Vehicle] = {}
        self._active: list[str] = []
        self._ids: list[str] = []
        self._index: dict[str, int] = {}
        self._prev_v = np.zeros(0)
        """Speeds read last step, m/s, aligned with ``_ids`` (NaN: not read then)."""
        self._dirty = True
        self._profiles: dict[str, Profile] = {}
        self.end_s = options.end_s if options.end_s is not None else self.sc.end_s
        self.begin_s = sim.time_s()
        self.warnings: list[str] = []
        self.teleports = 0
        self._late: list[tuple[str, float]] = []
        self.steps = 0
        self.share_candidates = 0
        """Selected vehicles that departed, before the ``--rl-share`` draw."""
        self.look = Lookahead(sim, self.dt, self.sc.yellow_min_decel, foe_pairs=not self.sc.unregulated_junctions)
        declared = set(self.sc.loops)  # not the loops SUMO adds for its actuated signals
        self.loops = {d: LoopCounter(self.begin_s) for d in sim.loops() if d in declared}
        self._loop_where = {d: (sim.loop_lane(d), sim.loop_position_m(d)) for d in self.loops}
        self._loop_edge = {d: sim.lane_edge(lane) for d, (lane, _) in self._loop_where.items()}
        self.rec = Recorder(sim, self.dt, LOOKAHEAD_M, trajectory_file, options.trajectory_period_s)
        self._progress_file = progress_file
        self._last: tuple = ()
        self._kept: dict[str, tuple[str, float]] = {}
        """Each vehicle in a junction with a close leader: that leader and its gap, m (``_keep_standing_leaders``)."""

    # -- the loop --------------------------------------------------------------------------------------------
    def run(self) -> None:
        n_steps = round((self.end_s - self.begin_s) / self.dt) if self.end_s is not None else None
        show = None if self.opt.progress else True  # tqdm: None = only on a terminal
        with tqdm(
            total=n_steps,
            disable=show,
            unit="step",
            desc=self.sc.name,
            file=self._progress_file,
            mininterval=1.0,
            leave=False,
        ) as bar:
            k = 0
            while n_steps is None or k < n_steps:
                self.sim.step()
                k += 1
                t = self.sim.time_s()
                self._life_cycle(k, t)
                self.rec.collisions(t)
                self._control(k, t)
                for d, counter in self.loops.items():
                    counter.update(t, self.sim.loop_vehicles(d))
                if self.rec.due(k):
                    self.rec.trajectories(t, self._last, self._ids, self._index, self.vehicles)
                bar.update()
                if self.sim.expected_vehicles() == 0:
                    break
        self.steps = k
        self.end_time_s = self.sim.time_s()

    # -- vehicles coming and going ------------------------------------------------------------------------------
    def _life_cycle(self, k: int, t: float) -> None:
        sim = self.sim
        for vid in sim.arrived():
            self.rec.arrived(vid)
            if vid in self.vehicles:
                self.vehicles[vid].arrival_s = t
                if vid in self._active:
                    self._active.remove(vid)
                self._dirty = True
        for vid in sim.teleport_started():
            self.teleports += 1
            self.look.teleported(vid)
            if vid in self._index and self._ids:
                self._prev_v[self._index[vid]] = np.nan  # its speed before the teleport says nothing after
            if vid in self.vehicles and vid in self._active:
                self._active.remove(vid)
                self.stats.break_jerk(self.vehicles[vid].slot)
                self._dirty = True
        for vid in sim.teleport_ended():
            if vid in self.vehicles and vid not in self._active:
                self._active.append(vid)
                self._dirty = True
        for vid in sim.departed():
            self._depart(vid, k, t)

    def _depart(self, vid: str, k: int, t: float) -> None:
        sim = self.sim
        vtype = sim.vehicle_type(vid)
        self.rec.departed(vid, vtype)
        policy = self.prep.selection.policy_for(vid, vtype)
        if policy is not None and self.opt.rl_share_pct is not None:
            self.share_candidates += 1
            if not in_rl_share(vid, self.opt.rl_share_pct, self.opt.seed):
                policy = None
        spec = sim.vehicle_param(vid, PROFILE_KEY) or sim.type_param(vtype, PROFILE_KEY)
        if policy is None and not spec:
            return
        speeds = None
        if spec:
            speeds = self._profile_speeds(vid, spec, t)
        if self.mode == "idm" and policy is not None:
            sim.set_type(vid, vtype + IDM_SUFFIX)
        if speeds is not None or (self.mode == "rl" and policy is not None):
            sim.set_speed_mode(vid, SPEED_MODE_ALL_CHECKS_OFF)
        style = None
        if policy is not None and is_styled(self.models[policy]):
            style = self._style(vid, vtype, policy)
        if policy is not None and self.mode == "rl":
            v_des = style["v_des"] if style and "v_des" in style else self.models[policy].params.v_des
            if sim.max_speed_mps(vid) < v_des - 1e-6:
                self._warn(
                    f"vehicle {vid!r}: vType {vtype!r} maxSpeed {sim.max_speed_mps(vid)} m/s caps the model's v_des {v_des} m/s"
                )
        delay = sim.depart_delay_s(vid)
        if delay > 0.5 * self.dt and (self.sc.vehicles.get(vid) is not None):
            self._late.append((vid, delay))
            if len(self._late) <= LATE_WARNINGS:
                self._warn(
                    f"vehicle {vid!r} was inserted {delay:.1f} s late: its departure is unsafe for its vType's "
                    "carFollowModel (SUMO's insertion check)"
                )
        role = "profile" if speeds is not None else self.mode
        self.vehicles[vid] = Vehicle(self.stats.new_slot(), vtype, policy, speeds, k, sim.min_gap_m(vid), role, t, style=style)
        if policy is not None and speeds is None:  # its mean following time gap, with the RL driver's g_min and v_des
            p = self.models[policy].params
            driver = {"g_min": p.g_min, "v_des": p.v_des, "T": p.T, "b_comf": p.b_comf, "a_max": p.a_max, **(style or {})}
            self.stats.set_driver(self.vehicles[vid].slot, driver["g_min"], driver["v_des"])
            self.look.add(vid, Driver(length_m=sim.length_m(vid), g_min_m=driver["g_min"], T_s=driver["T"],
                                      b_comf=driver["b_comf"], a_max=driver["a_max"], v_cap_mps=driver["v_des"],
                                      speed_factor=sim.speed_factor(vid), route=sim.route_edges(vid),
                                      has_stops=sim.next_stop(vid) is not None))
        prof = self._profiles.get(spec) if spec else None
        if isinstance(prof, CsvProfile):
            self.vehicles[vid].profile_file = str(prof.path)
        self._active.append(vid)
        self._dirty = True

    def _style(self, vid: str, vtype: str, policy: str) -> dict[str, float]:
        """The vehicle's driver style: its vType's (checked in ``prepare``), with the vehicle's or flow's own
        ``rlcf.*`` params on top."""
        style = self.prep.styles.get(vtype)
        flow = vid.rpartition(".")[0]
        own = self.sc.vehicle_params.get(vid) or (self.sc.vehicle_params.get(flow) if flow else None)
        if style is None or (own and any(key.startswith("rlcf.") for key in own)):
            style = vtype_style(self.models[policy], self.sc.vtypes.get(vtype), own, f"vehicle {vid!r}")
        return style

    def _profile_speeds(self, vid: str, spec: str, t: float) -> np.ndarray:
        if spec not in self._profiles:
            try:
                self._profiles[spec] = parse_profile(spec, self.sc.folder, self.dt)
            except ProfileError as exc:
                raise ScenarioError(f"vehicle {vid!r}: {exc}") from None
        prof = self._profiles[spec]
        v0 = float(self.sim.speeds_mps([vid])[0])
        horizon = self.end_s - t if self.end_s is not None else DEFAULT_OU_DURATION_S
        speeds = prof.speeds(v0, self.opt.seed, vid, horizon)
        if isinstance(prof, CsvProfile) and abs(speeds[0] - v0) > 0.1:
            self._warn(
                f"vehicle {vid!r} departs at {v0:.2f} m/s but its profile {prof.path.name} starts at {speeds[0]:.2f} m/s"
            )
        vmax = self.sim.max_speed_mps(vid)
        if speeds.max() > vmax + 1e-6:
            self._warn(
                f"vehicle {vid!r}: profile reaches {speeds.max():.2f} m/s, above its vType's maxSpeed {vmax} m/s (capped)"
            )
        return speeds

    def _warn(self, msg: str) -> None:
        if msg not in self.warnings:
            self.warnings.append(msg)

    def _rebuild(self) -> None:
        """Arrays over the active vehicles, recomputed only when the set changes."""
        ids = self._active
        veh = [self.vehicles[v] for v in ids]
        last = dict(zip(self._ids, self._prev_v.tolist())) if self._ids else {}
        self._prev_v = np.fromiter(map(last.get, ids, repeat(np.nan)), dtype=float, count=len(ids))
        self._ids = list(ids)
        self._index = {v: i for i, v in enumerate(ids)}
        self._slots = np.array([x.slot for x in veh], dtype=int)
        self._min_gaps = np.array([x.min_gap_m for x in veh])
        self._profiled = [(i, v) for i, (v, x) in enumerate(zip(ids, veh)) if x.profile is not None]
        groups: dict[str, list[int]] = {}
        if self.mode == "rl":
            for i, x in enumerate(veh):
                if x.profile is None and x.policy is not None:
                    groups.setdefault(x.policy, []).append(i)
        self._groups = [(p, np.array(idx), [ids[i] for i in idx]) for p, idx in groups.items()]
        self._group_styles = [
            {k: np.array([veh[i].style[k] for i in idx]) for k in veh[idx[0]].style} if veh[idx[0]].style else None
            for _, idx, _ in self._groups
        ]
        self._watched = np.array([i for i, x in enumerate(veh) if x.profile is None and x.policy is not None], dtype=int)
        self._watched_ids = [ids[i] for i in self._watched]
        self.look.unbind()
        self._driven = np.zeros(len(ids), dtype=bool)
        for _, idx, _ in self._groups:
            self._driven[idx] = True
        self._series_idx = np.array([i for i, x in enumerate(veh) if x.slot < SERIES_VEHICLES], dtype=int)
        self._dirty = False

    # -- one step of control ------------------------------------------------------------------------------------
    def _control(self, k: int, t: float) -> None:
        if self._dirty:
            self._rebuild()
        ids = self._ids
        if not ids:
            self._last = ()
            return
        sim = self.sim
        v = sim.speeds_mps(ids)
        # SUMO's acceleration is (v - v_prev) / dt: computed here from last step's readings, asked only for
        # vehicles not read then (just departed, back from a teleport)
        a = (v - self._prev_v) / self.dt
        fresh = np.flatnonzero(np.isnan(self._prev_v))
        if fresh.size:
            a[fresh] = sim.accelerations_mps2([ids[i] for i in fresh.tolist()])
        self._prev_v = v
        leaders, gap = sim.leaders(ids, self._min_gaps, LOOKAHEAD_M)
        if self.mode == "rl":
            self._keep_standing_leaders(leaders, gap, v)
        vl = self._leader_speeds(leaders, v)

        set_ids: list[str] = []
        set_v: list[np.ndarray] = []
        ended = []
        for i, vid in self._profiled:
            x = self.vehicles[vid]
            kk = k - x.start_step + 1
            if kk < x.profile.size:
                set_ids.append(vid)
                set_v.append(x.profile[kk : kk + 1])
            else:
                ended.append(vid)
        for vid in ended:
            self._end_profile(vid)
        if ended:  # same vehicles in the same order: only the groups change, the policy takes over this step
            self._rebuild()
        obey = self.mode == "rl"
        for (policy, idx, gids), style in zip(self._groups, self._group_styles):
            obs = self.look.scan(t, gids, idx, v, gap, vl, obey)
            set_ids += gids
            nv = next_speeds(self.models[policy], v[idx], a[idx], vl[idx], gap[idx], self.dt, style, obs)
            set_v.append(np.minimum(nv, self.look.speed_caps(gids, v[idx])))
        if not obey and self._watched.size:
            self.look.scan(t, self._watched_ids, self._watched, v, gap, vl, obey)
        if set_ids:
            sim.set_speeds(set_ids, np.concatenate(set_v))

        ttc = time_to_collision(gap, v, vl)
        self.stats.update(self._slots, v, a, gap, ttc, vl)
        if self._series_idx.size:
            s = self._series_idx
            self.rec.samples.append((t, self._slots[s], v[s], a[s], gap[s]))
        self._last = (v, a, leaders, gap, vl, self._driven.copy())

    def _keep_standing_leaders(self, leaders: list[str], gap: np.ndarray, v: np.ndarray) -> None:
        """A vehicle in a junction keeps last step's close leader (in place, in ``leaders`` and ``gap``, rows as
        ``_index`` numbers the controller's vehicles) while that one stands, if SUMO now names a farther one:
        ``getLeader`` can drop a standing leader whose back is still in the junction on a path beside the vehicle's
        that SUMO's collision check counts as its way (SUMO's example A10KW: a car merging from an on-ramp drove
        into the back of one standing there)."""
        kept, self._kept = self._kept, {}
        index = self._index
        for vid in self.look.inside:
            i = index.get(vid)
            if i is None:
                continue
            k = kept.get(vid)
            if k is not None and leaders[i] != k[0] and (est := k[1] - v[i] * self.dt) < gap[i]:
                speed = self.sim.speed_if_present_mps(k[0])
                if speed is not None and speed < KEPT_LEADER_STANDING_MPS:
                    leaders[i], gap[i] = k[0], est
            if leaders[i] and gap[i] < KEEP_LEADER_GAP_M:
                self._kept[vid] = (leaders[i], float(gap[i]))

    def _leader_speeds(self, leaders: list[str], v: np.ndarray) -> np.ndarray:
        """Leader speeds, m/s (NaN: no leader): from this step's readings, or asked of SUMO for unobserved leaders."""
        j = np.fromiter(map(self._index.get, leaders, repeat(-1)), dtype=int, count=len(leaders))
        vl = np.where(j >= 0, v[j], np.nan)
        unknown = [i for i in np.flatnonzero(j < 0).tolist() if leaders[i]]
        if unknown:
            vl[unknown] = self.sim.speeds_mps([leaders[i] for i in unknown])
        return vl

    def _end_profile(self, vid: str) -> None:
        """The profile is used up: the policy takes over if the vehicle is selected, else SUMO's model."""
        x = self.vehicles[vid]
        x.profile = None
        x.profile_end_s = self.sim.time_s()
        if not (self.mode == "rl" and x.policy is not None):
            self.sim.release(vid)

    # -- results --------------------------------------------------------------------------------------------------
    def metrics(self, wall_s: float) -> dict:
        """Everything ``metrics.json`` holds (SI units; ``None`` where a figure does not exist)."""
        if len(self._late) > LATE_WARNINGS:
            self._warn(
                f"{len(self._late) - LATE_WARNINGS} more vehicles were inserted late (up to "
                f"{max(d for _, d in self._late):.1f} s): SUMO's insertion check found no safe gap at their departure"
            )
        per_vehicle = vehicle_figures(self.vehicles, self.stats)
        return {
            "scenario": str(self.sc.path),
            "mode": self.mode,
            "policies": {k: v for k, v in sorted(self.prep.selection.types(self.sc).items())},
            "seed": self.opt.seed,
            "begin": self.begin_s,
            "end": round(self.end_time_s, 3),
            "steps": self.steps,
            "wall_s": round(wall_s, 3),
            "collisions": len(self.rec.collision_events),
            "collision_events": self.rec.collision_events[:1000],
            "teleports": self.teleports,
            **self.look.figures(),
            "arrived": sum(1 for m in per_vehicle.values() if m["policy"] is not None and m["arrival"] is not None),
            "controlled_vehicles": sum(1 for m in per_vehicle.values() if m["policy"] is not None),
            "rl_share": share_figures(per_vehicle, self.opt.rl_share_pct, self.share_candidates),
            "scale": self.opt.scale,
            **fleet_figures(per_vehicle, self.rec.spread),
            "detectors": {
                d: {"lane": self._loop_where[d][0], "pos": self._loop_where[d][1], **c.summary(self.end_time_s)}
                for d, c in self.loops.items()
            },
            "sections": section_flows(self.loops, self._loop_edge, self.begin_s, self.end_time_s) if self.loops else {},
            "vehicles": per_vehicle,
            "warnings": self.warnings,
        }

    def series(self) -> dict:
        """Time series for the plots (:meth:`Recorder.series`)."""
        return self.rec.series(self.vehicles, self.loops, self._loop_edge, self.begin_s, self.end_time_s)


@contextmanager
def _sumo_output_to(log_path: Path | None):
    """Send SUMO's console chatter (C++ stdout/stderr) to ``log_path``; yields a stream for the progress bar."""
    if log_path is None:
        yield None
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved_out, saved_err = os.dup(1), os.dup(2)
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    progress = os.fdopen(os.dup(saved_err), "w")
    try:
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        yield progress
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved_out, 1)
        os.dup2(saved_err, 2)
        for f in (fd, saved_out, saved_err):
            os.close(f)
        progress.close()


def simulate(prep: Prepared, mode: str, out_dir: Path, options: RunOptions, capture_log: bool = False) -> dict:
    """Run one simulation in this process, writing ``trajectories.csv`` into ``out_dir``.

    Returns ``{"metrics": ..., "series": ...}``. With ``capture_log``, SUMO's
    console output goes to ``out_dir/sumo.log`` (worker processes do this).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    models = load_policies(prep.selection)
    if not options.emergency_brake:
        models = {k: m.policies_only() for k, m in models.items()}
    extra = []
    if mode == "idm":
        add = out_dir / "idm_vtypes.add.xml"
        add.write_text(idm_vtypes_xml(prep.selection.types(prep.scenario), prep.scenario, models, prep.styles))
        extra.append(add)
    config = run_config(prep.scenario, options, out_dir)
    args = sumo_args(prep.scenario, options, extra, out_dir / "tripinfo.xml", config)
    traj = (out_dir / "trajectories.csv").open("w", newline="") if options.trajectory_period_s > 0 else None
    try:
        with _sumo_output_to(out_dir / "sumo.log" if capture_log else None) as progress:
            t0 = time.perf_counter()
            with Simulation(args, gui=options.gui) as sim:
                ctl = Controller(sim, prep, models, mode, options, traj, progress)
                ctl.run()
            wall = time.perf_counter() - t0
    finally:
        if traj:
            traj.close()
    metrics = ctl.metrics(wall)
    selected = {k for k, m in metrics["vehicles"].items() if m["policy"] is not None}
    metrics.update(tripinfo_figures(out_dir / "tripinfo.xml", selected))
    return {"metrics": metrics, "series": ctl.series()}
