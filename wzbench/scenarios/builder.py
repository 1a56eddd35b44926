"""Low-level layout assembly in the road frame: lanes, device lines, props, corridor, options, route.

Recipes (wzbench.scenarios.recipes) decide *what* goes where in station/offset terms; this module turns
those decisions into world-frame model objects with the MUTCD spacing rules and seeded placement noise.
"""
from __future__ import annotations

import math

import numpy as np

from wzbench.geometry import cumulative_length, headings, resample
from wzbench.scenarios import model as M
from wzbench.scenarios.frenet import Profile, ReferenceLine, sample_profile
from wzbench.scenarios.towns import RoadDraw

LONG_NOISE = 0.4  # m, longitudinal placement noise (spec: +-0.5)
LAT_NOISE = 0.1  # m, lateral placement noise (spec: +-0.1-0.2)
LINE_JOINT = 0.1  # m between line-device segments
WALK_FACE_GAP = 0.5  # m (+ U(0, 0.5)) from the device line's work-side face to a walking worker's edge
PROP_SIZES = {  # length, width, height
    "work_vehicle": (6.5, 2.4, 3.0),
    "worker": (0.6, 0.6, 1.8),
    "parked_car": (4.6, 1.9, 1.5),
    "sign": (0.3, 1.2, 2.1),
    "flagger": (0.6, 0.9, 2.1),  # a worker with a STOP / SLOW paddle (18 in across, MUTCD 6E.03) on a 2 m staff
    "temporary_signal": (2.5, 1.6, 4.5),  # trailer-mounted signal: two 12 in heads on a mast (MUTCD 4D.07, 6F.84)
}
# which device lines a spec's work_zone.device_spacing_m spaces (its taper_m or tangent_m); downstream and one-lane
# tapers keep their devices about 20 ft apart
SPACED_ELEMENTS = {"shoulder_taper": "taper", "merging_taper": "taper", "shifting_taper": "taper",
                   "return_taper": "taper", "crossover": "taper", "buffer": "tangent", "work_space": "tangent",
                   "two_way_section": "tangent"}


class LayoutBuilder:
    """Collects world-frame objects for one layout; ids are assigned in insertion order."""

    def __init__(self, ref: ReferenceLine, road: RoadDraw, rng: np.random.Generator,
                 spacing: dict[str, float] | None = None):
        self.ref = ref
        self.road = road
        self.rng = rng
        self.lanes: list[M.Lane] = []
        self.devices: list[M.Device] = []
        self.props: list[M.Prop] = []
        self.elements: list[M.ZoneElement] = []
        self.corridor: list[M.CorridorLane] = []
        self.options: list[M.TrajectoryOption] = []
        self.traffic: list[M.TrafficSpec] = []
        self.closed_polys: list[np.ndarray] = []
        self.worker_spots: list[tuple] = []  # (prop_id, s, d, s_a, s_b, d_inner, side, room) of work_space_props
        self.asked_walks: dict[int, float] = {}  # prop_id -> walk length (m, 0: stands) of a spec's workers
        self.spacing = dict(spacing or {})  # "taper" / "tangent" -> the longest gap asked between devices, m
        self.spaced: set[str] = set()  # the classes of SPACED_ELEMENTS placed at the asked spacing
        self.unspaced: dict[str, tuple[str, str]] = {}  # class -> (element, line device) laid end to end instead
        self.stations: dict[int, float] = {}  # device_id -> the station of its centre (device_line)
        self._next_id = 1

    # ---- map lanes -------------------------------------------------------------------------------
    def add_lane(self, lane_id: str, kind: str, direction: int, width: float, profile: Profile,
                 left_line: str, right_line: str, s0: float = 0.0, s1: float | None = None,
                 speed_limit: float | None = None) -> M.Lane:
        s1 = self.ref.length if s1 is None else s1
        centre = sample_profile(self.ref, profile, s0, s1, spacing=2.0, reverse=direction < 0)
        constant = all(abs(k[1] - profile.knots[0][1]) < 1e-9 for k in profile.knots)
        geometry = self._geometry(profile.knots[0][1], s0, s1, direction) if constant else {"kind": "poly"}
        if direction < 0:  # lines are named in the lane's own direction of travel
            left_line, right_line = right_line, left_line
        lane = M.Lane(lane_id=lane_id, kind=kind, direction=direction, width=width,
                      offset=float(profile(np.array([s0]))[0]), left_line=left_line, right_line=right_line,
                      speed_limit=speed_limit or self.road.speed, geometry=geometry,
                      centre=centre.tolist(), s_start=s0, s_end=s1)
        self.lanes.append(lane)
        return lane

    def _geometry(self, d: float, s0: float, s1: float, direction: int) -> dict:
        """Exact highway-env lane pieces for a constant-offset lane: straight and circular sections."""
        sections = []
        for kind, a, b, k in self.ref.sections(s0, s1):
            pa, pb = self.ref.to_world(np.array([a, b]), np.array([d, d]))
            if kind == "straight":
                sec = {"kind": "straight", "start": pa.tolist(), "end": pb.tolist()}
                if direction < 0:
                    sec["start"], sec["end"] = sec["end"], sec["start"]
            else:
                _, _, yaw_a = self.ref.pose(np.array([a]))
                xa, ya, _ = self.ref.pose(np.array([a]))
                r_ref = 1.0 / abs(k)
                side = 1.0 if k > 0 else -1.0  # centre lies to the right for k > 0
                cx = xa[0] - side * r_ref * math.sin(yaw_a[0])
                cy = ya[0] + side * r_ref * math.cos(yaw_a[0])
                radius = r_ref - side * d
                ph_a = math.atan2(pa[1] - cy, pa[0] - cx)
                ph_b = math.atan2(pb[1] - cy, pb[0] - cx)
                sweep = (b - a) * k  # signed heading change along the reference
                clockwise = k > 0
                if direction < 0:
                    ph_a, ph_b, clockwise = ph_b, ph_a, not clockwise
                sec = {"kind": "circular", "center": [cx, cy], "radius": radius, "start_phase": ph_a,
                       "end_phase": ph_a + (sweep if direction > 0 else -sweep), "clockwise": clockwise}
                del ph_b
            sections.append(sec)
        if direction < 0:
            sections.reverse()
        top = sections[0]["kind"] if len(sections) == 1 else "poly"
        return {"kind": top, "sections": sections}

    # ---- devices ---------------------------------------------------------------------------------
    def reserve_id(self) -> None:
        """Skip one object id (an object not placed keeps the ids of the objects after it unchanged)."""
        self._next_id += 1

    def _new_id(self) -> int:
        i = self._next_id
        self._next_id += 1
        return i

    def device_line(self, element: str, profile: Profile, s_a: float, s_b: float, device_type: str,
                    spacing_max: float = 0.0, length_min: float = 0.0, endpoints: bool = True,
                    single: bool = False) -> M.ZoneElement:
        """Place devices along a lateral profile between two stations and record the zone element.

        Point devices are spaced at most `spacing_max` apart (with noise, measured in the world), or at most the
        spacing a spec asked for this line's class (SPACED_ELEMENTS); line devices (barriers, fences) are laid end
        to end.
        """
        h, w, length = M.DEVICE_SIZES[device_type]
        ids = []
        cls = SPACED_ELEMENTS.get(element) if spacing_max > 0 and not single else None
        asked = self.spacing.get(cls)
        if single:
            s_centres = np.array([s_a])
            lat_noise = np.zeros(1)
        elif device_type in M.LINE_DEVICES:
            if asked:
                self.unspaced.setdefault(cls, (element, device_type))
            pitch = length + LINE_JOINT
            n = max(1, int(math.floor((s_b - s_a) / pitch)))
            s_centres = s_a + pitch * (np.arange(n) + 0.5)
            lat_noise = np.zeros(n)
        else:
            target = max(1.0, 0.9 * spacing_max - 2 * LONG_NOISE) if spacing_max > 0 else 3.0
            if asked:  # the noise never opens a gap wider than asked
                target = asked - 2 * LONG_NOISE
                self.spaced.add(cls)
            n = max(1, int(math.ceil((s_b - s_a) / target)))
            s_centres = np.linspace(s_a, s_b, n + 1)
            if not endpoints:
                s_centres = s_centres[1:]
            s_centres = s_centres + self.rng.uniform(-LONG_NOISE, LONG_NOISE, len(s_centres))
            lat_noise = self.rng.uniform(-LAT_NOISE, LAT_NOISE, len(s_centres))
        d = profile(s_centres) + lat_noise
        pts = self.ref.to_world(s_centres, d)
        slope = (profile(s_centres + 0.5) - profile(s_centres - 0.5))
        yaw = self.ref.heading(s_centres) + np.arctan(slope)
        for (x, y), a, s_c in zip(pts, yaw, s_centres):
            i = self._new_id()
            ids.append(i)
            self.stations[i] = float(s_c)
            self.devices.append(M.Device(i, device_type, float(x), float(y), float(np.degrees(a)),
                                         length, w, h, element))
        d0, d1 = profile(np.array([s_a, s_b]))
        el = M.ZoneElement(element, float(s_a), float(s_b), float(d0), float(d1), float(length_min),
                           float(spacing_max), ids)
        self.elements.append(el)
        return el

    def extent(self, kind: str, s_a: float, s_b: float) -> tuple[float, float] | None:
        """Stations of the first and the last end of the devices that `kind` lines between s_a and s_b place."""
        by_id = {d.device_id: d for d in self.devices}
        ends = [(self.stations[i] - (by_id[i].length / 2 if by_id[i].type in M.LINE_DEVICES else 0.0),
                 self.stations[i] + (by_id[i].length / 2 if by_id[i].type in M.LINE_DEVICES else 0.0))
                for el in self.elements if el.kind == kind and el.s_start < s_b and el.s_end > s_a
                for i in el.device_ids if i in self.stations]
        return (min(a for a, _ in ends), max(b for _, b in ends)) if ends else None

    def barricades_across(self, element: str, s: float, d_from: float, d_to: float) -> M.ZoneElement:
        """Type 3 barricades standing across a closed lane at station s (facing traffic)."""
        h, w, length = M.DEVICE_SIZES["type3_barricade"]
        span = abs(d_to - d_from)
        n = max(1, int(span // (length + 0.3)))
        ids = []
        for k in range(n):
            dk = min(d_from, d_to) + span * (k + 0.5) / n
            (x, y), = self.ref.to_world(np.array([s]), np.array([dk]))
            yaw = float(np.degrees(self.ref.heading(np.array([s]))[0])) + 90.0
            i = self._new_id()
            ids.append(i)
            self.devices.append(M.Device(i, "type3_barricade", float(x), float(y), yaw, length, w, h, element))
        el = M.ZoneElement(element, s, s, d_from, d_to, 0.0, 0.0, ids)
        self.elements.append(el)
        return el

    def single_device(self, element: str, device_type: str, s: float, d: float,
                      yaw_offset_deg: float = 0.0) -> M.ZoneElement:
        """One device at station s, offset d, along the road (turned by `yaw_offset_deg`), as its own element."""
        h, w, length = M.DEVICE_SIZES[device_type]
        (x, y), = self.ref.to_world(np.array([s]), np.array([d]))
        yaw = float(np.degrees(self.ref.heading(np.array([s]))[0])) + yaw_offset_deg
        i = self._new_id()
        self.devices.append(M.Device(i, device_type, float(x), float(y), yaw, length, w, h, element))
        el = M.ZoneElement(element, float(s), float(s), float(d), float(d), 0.0, 0.0, [i])
        self.elements.append(el)
        return el

    def sign(self, element: str, s: float, d: float) -> M.ZoneElement:
        self.prop("sign", s, d)
        el = M.ZoneElement(element, s, s, d, d)
        self.elements.append(el)
        return el

    def prop(self, kind: str, s: float, d: float, yaw_offset_deg: float = 0.0) -> M.Prop:
        length, w, h = PROP_SIZES[kind]
        (x, y), = self.ref.to_world(np.array([s]), np.array([d]))
        yaw = float(np.degrees(self.ref.heading(np.array([s]))[0])) + yaw_offset_deg
        p = M.Prop(self._new_id(), kind, float(x), float(y), yaw, length, w, h)
        self.props.append(p)
        return p

    def work_space_props(self, s_a: float, s_b: float, d_inner: float, d_outer: float,
                         workers: list[tuple[float, float, float]] | None = None) -> list[tuple[float, float]]:
        """Work vehicles and workers inside the work space, clear of the device line by >= 1 m; `workers` (a
        spec's: s from s_a, d from d_inner into the work space, walk length) replace the drawn workers. Returns the
        work vehicles' (s, d)."""
        side = 1.0 if d_outer > d_inner else -1.0
        room = abs(d_outer - d_inner)
        length = s_b - s_a
        vehicles = []
        if room >= PROP_SIZES["work_vehicle"][1] + 1.2 and length > 20:
            n_veh = 1 if length < 90 else 2
            for k in range(n_veh):
                s = s_a + length * (k + 1) / (n_veh + 1) + self.rng.uniform(-3, 3)
                d = d_inner + side * (1.0 + PROP_SIZES["work_vehicle"][1] / 2)
                self.prop("work_vehicle", s, d)
                vehicles.append((float(s), float(d)))
        if workers is not None:
            for s_rel, d_rel, walk in workers:
                s, d = s_a + s_rel, d_inner + side * d_rel
                p = self.prop("worker", s, d, float(self.rng.uniform(-180, 180)))
                self.worker_spots.append((p.prop_id, s, d, s_a, s_b, d_inner, side, room))
                self.asked_walks[p.prop_id] = walk
        elif room >= 1.6:
            for _ in range(int(self.rng.integers(1, 4))):
                s = float(self.rng.uniform(s_a + 5, max(s_a + 6, s_b - 5)))
                d = d_inner + side * (1.0 + float(self.rng.uniform(0.3, max(0.31, min(room - 1.3, 2.5)))))
                p = self.prop("worker", s, d, float(self.rng.uniform(-180, 180)))
                self.worker_spots.append((p.prop_id, s, d, s_a, s_b, d_inner, side, room))
        return vehicles

    def walks(self, rng: np.random.Generator, drawn: bool = True) -> list[M.Walk]:
        """v4: each worker of work_space_props walks to and fro along the work space, parallel to the device line:
        every other one within 0.5-1.0 m of the line's inner face (the worker's own half width beyond it), the
        rest where it stands; 10-30 m there and back, at 0.9-1.4 m/s (pedestrian walking speeds, MUTCD 4E.06's
        design value is 1.07 m/s). A spec's worker walks its own walk_m downstream from where it stands (from
        there at t = 0), or stands; `drawn` False: only those."""
        out = []
        for k, (pid, s, d, s_a, s_b, d_inner, side, room) in enumerate(self.worker_spots):
            if pid in self.asked_walks:
                if self.asked_walks[pid] > 0:
                    out.append(self._walk(pid, s, s + self.asked_walks[pid], d, float(rng.uniform(0.9, 1.4)), 0.0))
                continue
            if not drawn:
                continue
            length = float(rng.uniform(10.0, 30.0))
            lo, hi = s_a + 2.0, s_b - 2.0
            a = float(np.clip(s - length / 2, lo, max(lo, hi - 1.0)))
            b = float(min(hi, a + length))
            if b - a < 2.0:
                continue
            near = k % 2 == 0 and room >= 1.6
            lat = d_inner + side * (WALK_FACE_GAP + float(rng.uniform(0.0, 0.5)) + PROP_SIZES["worker"][1] / 2) \
                if near else d
            speed = float(rng.uniform(0.9, 1.4))
            out.append(self._walk(pid, a, b, lat, speed, float(rng.uniform(0.0, 2.0 * (b - a)))))
        return out

    def _walk(self, pid: int, a: float, b: float, d: float, speed: float, phase: float) -> M.Walk:
        """A walk between stations a and b at offset d (points about 2 m apart)."""
        ss = np.linspace(a, b, max(2, int((b - a) / 2.0) + 1))
        pts = self.ref.to_world(ss, np.full_like(ss, d))
        return M.Walk(pid, [[float(x), float(y)] for x, y in pts], speed, phase)

    def closed_area(self, s_a: float, s_b: float, inner: Profile, outer: Profile) -> None:
        s = np.linspace(s_a, s_b, max(3, int((s_b - s_a) / 2) + 1))
        a = self.ref.to_world(s, inner(s))
        b = self.ref.to_world(s, outer(s))[::-1]
        self.closed_polys.append(np.vstack([a, b]))

    # ---- corridor, options, traffic --------------------------------------------------------------
    def corridor_lane(self, corridor_id: str, profile: Profile, s_a: float, s_b: float, width: float,
                      option_ids: list[str], direction: int = 1) -> None:
        centre = sample_profile(self.ref, profile, s_a, s_b, spacing=1.0, reverse=direction < 0)
        self.corridor.append(M.CorridorLane(corridor_id, direction, width, centre.tolist(), list(option_ids)))

    def option(self, option_id: str, command: str, profile: Profile, s_a: float, s_b: float,
               points: np.ndarray | None = None) -> M.TrajectoryOption:
        pts = sample_profile(self.ref, profile, s_a, s_b, spacing=1.0) if points is None else resample(points, 1.0)
        opt = M.TrajectoryOption(option_id, command, pts.tolist())
        self.options.append(opt)
        return opt


def make_route(option: M.TrajectoryOption, command_marks: list[tuple[float, str]], trigger_s: float) -> M.Route:
    """Route along a trajectory option; `command_marks` are (distance along the route, command)."""
    pts = np.asarray(option.points)
    s = cumulative_length(pts)
    yaw = np.degrees(headings(pts))
    commands = []
    for dist, cmd in sorted(command_marks):
        idx = int(np.searchsorted(s, max(0.0, dist)))
        idx = min(idx, len(pts) - 2)
        if commands and commands[-1][0] == idx:
            commands[-1] = [idx, cmd]
        elif not commands or commands[-1][1] != cmd:
            commands.append([idx, cmd])
    if not commands or commands[0][0] != 0:
        commands.insert(0, [0, "LANEFOLLOW"])
    ti = int(np.clip(np.searchsorted(s, trigger_s), 0, len(pts) - 1))
    return M.Route(option_id=option.option_id, start=[*pts[0], yaw[0]], end=[*pts[-1], yaw[-1]],
                   waypoints=pts.tolist(), commands=commands, trigger=[*pts[ti], yaw[ti]], length=float(s[-1]))
