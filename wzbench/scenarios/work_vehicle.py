"""A work vehicle leaving the work space (Scenarios v4): where it waits, the path it pulls out along, and the
clearance of that path.

A truck parked in the work space at its downstream end, 1 m inside the device line, pulls out between two of the
line's devices into the open lane beside it and drives on with the traffic (wzbench.sim.traffic.pulls_out: it
takes the last gap it accepts before the vehicle approaching in that lane). Its path is the open lane's corridor
polyline with a lateral offset that eases from where it stands to 0 over `pull_out` metres of travel, the
smoothstep every traffic lane change follows (wzbench.sim.traffic.TrafficVehicle.offset). MUTCD 6C.06 keeps
equipment out of the buffer; the work vehicle waits and leaves inside the work space, past the buffer.
"""
from __future__ import annotations

import math

import numpy as np

from wzbench.geometry import point_rect_distance, points_in_polygon, project_points, rect_corners
from wzbench.scenarios import model as M
from wzbench.scenarios.builder import PROP_SIZES

KIND = "work_vehicle"
PULL_OUT_M = (20.0, 15.0)  # lane-change lengths tried, longest first (15 m: the traffic's shortest, LC_MIN_LENGTH)
CLEARANCE = 0.3  # m between the pulling-out truck and every device, prop and walking worker
PARKED_CLEARANCE = 1.0  # m around the parked truck (work_space_props keeps work vehicles 1 m inside the line)
SAMPLE_M = 0.25  # m of travel between checked poses
WORKER_HALF = 0.3  # m, a walking worker's half width


def _path(centre) -> tuple[np.ndarray, np.ndarray]:
    """A corridor polyline as the traffic's Path holds it: points without zero-length segments, arc lengths."""
    pts = np.asarray(centre, dtype=float)
    keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])
    pts = pts[keep]
    return pts, np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])


def pull_out_poses(centre, s0: float, offset: float, pull_out: float, step: float = SAMPLE_M) -> np.ndarray:
    """(k, 3) poses x, y, yaw from standing (s0, offset) to the lane centre at s0 + pull_out, then 5 m on."""
    pts, cum = _path(centre)
    s = np.arange(s0, s0 + pull_out + 5.0 + 1e-9, step)
    u = np.clip((s - s0) / pull_out, 0.0, 1.0)
    off = offset * (1.0 - u * u * (3.0 - 2.0 * u))
    doff = -offset * 6.0 * u * (1.0 - u) / pull_out
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(pts) - 2)
    seg = pts[k + 1] - pts[k]
    h = np.arctan2(seg[:, 1], seg[:, 0])
    t = s - cum[k]
    x = pts[k, 0] + t * np.cos(h) - off * np.sin(h)
    y = pts[k, 1] + t * np.sin(h) + off * np.cos(h)
    return np.column_stack([x, y, h + np.arctan(doff)])


def _rects(layout_devices, layout_props) -> np.ndarray:
    """(n, 5) x, y, yaw, length, width of every device and prop."""
    rows = [(o.x, o.y, math.radians(o.yaw_deg), o.length, o.width) for o in list(layout_devices) + list(layout_props)]
    return np.array(rows, dtype=float).reshape(-1, 5)


def clearance(poses: np.ndarray, length: float, width: float, rects: np.ndarray, walk_points: np.ndarray) -> float:
    """The least distance (m) from a truck at any of `poses` to the rectangles and to walking workers' paths."""
    if len(poses) == 0:
        return math.inf
    cx, cy = poses[:, 0].mean(), poses[:, 1].mean()
    reach = float(np.ptp(poses[:, :2], axis=0).max()) + length + 10.0
    best = math.inf
    near = rects[np.hypot(rects[:, 0] - cx, rects[:, 1] - cy) < reach] if len(rects) else rects
    if len(near):
        corners = rect_corners(poses[:, 0], poses[:, 1], poses[:, 2], length, width)  # (k, 4, 2)
        a = point_rect_distance(corners[:, :, None, 0], corners[:, :, None, 1], near[:, 0], near[:, 1], near[:, 2],
                                near[:, 3], near[:, 4])
        oc = rect_corners(near[:, 0], near[:, 1], near[:, 2], near[:, 3], near[:, 4])  # (n, 4, 2)
        b = point_rect_distance(oc[None, :, :, 0], oc[None, :, :, 1], poses[:, 0, None, None], poses[:, 1, None, None],
                                poses[:, 2, None, None], length, width)
        best = min(float(a.min()), float(b.min()))
    wp = walk_points[np.hypot(walk_points[:, 0] - cx, walk_points[:, 1] - cy) < reach] if len(walk_points) else walk_points
    if len(wp):
        d = point_rect_distance(wp[None, :, 0], wp[None, :, 1], poses[:, 0, None], poses[:, 1, None], poses[:, 2, None],
                                length, width)
        best = min(best, float(d.min()) - WORKER_HALF)
    return best


def walk_points(walks: list[M.Walk], step: float = 0.5) -> np.ndarray:
    """Points every `step` m along every walking worker's path."""
    out = []
    for w in walks:
        pts = np.asarray(w.points, dtype=float).reshape(-1, 2)
        for a, b in zip(pts[:-1], pts[1:]):
            n = max(1, int(math.ceil(np.hypot(*(b - a)) / step)))
            out.append(a + (b - a) * np.linspace(0.0, 1.0, n + 1)[:, None])
    return np.vstack(out) if out else np.zeros((0, 2))


def place(centre, corridor_id: str, spots: list[tuple[float, float, float]], speed: float, devices, props,
          walks: list[M.Walk]) -> M.TrafficSpec | None:
    """The work vehicle at the first of `spots` (world x, y, yaw of a parked truck, downstream first) whose parked
    footprint keeps PARKED_CLEARANCE and whose pull-out over one of PULL_OUT_M keeps CLEARANCE; None if none."""
    length, width = PROP_SIZES[KIND][:2]
    rects, wp = _rects(devices, props), walk_points(walks)
    pts, _cum = _path(centre)
    for x, y, yaw in spots:
        if clearance(np.array([[x, y, yaw]]), length, width, rects, wp) < PARKED_CLEARANCE:
            continue
        _d, s0, lat, _i = project_points(pts, np.array([[x, y]]))
        for pull in PULL_OUT_M:
            poses = pull_out_poses(centre, float(s0[0]), float(lat[0]), pull)
            if clearance(poses, length, width, rects, wp) >= CLEARANCE:
                return M.TrafficSpec(KIND, corridor_id, float(s0[0]), float(speed), length, width,
                                     offset=float(lat[0]), pull_out=pull)
    return None


def in_lane(points: np.ndarray, corridor: list[M.CorridorLane]) -> str | None:
    """The first corridor lane any of `points` stands in (within half its width, between its ends), else None."""
    for c in corridor:
        pts, cum = _path(c.centre)
        _d, s, lat, _i = project_points(pts, points)
        inside = (s > 0.5) & (s < cum[-1] - 0.5) & (np.abs(lat) < c.width / 2 - 0.05)
        if inside.any():
            return c.corridor_id
    return None


def problems(layout: M.Layout) -> list[str]:
    """What is wrong with a layout's work vehicles (the validator's check): each waits in the work space (out of
    every corridor lane, its centre in the closed area or on its shoulder side) and pulls out clear of every device,
    prop and walking worker, over at least the traffic's shortest lane change."""
    out = []
    centres = {f"corridor:{c.corridor_id}": c.centre for c in layout.corridor}
    closed = np.asarray(layout.work_zone.closed_area, dtype=float).reshape(-1, 2)
    rects, wp = _rects(layout.devices, layout.props), walk_points(layout.walks)
    for i, t in enumerate(layout.traffic):
        if t.kind != KIND:
            continue
        where = f"traffic[{i}] (work vehicle)"
        if t.path not in centres:
            out.append(f"{where}: path {t.path} is not a corridor lane")
            continue
        if t.pull_out < min(PULL_OUT_M) - 1e-9:
            out.append(f"{where}: pulls out over {t.pull_out:.1f} m, below {min(PULL_OUT_M):g} m")
            continue
        poses = pull_out_poses(centres[t.path], t.s0, t.offset, t.pull_out)
        parked = rect_corners(poses[0, 0], poses[0, 1], poses[0, 2], t.length, t.width)
        lane = in_lane(parked, layout.corridor)
        if lane:
            out.append(f"{where}: waits in the open lane {lane}, not in the work space")
        elif len(closed) < 3 or not points_in_polygon(parked.mean(axis=0)[None], closed).all():
            out.append(f"{where}: does not wait in the work zone")
        c = clearance(poses, t.length, t.width, rects, wp)
        if c < CLEARANCE - 0.05:
            out.append(f"{where}: its pull-out passes {max(c, 0.0):.2f} m from a device, prop or worker "
                       f"(at least {CLEARANCE:g} m)")
    return out
