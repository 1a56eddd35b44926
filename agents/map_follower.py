"""Map follower (MAP track): an AV with a stale HD map. It keeps the map lane it starts in, takes a map junction
(exit ramp, fork branch) only when the route ends on it, drives the map's posted speed and keeps a gap to
traffic, but knows nothing of the work zone: no closure, no shifted lanes, no work-zone speed, no devices.
"""
from __future__ import annotations

import math

import numpy as np

from agents.expert import PathAgent
from wzbench.geometry import cumulative_length, headings, project_points, resample, wrap_angle

DRIVABLE = ("travel", "ramp", "branch")
JUNCTION_KINDS = ("ramp", "branch")
BLEND = 60.0  # m over which the follower moves from its lane onto a junction lane


def _nearest_lane(lanes, x: float, y: float, yaw: float):
    """Drivable map lane nearest to (x, y) whose direction is within 90 degrees of yaw."""
    best, best_d = None, math.inf
    for lane in lanes:
        pts = np.asarray(lane.centre, dtype=float)
        dist, _, _, seg = project_points(pts, np.array([[x, y]]))
        h = math.atan2(pts[seg[0] + 1, 1] - pts[seg[0], 1], pts[seg[0] + 1, 0] - pts[seg[0], 0])
        if abs(float(wrap_angle(h - yaw))) < math.pi / 2 and dist[0] < best_d:
            best, best_d = lane, float(dist[0])
    return best


def map_path(layout) -> tuple[np.ndarray, np.ndarray]:
    """The map's path for the route, ignoring the work zone: (1 m points, posted speed per point)."""
    lanes = [ln for ln in layout.road.lanes if ln.kind in DRIVABLE]
    sx, sy, syaw = layout.route.start[:3]
    ex, ey, eyaw = layout.route.end[:3]
    start = _nearest_lane(lanes, sx, sy, math.radians(syaw))
    end = _nearest_lane(lanes, ex, ey, math.radians(eyaw))
    own = resample(np.asarray(start.centre, dtype=float), 1.0)
    k0 = int(project_points(own, np.array([[sx, sy]]))[3][0])
    own = own[k0:]
    if end is None or end is start or end.kind not in JUNCTION_KINDS:
        return own, np.full(len(own), start.speed_limit)
    branch = resample(np.asarray(end.centre, dtype=float), 1.0)
    s_own = cumulative_length(own)
    _, s_j, _, _ = project_points(own, branch[:1])
    s_j = float(s_j[0])
    keep = s_own < s_j - BLEND
    blend = (s_own >= s_j - BLEND) & (s_own < s_j)
    yaw0 = headings(branch)[0]
    u = (s_own[blend] - (s_j - BLEND)) / BLEND
    w = (u * u * (3 - 2 * u))[:, None]
    target = branch[0] + (s_own[blend] - s_j)[:, None] * np.array([math.cos(yaw0), math.sin(yaw0)])
    mixed = (1 - w) * own[blend] + w * target
    pts = resample(np.vstack([own[keep], mixed, branch]), 1.0)
    limits = np.where(cumulative_length(pts) < s_j, start.speed_limit, end.speed_limit)
    return pts, limits


class MapFollowerAgent(PathAgent):
    def path(self, layout):
        return map_path(layout)
