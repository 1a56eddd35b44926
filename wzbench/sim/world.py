"""World: one compiled layout, stepped at 20 Hz (contracts: docs/contracts.md, World section).

Tick order (World.step):
 1. validate the control (AgentFault on NaN / out of range; the world is untouched);
 2. propose the ego motion (powertrain + exact bicycle arc) and advance traffic (IDM, merges);
 3. ego vs blocking static objects (barriers, fences, work vehicles, parked cars): separating-axis test on the
    broad-phase candidates; if the move would push the ego deeper into one, the ego stops at the first
    touching point along its arc (bisection) with speed 0 (a crash: impulse = mass * speed);
 4. ego vs traffic: an overlap that deepens stops both (impulse = reduced mass * closing speed);
 5. pushable devices near any vehicle (or near a moving device) enter the pymunk space; the space is stepped
    (kinematic vehicles, substeps) only while it holds one; resting far devices leave it again;
 6. contact events for the ego, one per object, with ``onset`` True on the first tick of a contact (a contact
    is continuous across gaps of up to CONTACT_GAP_TICKS ticks, so pymunk's micro-bounces are not new onsets).

Broad phase: ``broadphase="grid"`` (default) queries a spatial hash; ``"allpairs"`` offers every object to the
same exact tests. Both give bit-identical trajectories (tests/test_sim_determinism.py).
"""
from __future__ import annotations

import hashlib
import math
import os
import struct
from dataclasses import dataclass

import numpy as np

from wzbench import geometry as G
from wzbench.clock import DT
from wzbench.control import Control
from wzbench.errors import AgentFault, InputError
from wzbench.scenarios import model as M
from wzbench.sim import physics
from wzbench.sim import vehicle as V
from wzbench.sim.grid import AllPairs, Grid
from wzbench.sim.road import build_network, build_paths
from wzbench.sim.movers import Walker
from wzbench.sim.signals import ControlMachine, Mover, stop_rules
from wzbench.sim.traffic import PULL_OUT_GAP_S, WORK_VEHICLE, TrafficVehicle, step_traffic
from wzbench.sim.tyres import DEFAULT_WEATHER_MODEL, WEATHER_MODELS, grip_limit
from wzbench.tables import DeviceArrays

EGO_KEY = -1
TRAFFIC_ID0 = 1000
ACTIVATION_MARGIN = 0.3  # m around a vehicle's swept footprint within which pushable devices join the space
TOUCH_TOL = 0.02  # m: a static object this close to the ego counts as still in contact
CONTACT_GAP_TICKS = 3
WORKER_MASS = 80.0
REDUCED_MASS_TRAFFIC = 0.5 * V.MASS  # ego and a traffic car of the same mass

PROP_BLUEPRINTS = {
    "work_vehicle": "static.prop.workvehicle",
    "parked_car": "static.prop.parkedcar",
    "sign": "static.prop.warningconstruction",
    "worker": "walker.pedestrian.worker",
    "flagger": "walker.pedestrian.flagger",
    "temporary_signal": "static.prop.temporarysignal",
}
TRAFFIC_BLUEPRINT = "vehicle.lincoln.mkz_2020"


@dataclass(frozen=True)
class ContactEvent:
    tick: int
    time: float
    other_id: int
    other_class: str  # "static" | "vehicle" | "pedestrian"
    other_type: str
    blueprint: str
    x: float
    y: float
    z: float
    impulse: float  # N*s
    ego_speed: float  # m/s, at the start of the tick (before any crash stop)
    onset: bool = True  # first tick of this contact


def compile(layout: M.Layout | str | os.PathLike, seed: int = 0, traffic: bool = True, *,
            broadphase: str = "grid", weather: str = "clear_day", weather_model: str = DEFAULT_WEATHER_MODEL) -> "World":
    """Build a World from a Layout (or a layout file path). Raises InputError for an invalid layout."""
    if not isinstance(layout, M.Layout):
        from wzbench.scenarios.layout_io import load_layout

        layout = load_layout(layout)
    return World(layout, seed, traffic=traffic, broadphase=broadphase, weather=weather, weather_model=weather_model)


def _check_layout(layout: M.Layout, source: str, paths: dict) -> None:
    for i, d in enumerate(layout.devices):
        if d.type not in M.DEVICE_SIZES:
            raise InputError(source, f"devices[{i}].type",
                             f"unknown value {d.type!r} (allowed: {', '.join(M.DEVICE_TYPES)})")
        for f in ("x", "y", "yaw_deg", "length", "width", "height"):
            if not math.isfinite(getattr(d, f)):
                raise InputError(source, f"devices[{i}].{f}", "must be a finite number")
    for i, p in enumerate(layout.props):
        if p.kind not in M.PROP_KINDS:
            raise InputError(source, f"props[{i}].kind",
                             f"unknown value {p.kind!r} (allowed: {', '.join(M.PROP_KINDS)})")
    for i, ln in enumerate(layout.road.lanes):
        if len(ln.centre) < 2:
            raise InputError(source, f"road.lanes[{i}].centre", "needs at least 2 points")
        for side in ("left_line", "right_line"):
            if getattr(ln, side) not in M.LINE_TYPES:
                raise InputError(source, f"road.lanes[{i}].{side}",
                                 f"unknown value {getattr(ln, side)!r} (allowed: {', '.join(M.LINE_TYPES)})")
    ids = [d.device_id for d in layout.devices] + [p.prop_id for p in layout.props]
    if len(ids) != len(set(ids)):
        raise InputError(source, "devices", "device/prop ids must be unique")
    if any(i >= TRAFFIC_ID0 for i in ids):
        raise InputError(source, "devices", f"device/prop ids must be < {TRAFFIC_ID0} (traffic ids start there)")
    for i, t in enumerate(layout.traffic):
        if t.path not in paths:
            raise InputError(source, f"traffic[{i}].path",
                             f"unknown path {t.path!r} (allowed: {', '.join(sorted(paths))})")
    if len(layout.route.waypoints) < 2:
        raise InputError(source, "route.waypoints", "needs at least 2 points")


class World:
    dt = DT

    def __init__(self, layout: M.Layout, seed: int = 0, traffic: bool = True, broadphase: str = "grid",
                 weather: str = "clear_day", weather_model: str = DEFAULT_WEATHER_MODEL):
        source = f"layout {layout.layout_id}"
        if broadphase not in ("grid", "allpairs"):
            raise InputError("compile", "broadphase", f"unknown value {broadphase!r} (allowed: grid, allpairs)")
        if weather not in M.WEATHER_IDS:
            raise InputError("compile", "weather", f"unknown value {weather!r} (allowed: {', '.join(M.WEATHER_IDS)})")
        self.layout = layout
        self.seed = int(seed)
        if weather_model not in WEATHER_MODELS:
            raise InputError("compile", "weather_model", f"unknown value {weather_model!r} (allowed: "
                                                         f"{', '.join(WEATHER_MODELS)})")
        self.weather = weather
        self.weather_model = weather_model
        self.grip = grip_limit(M.WEATHERS[weather], weather_model)  # m/s^2 a tyre transmits; None: no limit
        self.broadphase = broadphase
        self.rng = np.random.default_rng(self.seed)
        self.paths = build_paths(layout)
        _check_layout(layout, source, self.paths)
        self.network, self.lane_index = build_network(layout, source)
        self.tick = 0
        self.route_xy = G.as_points(layout.route.waypoints)
        self.closed_area = np.asarray(layout.work_zone.closed_area, dtype=float).reshape(-1, 2)

        # ---- objects: devices then props, one table
        devs, props = layout.devices, layout.props
        self._nd = nd = len(devs)
        rows = [(d.device_id, d.type, d.x, d.y, math.radians(d.yaw_deg), d.length, d.width, d.height,
                 M.DEVICE_BLUEPRINTS[d.type], "static", 0 if d.type in M.POINT_DEVICES else 1) for d in devs]
        for p in props:
            mob = {"work_vehicle": 1, "parked_car": 1, "sign": 0, "worker": 2, "flagger": 2,
                   "temporary_signal": 1}[p.kind]
            rows.append((p.prop_id, p.kind, p.x, p.y, math.radians(p.yaw_deg), p.length, p.width, p.height,
                         PROP_BLUEPRINTS[p.kind], "pedestrian" if p.kind in ("worker", "flagger") else "static", mob))
        n = len(rows)
        col = list(zip(*rows)) if rows else [()] * 11
        self._ids = np.array(col[0], dtype=np.int64)
        self._types = np.array(col[1], dtype=object)
        self._xy = np.column_stack([np.array(col[2], float), np.array(col[3], float)]).reshape(n, 2)
        self._yaw = np.array(col[4], dtype=float)
        self._len = np.array(col[5], dtype=float)
        self._wid = np.array(col[6], dtype=float)
        self._hgt = np.array(col[7], dtype=float)
        self._bp = np.array(col[8], dtype=object)
        self._cls = np.array(col[9], dtype=object)
        self._mob = np.array(col[10], dtype=np.int8)
        self._vel = np.zeros((n, 2))
        self._angvel = np.zeros(n)
        self._knocked = np.zeros(n, dtype=bool)
        self._rad = 0.5 * np.sqrt(self._len ** 2 + self._wid ** 2)
        self._rmax = float(self._rad.max()) if n else 0.0
        self._cos, self._sin = np.cos(self._yaw), np.sin(self._yaw)  # of fixed objects (never updated)
        self._hl, self._hw = 0.5 * self._len, 0.5 * self._wid
        self._id_to_idx = {int(k): i for i, k in enumerate(self._ids)}
        self.devices = self._arrays(slice(0, nd))
        self.props = self._arrays(slice(nd, n))
        grid_cls = Grid if broadphase == "grid" else AllPairs
        self._dyn_idx = np.nonzero(self._mob == 0)[0]  # pushable objects (pymunk dynamic bodies)
        self._fix_idx = np.nonzero(self._mob >= 1)[0]  # blocking statics and workers (separating-axis tests)
        self._grid_dyn = grid_cls(self._xy[self._dyn_idx])
        # walking workers (v4) move every tick: they stay out of the fixed objects' grid and are checked each tick
        self.objects_version = 0
        self.walkers = [(self._id_to_idx[w.prop_id], Walker(w)) for w in layout.walks if w.prop_id in self._id_to_idx]
        self._walk_idx = np.array(sorted(i for i, _ in self.walkers), dtype=np.int64)
        if len(self._walk_idx):
            self._fix_idx = np.setdiff1d(self._fix_idx, self._walk_idx)
            self._place_walkers(0.0)
        self._grid_fix = grid_cls(self._xy[self._fix_idx])
        self._dyn_pos = {int(i): k for k, i in enumerate(self._dyn_idx)}
        self._rmax_fix = float(self._rad[self._fix_idx].max()) if len(self._fix_idx) else 0.0
        self._rmax_dyn = float(self._rad[self._dyn_idx].max()) if len(self._dyn_idx) else 0.0
        self._phys = physics.Physics(self._xy, self._yaw, self._len, self._wid, list(self._types), self._mob)

        # ---- ego
        sx, sy, syaw = layout.route.start[:3]
        self.ego = V.EgoState(float(sx), float(sy), math.radians(float(syaw)))
        self._phys.add_vehicle(EGO_KEY, self.ego.x, self.ego.y, self.ego.yaw, V.LENGTH, V.WIDTH)

        # ---- traffic
        self._traffic: list[TrafficVehicle] = []
        if traffic:
            for k, spec in enumerate(layout.traffic):
                path = self.paths[spec.path]
                tv = TrafficVehicle(TRAFFIC_ID0 + k, spec.kind, 0.0, 0.0, 0.0, 0.0, spec.length, spec.width, path,
                                    s=spec.s0, v0=spec.speed * float(self.rng.uniform(0.95, 1.05)),
                                    t_headway=float(self.rng.uniform(1.2, 1.8)))
                tv.speed = tv.v0
                tv.target = self._merge_target(path)
                if spec.kind == WORK_VEHICLE:  # parked beside its path until it takes its gap (v4)
                    tv.speed, tv.parked, tv.gap_s = 0.0, True, PULL_OUT_GAP_S
                    tv.offset0, tv.lc_s0, tv.lc_len = spec.offset, spec.s0, spec.pull_out
                tv.place()
                self._traffic.append(tv)
                self._phys.add_vehicle(tv.vehicle_id, tv.x, tv.y, tv.yaw, tv.length, tv.width)
        self.controls = [ControlMachine(c) for c in layout.controls]  # flaggers / temporary signals (v4)
        self._last_touch: dict[int, int] = {}
        self.last_events: list[ContactEvent] = []
        self.objects_version = 0  # +1 on every tick that moved a device or prop (lets observers cache copies)

    # ------------------------------------------------------------------ public views
    @property
    def time(self) -> float:
        return self.tick * DT

    @property
    def traffic(self) -> list[TrafficVehicle]:
        return [v for v in self._traffic if v.active]

    def _arrays(self, sl: slice) -> DeviceArrays:
        return DeviceArrays(self._ids[sl], self._types[sl], self._xy[sl], self._yaw[sl], self._len[sl],
                            self._wid[sl], self._hgt[sl], self._knocked[sl], self._bp[sl], self._cls[sl])

    def objects_near(self, x: float, y: float, radius: float) -> np.ndarray:
        """Ids of devices and props whose footprint comes within `radius` of (x, y) (uses the broad phase)."""
        r = radius + self._rmax
        idx = np.concatenate([self._dyn_idx[self._grid_dyn.query(x - r, y - r, x + r, y + r)],
                              self._fix_idx[self._grid_fix.query(x - r, y - r, x + r, y + r)], self._walk_idx])
        if len(idx) == 0:
            return np.zeros(0, dtype=np.int64)
        d = G.point_rect_distance(x, y, self._xy[idx, 0], self._xy[idx, 1], self._yaw[idx], self._len[idx],
                                  self._wid[idx])
        return self._ids[idx[d <= radius]]

    def state_hash(self) -> str:
        h = hashlib.sha256()
        h.update(struct.pack("<q", self.tick))
        h.update(np.array(self.ego.as_tuple(), dtype=float).tobytes())
        for v in self._traffic:
            h.update(np.array(v.as_tuple(), dtype=float).tobytes())
            h.update(v.path.name.encode())
        for arr in (self._xy, self._yaw, self._vel, self._angvel, self._hgt):
            h.update(np.ascontiguousarray(arr).tobytes())
        h.update(self._knocked.tobytes())
        for mc in self.controls:  # none in v2 layouts: their hashes are as before
            h.update(struct.pack("<qdd", mc.index, mc.elapsed, mc.held))
        return h.hexdigest()

    def render_topdown(self, width_px: int = 640, height_px: int = 480, metres_per_px: float = 0.25,
                       centre_xy=None) -> np.ndarray:
        from wzbench.sim.render import render_topdown

        return render_topdown(self, width_px, height_px, metres_per_px, centre_xy)

    # ------------------------------------------------------------------ setup helpers
    def _merge_target(self, path):
        """Open corridor lane a vehicle on a closed lane merges into: same direction, laterally nearest to the
        lane end (within 2.5 lane widths) that goes on furthest past it (then the nearest); None if the lane is
        open. A closed lane with no such corridor (e.g. the closed oncoming lane of a two-lane road, where a
        flagger would alternate traffic) has no target: its traffic stops at the lane end."""
        if not math.isfinite(path.lane_end):
            return None
        x, y, _ = path.pose(path.lane_end)
        best, best_d = None, (math.inf, math.inf)
        for name in sorted(self.paths):
            p = self.paths[name]
            if not name.startswith("corridor:") or p.direction != path.direction:
                continue
            s_c, lat = p.project(np.array([[x, y]]))
            d, rest = abs(float(lat[0])), p.length - float(s_c[0])
            key = (-math.floor(rest / 20.0), d)  # goes on furthest (20 m bins), then laterally nearest
            if d < 2.5 * path.width and float(s_c[0]) > -5.0 and rest > 10.0 and key < best_d:
                best, best_d = p, key
        return best

    # ------------------------------------------------------------------ tick
    def step(self, control: Control) -> list[ContactEvent]:
        if not isinstance(control, Control):
            raise AgentFault(f"control must be a wzbench.control.Control, got {type(control).__name__}")
        c = control.validated()
        e = self.ego
        x0, y0, yaw0, v0 = e.x, e.y, e.yaw, e.speed
        delta = c.steer * V.MAX_STEER
        if self.grip is None:
            beta = V.slip_angle(delta)
            v1, ds = V.longitudinal(v0, c.throttle, c.brake, c.hand_brake, c.reverse, DT)
        else:
            v1, ds, beta = V.gripped_step(v0, c.throttle, c.brake, c.hand_brake, c.reverse, delta, self.grip, DT)
        x1, y1, yaw1 = V.arc_pose(x0, y0, yaw0, beta, ds)

        snaps = [(tv, (tv.path, tv.s, tv.speed, tv.offset0, tv.lc_s0, tv.lc_len, tv.target, tv.merged, tv.x, tv.y,
                       tv.yaw, tv.active)) for tv in self._traffic]
        step_traffic(self._traffic, (EGO_KEY, x0, y0, v0, yaw0, V.LENGTH, V.WIDTH), DT, self.grip,
                     stop_rules(self.controls) if self.controls else ())

        tick = self.tick + 1
        frac = 1.0  # fraction of the proposed ego motion actually driven (< 1 after a crash)
        touching: dict[int, list] = {}  # object index or traffic id -> [impulse, x, y]

        # ---- ego vs blocking / pedestrian objects (separating axes), crash stop
        reach = abs(ds) + 1.0
        r = 0.5 * math.hypot(V.LENGTH, V.WIDTH) + reach + self._rmax_fix
        mx, my = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        cand = self._fix_idx[self._grid_fix.query(mx - r, my - r, mx + r, my + r)]
        if len(self._walk_idx):
            self._place_walkers((self.tick + 1) * DT)  # where the walkers are at the end of this tick
            cand = np.concatenate([cand, self._walk_idx])
        if len(cand):
            dx, dy = self._xy[cand, 0] - mx, self._xy[cand, 1] - my
            rr = self._rad[cand] + 0.5 * math.hypot(V.LENGTH, V.WIDTH) + reach
            cand = cand[dx * dx + dy * dy <= rr * rr]
        if len(cand):
            d0 = self._depth(x0, y0, yaw0, cand)
            d1 = self._depth(x1, y1, yaw1, cand)
            block = self._mob[cand] == 1
            worse = block & (d1 > np.maximum(d0, 0.0) + 1e-9)
            if worse.any():
                lo, hi = 0.0, 1.0
                for _ in range(12):
                    mid = 0.5 * (lo + hi)
                    xm, ym, am = V.arc_pose(x0, y0, yaw0, beta, ds, mid)
                    dm = self._depth(xm, ym, am, cand)
                    if (block & (dm > np.maximum(d0, 0.0) + 1e-9)).any():
                        hi = mid
                    else:
                        lo = mid
                frac = lo
                x1, y1, yaw1 = V.arc_pose(x0, y0, yaw0, beta, ds, lo)
                v1 = 0.0
                d1 = self._depth(x1, y1, yaw1, cand)
            for k in np.nonzero(d1 > -TOUCH_TOL)[0]:
                i = int(cand[k])
                if self._mob[i] == 1:
                    imp = V.MASS * abs(v0) if worse.any() and worse[k] else 0.0
                else:
                    imp = WORKER_MASS * abs(v0)
                cx, cy = G.closest_point_on_rects(x1, y1, self._xy[i, 0], self._xy[i, 1], self._yaw[i],
                                                  self._len[i], self._wid[i])
                touching[i] = [imp, float(cx), float(cy)]

        # ---- ego vs traffic
        r_ego = 0.5 * math.hypot(V.LENGTH, V.WIDTH) + TOUCH_TOL
        if self._traffic:
            for (tv, snap) in snaps:
                if not tv.active:
                    continue
                rr = r_ego + 0.5 * math.hypot(tv.length, tv.width)
                if (tv.x - x1) ** 2 + (tv.y - y1) ** 2 > rr * rr:
                    continue
                dn = self._depth_rect(x1, y1, yaw1, tv.x, tv.y, tv.yaw, tv.length, tv.width)
                if dn <= -TOUCH_TOL:
                    continue
                do = self._depth_rect(x0, y0, yaw0, snap[8], snap[9], snap[10], tv.length, tv.width)
                imp = 0.0
                if dn > max(do, 0.0) + 1e-9:  # a crash
                    closing = math.hypot(v0 * math.cos(yaw0) - snap[2] * math.cos(snap[10]),
                                         v0 * math.sin(yaw0) - snap[2] * math.sin(snap[10]))
                    imp = REDUCED_MASS_TRAFFIC * closing
                    ds_ = self._depth_rect(x0, y0, yaw0, tv.x, tv.y, tv.yaw, tv.length, tv.width)
                    if ds_ > max(do, 0.0) + 1e-9:  # the traffic car drove into the ego: it stops where it was
                        (tv.path, tv.s, _sp, tv.offset0, tv.lc_s0, tv.lc_len, tv.target, tv.merged, tv.x, tv.y,
                         tv.yaw, tv.active) = snap
                        tv.speed = 0.0
                    ref = max(do, 0.0) + 1e-9
                    lo, hi = 0.0, 1.0
                    for _ in range(12):  # the ego stops at the first touching point along its arc
                        mid = 0.5 * (lo + hi)
                        xm, ym, am = V.arc_pose(x0, y0, yaw0, beta, ds, mid)
                        if self._depth_rect(xm, ym, am, tv.x, tv.y, tv.yaw, tv.length, tv.width) > ref:
                            hi = mid
                        else:
                            lo = mid
                    if self._depth_rect(x0, y0, yaw0, tv.x, tv.y, tv.yaw, tv.length, tv.width) > ref:
                        lo = 0.0
                    frac = min(frac, lo)
                    x1, y1, yaw1 = V.arc_pose(x0, y0, yaw0, beta, ds, frac)
                    v1 = 0.0
                cx, cy = G.closest_point_on_rects(x1, y1, tv.x, tv.y, tv.yaw, tv.length, tv.width)
                touching[tv.vehicle_id + 10 ** 9] = [imp, float(cx), float(cy)]

        # ---- commit the ego
        dyaw = math.remainder(yaw1 - yaw0, 2 * math.pi)
        e.x, e.y, e.yaw = x1, y1, math.remainder(yaw1, 2 * math.pi)
        e.accel = (v1 - v0) / DT
        e.speed = v1
        e.steer_angle = delta

        # ---- pushable devices: activation, pymunk, sync
        kin = [(EGO_KEY, x0, y0, yaw0, x1, y1, yaw0 + dyaw, V.LENGTH, V.WIDTH)]
        for tv, snap in snaps:
            if tv.active:
                kin.append((tv.vehicle_id, snap[8], snap[9], snap[10], tv.x, tv.y,
                            snap[10] + math.remainder(tv.yaw - snap[10], 2 * math.pi), tv.length, tv.width))
            elif tv.vehicle_id in self._phys.kinematic:
                self._phys.remove_vehicle(tv.vehicle_id)
        want, max_disp = self._activate(kin)
        self._phys.set_active(want, self._xy, self._yaw)
        if want:
            self.objects_version += 1
            n_sub = min(physics.MAX_SUBSTEPS, max(1, math.ceil(max_disp / physics.SUBSTEP_MAX_DISP)))
            hits = self._phys.step(DT, n_sub, [k[:7] for k in kin], EGO_KEY)
            self._phys.sync(DT, self._xy, self._yaw, self._vel, self._angvel, self._knocked, self._rad)
            for i in want:
                self._grid_dyn.move(self._dyn_pos[i], self._xy[i, 0], self._xy[i, 1])
                if self._knocked[i] and self._hgt[i] > self._wid[i]:
                    self._hgt[i] = self._wid[i]  # lies on its side
            for i, rec in hits.items():
                touching[i] = rec

        # ---- events
        events = []
        speed0 = abs(v0)
        for key in sorted(touching):
            imp, cx, cy = touching[key]
            if key >= 10 ** 9:
                oid, ocls, otype, bp, z = key - 10 ** 9, "vehicle", "vehicle", TRAFFIC_BLUEPRINT, 0.5
            else:
                oid = int(self._ids[key])
                ocls, otype, bp = str(self._cls[key]), str(self._types[key]), str(self._bp[key])
                z = 0.5 * min(float(self._hgt[key]), 1.0)
            last = self._last_touch.get(oid)
            onset = last is None or tick - last > CONTACT_GAP_TICKS
            self._last_touch[oid] = tick
            events.append(ContactEvent(tick, tick * DT, oid, ocls, otype, bp, cx, cy, z, float(imp), speed0, onset))
        self.tick = tick
        self.last_events = events
        if self.controls:
            movers = [Mover(e.x, e.y, e.yaw, e.speed)] + [Mover(v.x, v.y, v.yaw, v.speed) for v in self._traffic
                                                          if v.active]
            for mc in self.controls:
                mc.step(DT, movers)
        return events

    # ------------------------------------------------------------------ internals
    def _place_walkers(self, t: float) -> None:
        """Move the walking workers to their poses at time t (a new objects_version when any moved)."""
        moved = False
        for i, w in self.walkers:
            x, y, yaw = w.pose(t)
            if (x, y) != (self._xy[i, 0], self._xy[i, 1]):
                moved = True
            self._xy[i] = (x, y)
            self._yaw[i] = yaw
            self._cos[i], self._sin[i] = math.cos(yaw), math.sin(yaw)
        if moved:
            self.objects_version += 1

    def _depth(self, x: float, y: float, yaw: float, idx: np.ndarray) -> np.ndarray:
        """Penetration depth of the ego box at (x, y, yaw) into the fixed objects idx (> 0: overlap)."""
        return G.obb_overlap_depth(x, y, math.cos(yaw), math.sin(yaw), 0.5 * V.LENGTH, 0.5 * V.WIDTH,
                                   self._xy[idx, 0], self._xy[idx, 1], self._cos[idx], self._sin[idx],
                                   self._hl[idx], self._hw[idx])

    @staticmethod
    def _depth_rect(x, y, yaw, ox, oy, oyaw, olen, owid) -> float:
        d = G.obb_overlap_depth(x, y, math.cos(yaw), math.sin(yaw), 0.5 * V.LENGTH, 0.5 * V.WIDTH, ox, oy,
                                math.cos(oyaw), math.sin(oyaw), 0.5 * olen, 0.5 * owid)
        return float(d)

    def _activate(self, kin: list[tuple]) -> tuple[list[int], float]:
        """Sorted indices of pushable objects that must be simulated this tick, and the largest displacement.

        Exact rule (the same for both broad phases): a pushable object joins when its centre is within its
        radius + ACTIVATION_MARGIN of a vehicle's footprint box stretched over the tick's motion, or within
        reach of a moving pushable object; it stays while it moves.
        """
        want: set[int] = set()
        max_disp = 0.0
        grid, dyn, xy, rad = self._grid_dyn, self._dyn_idx, self._xy, self._rad
        for _key, x0, y0, a0, x1, y1, a1, ln, wd in kin:
            disp = math.hypot(x1 - x0, y1 - y0)
            turn = 0.5 * math.hypot(ln, wd) * abs(a1 - a0)
            max_disp = max(max_disp, disp + turn)
            hl = 0.5 * ln + 0.5 * disp + turn + ACTIVATION_MARGIN
            hw = 0.5 * wd + turn + ACTIVATION_MARGIN
            mx, my = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
            r = math.hypot(hl, hw) + self._rmax_dyn
            cand = grid.query(mx - r, my - r, mx + r, my + r)
            if not len(cand):
                continue
            cand = dyn[cand]
            c, s = math.cos(a1), math.sin(a1)
            dx, dy = xy[cand, 0] - mx, xy[cand, 1] - my
            lx = np.abs(dx * c + dy * s)
            ly = np.abs(dy * c - dx * s)
            hit = (lx <= hl + rad[cand]) & (ly <= hw + rad[cand])
            want.update(cand[hit].tolist())
        for i in self._phys.active:
            vx, vy = self._vel[i]
            sp = math.hypot(vx, vy)
            if sp == 0.0 and self._angvel[i] == 0.0:
                continue
            want.add(i)
            max_disp = max(max_disp, sp * DT + abs(self._angvel[i]) * DT * rad[i])
            reach = sp * DT + abs(self._angvel[i]) * DT * rad[i] + rad[i] + ACTIVATION_MARGIN
            r = reach + self._rmax_dyn
            cand = grid.query(xy[i, 0] - r, xy[i, 1] - r, xy[i, 0] + r, xy[i, 1] + r)
            if not len(cand):
                continue
            cand = dyn[cand]
            dx, dy = xy[cand, 0] - xy[i, 0], xy[cand, 1] - xy[i, 1]
            rr = reach + rad[cand]
            want.update(cand[dx * dx + dy * dy <= rr * rr].tolist())
        return sorted(want), max_disp
