"""Per-route geometry the criteria read every tick, built once per route from its Layout.

Everything here is precomputed so that per-tick queries are O(1): the dense route with forward vectors and
per-point speed limits, a uniform grid over the corridor lanes' segments (outside-route-lanes test), a grid over
the work-zone devices (clearance) and the closed-area polygon with its bounding box.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wzbench.geometry import as_points, cumulative_length
from wzbench.scenarios import model as M
from wzbench.speed_limits import reference_stations, speed_limits, zone_mask, zone_span  # noqa: F401 (its API)

OUT_OF_LANE_MARGIN = 0.5  # m beyond half the lane width (CARLA's allowed out distance)
WRONG_WAY_DEG = 120.0  # yaw difference to the lane direction that counts as driving against it
GRID_CELL = 8.0  # m


@dataclass
class RouteGeometry:
    """Dense route (1 m points) with everything the route-indexed criteria need as plain Python lists."""

    xy: np.ndarray  # (N, 2)
    s: np.ndarray  # (N,) cumulative length
    length: float
    in_zone: np.ndarray  # (N,) bool
    limit: np.ndarray  # (N,) m/s
    px: list
    py: list
    fx: list  # unit forward vector at each point
    fy: list
    cum: list

    @classmethod
    def build(cls, waypoints, limit, in_zone) -> "RouteGeometry":
        xy = as_points(waypoints).copy()
        if len(xy) < 2:
            raise ValueError("a route needs at least two points")
        s = cumulative_length(xy)
        d = np.diff(xy, axis=0)
        d = np.vstack([d, d[-1:]])
        n = np.hypot(d[:, 0], d[:, 1])
        n[n < 1e-9] = 1.0
        f = d / n[:, None]
        return cls(xy=xy, s=s, length=float(s[-1]), in_zone=np.asarray(in_zone, bool), limit=np.asarray(limit, float),
                   px=xy[:, 0].tolist(), py=xy[:, 1].tolist(), fx=f[:, 0].tolist(), fy=f[:, 1].tolist(),
                   cum=s.tolist())

    @classmethod
    def from_layout(cls, layout: M.Layout) -> "RouteGeometry":
        wps = as_points(layout.route.waypoints)
        inside = zone_mask(layout, wps)
        limit = np.where(inside, layout.work_zone.speed_limit, layout.road.speed_limit)
        return cls.build(wps, limit, inside)


class _Grid:
    """Uniform hash grid: cell -> list of item indices; items are inserted by their (padded) bounding box."""

    def __init__(self, cell: float = GRID_CELL):
        self.cell = cell
        self.cells: dict[tuple[int, int], list[int]] = {}

    def insert(self, item: int, x0: float, y0: float, x1: float, y1: float) -> None:
        c = self.cell
        for i in range(math.floor(x0 / c), math.floor(x1 / c) + 1):
            for j in range(math.floor(y0 / c), math.floor(y1 / c) + 1):
                self.cells.setdefault((i, j), []).append(item)

    def query(self, x: float, y: float) -> list[int]:
        return self.cells.get((math.floor(x / self.cell), math.floor(y / self.cell)), [])


class LaneIndex:
    """Segments of the route's corridor lanes, for "is the ego inside some lane, driving its way?" in O(1)."""

    def __init__(self, lanes: list[tuple[np.ndarray, float]], margin: float = OUT_OF_LANE_MARGIN,
                 wrong_way_deg: float = WRONG_WAY_DEG):
        """`lanes`: (centre polyline in the direction of travel, width) pairs."""
        self.grid = _Grid()
        self.segs: list[tuple[float, float, float, float, float, float, float]] = []  # ax, ay, dx, dy, len2, hx, hy
        self.allow2: list[float] = []
        self.cos_wrong = math.cos(math.radians(wrong_way_deg))
        for centre, width in lanes:
            pts = as_points(centre)
            allow = width / 2 + margin
            for a, b in zip(pts[:-1], pts[1:]):
                dx, dy = float(b[0] - a[0]), float(b[1] - a[1])
                len2 = dx * dx + dy * dy
                if len2 < 1e-12:
                    continue
                n = math.sqrt(len2)
                k = len(self.segs)
                self.segs.append((float(a[0]), float(a[1]), dx, dy, len2, dx / n, dy / n))
                self.allow2.append(allow * allow)
                self.grid.insert(k, min(a[0], b[0]) - allow, min(a[1], b[1]) - allow,
                                 max(a[0], b[0]) + allow, max(a[1], b[1]) + allow)

    @classmethod
    def from_layout(cls, layout: M.Layout) -> "LaneIndex":
        """The corridor lanes that serve the route's trajectory option: at a fork or exit the other branch is
        not a route lane (CARLA's OutsideRouteLanesTest: the route's own lanes only)."""
        opt = layout.route.option_id
        lanes = [c for c in layout.corridor if not c.option_ids or opt in c.option_ids]
        return cls([(np.asarray(c.centre, float), float(c.width)) for c in lanes])

    def inside(self, x: float, y: float, yaw: float) -> bool:
        """True when the point lies within width/2 + margin of a lane whose direction is within the wrong-way
        angle of `yaw`."""
        cy, sy = math.cos(yaw), math.sin(yaw)
        segs, allow2, cos_wrong = self.segs, self.allow2, self.cos_wrong
        for k in self.grid.query(x, y):
            ax, ay, dx, dy, len2, hx, hy = segs[k]
            t = ((x - ax) * dx + (y - ay) * dy) / len2
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
            ex, ey = x - ax - t * dx, y - ay - t * dy
            if ex * ex + ey * ey <= allow2[k] and hx * cy + hy * sy > cos_wrong:
                return True
        return False


class DeviceIndex:
    """Grid over the layout's work-zone devices (initial positions) for clearance queries near the ego."""

    def __init__(self, xy: np.ndarray, radius: np.ndarray, search: float = 6.0):
        self.grid = _Grid()
        self.search = search
        for k, ((x, y), r) in enumerate(zip(np.asarray(xy, float).reshape(-1, 2), np.asarray(radius, float))):
            pad = r + search
            self.grid.insert(k, x - pad, y - pad, x + pad, y + pad)

    def near(self, x: float, y: float) -> list[int]:
        """Device indices that may be within `search` metres of the ego's footprint (centre at x, y)."""
        return self.grid.query(x, y)


class ClosedArea:
    """The work zone's closed-area polygon (possibly several rings joined through a vertex; even-odd rule, as
    `wzbench.geometry.points_in_polygon`), tested per tick with matplotlib's compiled crossing test."""

    def __init__(self, polygon):
        from matplotlib.path import Path  # already loaded with highway-env

        poly = np.asarray(polygon, float).reshape(-1, 2) if len(polygon) else np.zeros((0, 2))
        self.poly = poly
        self.path = Path(poly) if len(poly) >= 3 else None
        if self.path is not None:
            self.bbox = (float(poly[:, 0].min()), float(poly[:, 1].min()), float(poly[:, 0].max()),
                         float(poly[:, 1].max()))
        else:
            self.bbox = (math.inf, math.inf, -math.inf, -math.inf)

    def contains(self, x: float, y: float) -> bool:
        x0, y0, x1, y1 = self.bbox
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            return False
        return bool(self.path.contains_point((x, y)))
