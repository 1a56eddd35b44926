"""Rule-based modular stack (sensor track), in the spirit of the modular work-zone planners the paper argues
against: perception LiDAR -> device detection -> boundary grouping -> mode switch -> corridor centreline ->
the shared BF++ controller (pure pursuit 6 m, LiDAR speed governor, agents/control.py).

1. Detection (no semantic tags: only what a real LiDAR stack has): ground removal by height (the road is
   level; returns below GROUND_H are ground), non-ground returns 0-60 m ahead binned on a CELL grid and
   clustered by 8-connected components (scipy.ndimage.label). A cluster wider than VEHICLE_WIDTH across its
   principal axis and longer than VEHICLE_LENGTH is a vehicle (left to the speed governor); every other cluster
   is a device element: its centroid, or for a long line device (barrier run) points every metre along its axis.
2. Grouping in the road frame of the route (station s, lateral d): `grouping="chain"` (default) links elements
   in station order to the chain whose end is nearest in slope, when |dd| <= CHAIN_D0 + CHAIN_SLOPE x ds and
   ds <= CHAIN_GAP: devices on opposite sides of the corridor stay in separate boundaries. `grouping="hull"` is
   the failure mode: all elements in one group whose convex hull is the obstacle, so with devices on both sides
   the hull spans (and blocks) the corridor between them.
3. Modes: `workzone` when device elements lie within ZONE_AHEAD m ahead and ZONE_LATERAL m of the route;
   else `lane` when both painted lines of the ego lane are found (ground returns brighter than MARKING_I: paint
   is retroreflective, asphalt is dark); else `map` (the route plan's GNSS points through a cubic spline).
4. Corridor centreline (workzone mode): at each station 0-50 m the boundaries' lateral positions cut the
   cross-section into free intervals; the path keeps the route's lateral (0) clamped to MARGIN inside the
   interval that contains the previous station's choice (the ego's own lateral at s = 0); an interval narrower
   than 2 MARGIN is driven down its middle. Lane mode: the midpoint of the two tracked lines. The ego-frame
   centreline goes to BFPPController.aim_point / steer; speed from BFPPController.governor on the perception
   sweep moved into the utility LiDAR's frame, capped at ZONE_SPEED in the work zone.
5. Traffic control (agents.stop_perception): a STOP paddle or a red / yellow lens read by the front camera where
   the LiDAR finds a tall roadside object; the car stops short of it and waits for the paddle to turn SLOW or the
   lens green.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.interpolate import CubicSpline

from agents import stop_perception
from agents.control import BFPPController
from agents.tfpp.bev import lidar_to_vehicle
from wzbench.api.config import check_config_keys
from wzbench.api.frames import gnss_to_xy, world_to_ego, yaw_from_compass
from wzbench.api.sensors import GNSS, IMU, LIDAR, SENSORS, SPEEDOMETER, SensorSpec
from wzbench.control import Control
from wzbench.errors import InputError
from wzbench.geometry import cumulative_length, resample

GROUND_H = 0.2
TOP_H = 2.5
CELL = 0.4
X_RANGE = (-2.0, 60.0)
Y_HALF = 25.0
VEHICLE_WIDTH = 1.4
VEHICLE_LENGTH = 3.0
CHAIN_GAP = 26.0  # m: tangent spacing <= 1.36 s x v reaches ~24 m at 40 mph
CHAIN_D0 = 0.6
CHAIN_SLOPE = 0.25  # shifting / downstream tapers stay below ~0.25 m per m
ZONE_AHEAD = 45.0
ZONE_LATERAL = 7.0
MARGIN = 1.65  # ego half-width 1.05 + 0.6 m
ZONE_SPEED = 6.0
MARKING_I = 0.14
UTILITY_FROM_PERCEPTION = (1.6, -0.8)  # x, z shift: perception (1.6, 0, 1.7) -> utility (0, 0, 2.5) frame
MODES = ("map", "lane", "workzone")


@dataclass
class Element:
    """A detected non-vehicle object: representative ego-frame points (k, 2) and its height."""

    pts: np.ndarray
    height: float
    n: int


def nonground(points_vehicle: np.ndarray) -> np.ndarray:
    p = points_vehicle
    keep = (p[:, 2] > GROUND_H) & (p[:, 2] < TOP_H) & (p[:, 0] > X_RANGE[0]) & (p[:, 0] < X_RANGE[1]) \
        & (np.abs(p[:, 1]) < Y_HALF)
    return p[keep]


def cluster(points_vehicle: np.ndarray) -> list[np.ndarray]:
    """Connected components of the occupied CELL grid; returns the (n, 3) points of each cluster."""
    p = nonground(points_vehicle)
    if len(p) == 0:
        return []
    r = np.floor((p[:, 0] - X_RANGE[0]) / CELL).astype(int)
    c = np.floor((p[:, 1] + Y_HALF) / CELL).astype(int)
    grid = np.zeros((int((X_RANGE[1] - X_RANGE[0]) / CELL) + 1, int(2 * Y_HALF / CELL) + 1), bool)
    grid[r, c] = True
    labels, n = ndimage.label(grid, structure=np.ones((3, 3), bool))
    lab = labels[r, c]
    order = np.argsort(lab, kind="stable")
    bounds = np.searchsorted(lab[order], np.arange(1, n + 2))
    return [p[order[bounds[i]:bounds[i + 1]]] for i in range(n) if bounds[i + 1] > bounds[i]]


def classify(clusters: list[np.ndarray]) -> tuple[list[Element], list[np.ndarray]]:
    """Split clusters into device elements and vehicles (by footprint along / across the principal axis)."""
    elements, vehicles = [], []
    for q in clusters:
        xy = q[:, :2]
        centre = xy.mean(axis=0)
        if len(q) >= 3:
            _, _, vt = np.linalg.svd(xy - centre, full_matrices=False)
            axis = vt[0]
        else:
            axis = np.array([1.0, 0.0])
        along = (xy - centre) @ axis
        across = (xy - centre) @ np.array([-axis[1], axis[0]])
        length, width = float(np.ptp(along)), float(np.ptp(across))
        if width > VEHICLE_WIDTH and length > VEHICLE_LENGTH:
            vehicles.append(q)
            continue
        if length > 2.0:  # a line device: points every metre along its axis
            bins = np.floor((along - along.min()) / 1.0).astype(int)
            pts = np.array([xy[bins == b].mean(axis=0) for b in np.unique(bins)])
        else:
            pts = centre[None]
        elements.append(Element(pts, float(q[:, 2].max()), len(q)))
    return elements, vehicles


def detect(points_lidar: np.ndarray) -> tuple[list[Element], list[np.ndarray]]:
    """(N, 4) perception sweep (LiDAR frame) -> (device elements, vehicle clusters) in the vehicle frame."""
    return classify(cluster(lidar_to_vehicle(points_lidar)))


# ------------------------------------------------------------------------------------------ road frame
class RoadFrame:
    """Station / lateral coordinates along an ego-frame reference polyline (1 m spacing, + lateral = right)."""

    def __init__(self, ref: np.ndarray):
        self.ref = np.asarray(ref, dtype=float)
        self.s = cumulative_length(self.ref)
        d = np.gradient(self.ref, axis=0)
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        self.t = d
        self.n = np.column_stack([-d[:, 1], d[:, 0]])  # right normal (x forward, y right)
        # station of the ego (origin)
        k = int(np.argmin(np.hypot(self.ref[:, 0], self.ref[:, 1])))
        self.s0 = float(self.s[k] + (-self.ref[k]) @ self.t[k])

    def to_sd(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        dist = ((xy[:, None, :] - self.ref[None, :, :]) ** 2).sum(-1)
        k = np.argmin(dist, axis=1)
        rel = xy - self.ref[k]
        s = self.s[k] + (rel * self.t[k]).sum(1) - self.s0
        d = (rel * self.n[k]).sum(1)
        return np.column_stack([s, d])

    def to_xy(self, s, d) -> np.ndarray:
        s = np.asarray(s, dtype=float) + self.s0
        x = np.interp(s, self.s, self.ref[:, 0])
        y = np.interp(s, self.s, self.ref[:, 1])
        nx = np.interp(s, self.s, self.n[:, 0])
        ny = np.interp(s, self.s, self.n[:, 1])
        return np.column_stack([x + d * nx, y + d * ny])


# ------------------------------------------------------------------------------------------- grouping
def group_chain(elements_sd: list[np.ndarray]) -> list[np.ndarray]:
    """Chains of elements (each (k, 2) s/d points) linked in station order; see the module docstring."""
    chains: list[list[np.ndarray]] = []
    for e in sorted(elements_sd, key=lambda a: float(a[:, 0].min())):
        first = e[np.argmin(e[:, 0])]
        best, best_cost = None, math.inf
        for ci, ch in enumerate(chains):
            end = ch[-1][np.argmax(ch[-1][:, 0])]
            ds, dd = float(first[0] - end[0]), abs(float(first[1] - end[1]))
            if -1.0 <= ds <= CHAIN_GAP and dd <= CHAIN_D0 + CHAIN_SLOPE * max(ds, 0.0):
                cost = dd / max(ds, 1.0) + 0.01 * ds
                if cost < best_cost:
                    best, best_cost = ci, cost
        if best is None:
            chains.append([e])
        else:
            chains[best].append(e)
    out = []
    for ch in chains:
        pts = np.vstack(ch)
        out.append(pts[np.argsort(pts[:, 0], kind="stable")])
    return out


def group_hull(elements_sd: list[np.ndarray]) -> list[np.ndarray]:
    """The failure mode: one group of everything (its convex hull is treated as solid)."""
    if not elements_sd:
        return []
    pts = np.vstack(elements_sd)
    return [pts[np.argsort(pts[:, 0], kind="stable")]]


def hull_section(pts: np.ndarray, s: float) -> tuple[float, float] | None:
    """Lateral extent [d_min, d_max] of the convex hull of `pts` (s, d) at station s (None: outside it)."""
    if len(pts) == 0 or s < pts[:, 0].min() - 0.5 or s > pts[:, 0].max() + 0.5:
        return None
    if len(pts) >= 3 and np.ptp(pts[:, 0]) > 1e-6 and np.ptp(pts[:, 1]) > 1e-6:
        from scipy.spatial import ConvexHull, QhullError

        try:
            poly = pts[ConvexHull(pts).vertices]
        except QhullError:
            poly = pts
    else:
        poly = pts
    ds = []
    m = len(poly)
    for i in range(m):
        (s1, d1), (s2, d2) = poly[i], poly[(i + 1) % m]
        if (s1 - s) * (s2 - s) <= 0 and s1 != s2:
            ds.append(d1 + (s - s1) * (d2 - d1) / (s2 - s1))
    near = poly[np.abs(poly[:, 0] - s) <= 0.5, 1]
    ds.extend(near.tolist())
    if not ds:
        return None
    return float(min(ds)), float(max(ds))


def walls_at(groups: list[np.ndarray], s: float, solid: bool) -> list[tuple[float, float]]:
    """Blocked lateral intervals at station s: each chain's lateral position (interpolated between its
    elements, +-0.3 m), or for `solid` groups (hull) the whole cross-section of the hull."""
    out = []
    for g in groups:
        if solid:
            sec = hull_section(g, s)
            if sec is not None:
                out.append((sec[0] - 0.3, sec[1] + 0.3))
            continue
        if s < g[0, 0] - 0.5 or s > g[-1, 0] + 0.5:
            continue
        d = float(np.interp(s, g[:, 0], g[:, 1]))
        out.append((d - 0.3, d + 0.3))
    return out


def free_intervals(walls: list[tuple[float, float]], half: float = 12.0) -> list[tuple[float, float]]:
    out, lo = [], -half
    for a, b in sorted(walls):
        if a > lo:
            out.append((lo, a))
        lo = max(lo, b)
    if lo < half:
        out.append((lo, half))
    return out


def corridor_centreline(groups: list[np.ndarray], solid: bool = False, d_start: float = 0.0,
                        stations=None) -> np.ndarray:
    """(M, 2) station / lateral points of the planned centreline (see the module docstring)."""
    stations = np.arange(0.0, 50.0, 1.0) if stations is None else np.asarray(stations, float)
    prev = d_start
    out = []
    for s in stations:
        ivs = free_intervals(walls_at(groups, float(s), solid))
        if not ivs:
            out.append((s, prev))
            continue
        contains = [iv for iv in ivs if iv[0] <= prev <= iv[1]]
        lo, hi = contains[0] if contains else min(ivs, key=lambda iv: min(abs(iv[0] - prev), abs(iv[1] - prev)))
        if hi - lo < 2 * MARGIN:
            d = 0.5 * (lo + hi)
        else:
            # drift back towards the route (d = 0) at most 0.3 m per metre, inside the margins
            want = prev + float(np.clip(0.0 - prev, -0.3, 0.3))
            d = float(np.clip(want, lo + MARGIN, hi - MARGIN))
        out.append((s, d))
        prev = d
    c = np.asarray(out, dtype=float)
    if len(c) >= 5:  # light smoothing
        k = np.ones(5) / 5
        c[2:-2, 1] = np.convolve(c[:, 1], k, mode="valid")
    return c


# ------------------------------------------------------------------------------------------ lane lines
def lane_centre(points_vehicle: np.ndarray, frame: RoadFrame) -> np.ndarray | None:
    """Tracked left / right painted lines of the ego lane -> (M, 2) s/d centre points, or None."""
    p = points_vehicle
    g = p[(p[:, 2] < GROUND_H) & (p[:, 0] > 2.0) & (p[:, 0] < 30.0) & (np.abs(p[:, 1]) < 8.0)]
    inten = g[:, 3] if g.shape[1] > 3 else None
    if inten is None:
        return None
    m = g[inten > MARKING_I]
    if len(m) < 20:
        return None
    sd = frame.to_sd(m[:, :2])
    d_ego = float(frame.to_sd(np.zeros((1, 2)))[0, 1])
    near = sd[(sd[:, 0] < 10.0)]
    left, right = near[near[:, 1] < d_ego], near[near[:, 1] > d_ego]
    if len(left) < 3 or len(right) < 3:
        return None
    dl, dr = float(np.max(left[:, 1])), float(np.min(right[:, 1]))
    if not 2.6 <= dr - dl <= 4.4:
        return None
    lines = []
    for d0 in (dl, dr):
        pts, d, slope, s_prev = [], d0, 0.0, 0.0
        for s in np.arange(2.0, 30.0, 2.0):
            want = d + slope * (s - s_prev)
            sel = sd[(sd[:, 0] >= s) & (sd[:, 0] < s + 2.0) & (np.abs(sd[:, 1] - want) < 0.5)]
            if len(sel):
                dn = float(np.median(sel[:, 1]))
                if pts:
                    slope = 0.5 * slope + 0.5 * (dn - d) / max(s - s_prev, 1.0)
                d, s_prev = dn, s
                pts.append((s + 1.0, dn))
        if len(pts) < 3:
            return None
        pts = np.asarray(pts)
        deg = 2 if np.ptp(pts[:, 0]) > 10 else 1
        lines.append(np.polyfit(pts[:, 0], pts[:, 1], deg))
    st = np.arange(0.0, 30.0, 1.0)
    return np.column_stack([st, 0.5 * (np.polyval(lines[0], st) + np.polyval(lines[1], st))])


# ---------------------------------------------------------------------------------------------- agent
class RulesAgent:
    track = SENSORS
    decision_hz = 10.0

    @classmethod
    def check_config(cls, config: dict) -> None:
        """Before any route: the keys `grouping` (chain or hull) and `controls` (true: stop for STOP / red, the
        default; false: ignore traffic control, as before it was built)."""
        check_config_keys(config, ("grouping", "controls"), "rules")
        if config.get("grouping", "chain") not in ("chain", "hull"):
            raise InputError("--agent-config", "grouping", f"{config['grouping']!r} is not one of chain, hull")
        if not isinstance(config.get("controls", True), bool):
            raise InputError("--agent-config", "controls", f"{config['controls']!r} is not true or false")

    @classmethod
    def from_config(cls, config: dict) -> "RulesAgent":
        """Built with the config's keys, so that `controls` is known when sensors() is asked."""
        return cls(**{k: config[k] for k in ("grouping", "controls") if k in config})

    def __init__(self, grouping: str = "chain", controls: bool = True, **_):
        self.grouping = grouping
        self.obey_controls = controls
        self.mode = "map"
        self.debug: dict = {}

    def sensors(self):
        rig = [SensorSpec(LIDAR, "lidar_perception", x=1.6, y=0.0, z=1.7, params={"preset": "perception"}),
               SensorSpec(GNSS, "gnss"), SensorSpec(IMU, "imu"), SensorSpec(SPEEDOMETER, "speed")]
        return rig[:1] + [stop_perception.camera_spec()] + rig[1:] if self.obey_controls else rig

    def setup(self, plan, config=None) -> None:
        config = dict(config or {})
        self.grouping = config.get("grouping", self.grouping)
        self.obey_controls = config.get("controls", self.obey_controls)
        if self.grouping not in ("chain", "hull"):
            raise ValueError(f"grouping must be 'chain' or 'hull', got {self.grouping!r}")
        xy = np.asarray(plan.xy, dtype=float)
        keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-3])
        xy = xy[keep]
        if len(xy) >= 3:
            s = cumulative_length(xy)
            cs = CubicSpline(s, xy, bc_type="natural")
            self.route = cs(np.arange(0.0, s[-1], 1.0))
        else:
            self.route = resample(xy, 1.0)
        # extend past the end so the reference never runs out
        h = self.route[-1] - self.route[-2] if len(self.route) > 1 else np.array([1.0, 0.0])
        h = h / (np.linalg.norm(h) or 1.0)
        self.route = np.vstack([self.route, self.route[-1] + np.arange(1, 61)[:, None] * h])
        self.index = 0
        self.controller = BFPPController()
        self.controls = stop_perception.StopPerception()
        self.elements = []

    def _reference(self, x: float, y: float, yaw: float) -> np.ndarray:
        lo, hi = max(0, self.index - 5), min(len(self.route), self.index + 80)
        d = np.hypot(self.route[lo:hi, 0] - x, self.route[lo:hi, 1] - y)
        self.index = lo + int(np.argmin(d))
        seg = self.route[max(0, self.index - 10): self.index + 70]
        return world_to_ego(seg, x, y, yaw)

    def plan_centreline(self, points_lidar: np.ndarray, ref_ego: np.ndarray) -> tuple[np.ndarray, str]:
        """Ego-frame centreline and the mode it came from."""
        frame = RoadFrame(ref_ego)
        pv = lidar_to_vehicle(points_lidar)
        pv = np.column_stack([pv, points_lidar[:, 3]]) if points_lidar.shape[1] > 3 else pv
        elements, vehicles = classify(cluster(pv[:, :3]))
        el_sd = [frame.to_sd(e.pts) for e in elements]
        zone = [e for e in el_sd if np.any((e[:, 0] > -2.0) & (e[:, 0] < ZONE_AHEAD) & (np.abs(e[:, 1]) < ZONE_LATERAL))]
        d_ego = float(frame.to_sd(np.zeros((1, 2)))[0, 1])
        self.elements = elements
        self.debug = {"elements": len(elements), "vehicles": len(vehicles)}
        if zone:
            groups = group_hull(el_sd) if self.grouping == "hull" else group_chain(el_sd)
            self.debug["groups"] = len(groups)
            sd = corridor_centreline(groups, solid=self.grouping == "hull", d_start=d_ego)
            return frame.to_xy(sd[:, 0], sd[:, 1]), "workzone"
        lane = lane_centre(pv, frame) if pv.shape[1] > 3 else None
        if lane is not None:
            return frame.to_xy(lane[:, 0], lane[:, 1]), "lane"
        return ref_ego, "map"

    def run_step(self, obs, timestamp: float) -> Control:
        _, gnss = obs["gnss"]
        _, imu = obs["imu"]
        (x, y), = gnss_to_xy(np.asarray(gnss)[None])
        yaw = yaw_from_compass(float(imu[-1]))
        ref = self._reference(float(x), float(y), yaw)
        _, pts = obs["lidar_perception"]
        pts = np.asarray(pts, dtype=np.float32)
        centre, self.mode = self.plan_centreline(pts, ref)
        ahead = centre[centre[:, 0] > 0.5]
        y_aim = BFPPController.aim_point(ahead) if len(ahead) >= 2 else 0.0
        steer = self.controller.steer(y_aim)
        util = pts[:, :3].copy()
        util[:, 0] += UTILITY_FROM_PERCEPTION[0]
        util[:, 2] += UTILITY_FROM_PERCEPTION[1]
        v_des = BFPPController.governor(util) if len(util) else BFPPController.V_NOM
        if self.mode == "workzone":
            v_des = min(v_des, ZONE_SPEED)
        v = float(obs["speed"][1]["speed"])
        if self.obey_controls:
            _, image = obs[stop_perception.CAMERA_ID]
            v_stop = self.controls.update(np.asarray(image), self.elements, (float(x), float(y), yaw), v, timestamp)
            self.debug.update(self.controls.debug)
            if v_stop is not None:
                v_des = min(v_des, v_stop)
        throttle, brake = BFPPController.actuation(v_des, v)
        return Control(throttle=float(throttle), steer=float(np.clip(steer, -1, 1)), brake=float(brake))

    def destroy(self) -> None:
        pass
