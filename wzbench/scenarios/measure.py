"""Measure a layout's work zone from its world-frame geometry (for the validator).

Devices, props and lane centre lines are projected onto the road's reference line (rebuilt from
`road.reference` and `road.origin`), giving each a station s along the road and an offset d (m, + right).
Nothing recorded by a recipe (element stations, `length_min`, `spacing_max`, `work_zone.offset`) is read:
an element is only the list of devices it groups.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from wzbench.scenarios import model as M
from wzbench.scenarios.frenet import ReferenceLine

SAMPLE = 1.0  # m between reference samples for the coarse projection
ON_LINE = 0.6  # m: a device of another element continues a device line when this close to its fitted line
LINE_REACH = 7.5  # m: how far upstream of a line's first device the line before it may end (a barrier segment)


class RoadFrame:
    """Station/offset projection onto a layout's reference line."""

    def __init__(self, layout: M.Layout):
        self.ref = ReferenceLine(layout.road.reference, layout.road.origin)
        self.s = np.arange(0.0, self.ref.length + SAMPLE, SAMPLE)
        self.xy = self.ref.to_world(self.s, np.zeros_like(self.s))
        self.tree = cKDTree(self.xy)
        self.lane_sd: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # lanes_at's projected centre lines

    def project(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """(s, d) of world points (N, 2)."""
        pts = np.asarray(xy, dtype=float).reshape(-1, 2)
        s = self.s[self.tree.query(pts)[1]] if len(pts) else np.empty(0)  # nearest sample
        for _ in range(3):  # Newton steps along the exact reference
            x, y, yaw = self.ref.pose(s)
            s = np.clip(s + (pts[:, 0] - x) * np.cos(yaw) + (pts[:, 1] - y) * np.sin(yaw), 0.0, self.ref.length)
        x, y, yaw = self.ref.pose(s)
        d = -(pts[:, 0] - x) * np.sin(yaw) + (pts[:, 1] - y) * np.cos(yaw)
        return s, d


@dataclass
class DeviceLine:
    """One element's devices as placed: stations and offsets in the road frame, sorted by station."""

    kind: str
    index: int  # position in work_zone.elements
    ids: list[int]
    types: list[str]
    s: np.ndarray
    d: np.ndarray
    lengths: np.ndarray
    s_first: float = 0.0  # extent: from the device that starts the line (possibly another element's) to the last;
    s_last: float = 0.0  # barriers and fences count from end to end

    def fit(self, s) -> np.ndarray:
        """Offset of the straight line fitted through the devices (the line itself when it has one device)."""
        if len(self.s) < 2 or np.ptp(self.s) < 1e-6:
            return np.full(np.shape(s), float(np.mean(self.d)))
        k, c = np.polyfit(self.s, self.d, 1)
        return k * np.asarray(s, dtype=float) + c

    @property
    def length(self) -> float:
        return self.s_last - self.s_first


def device_lines(layout: M.Layout, frame: RoadFrame) -> list[DeviceLine]:
    """Every element that groups devices, measured; extents start at the last device of an upstream line that the
    element continues (a taper placed without its first device begins where the line before it ends)."""
    by_id = {d.device_id: d for d in layout.devices}
    all_xy = np.array([[d.x, d.y] for d in layout.devices], dtype=float).reshape(-1, 2)
    all_s, all_d = frame.project(all_xy) if len(all_xy) else (np.zeros(0), np.zeros(0))
    pos = {d.device_id: k for k, d in enumerate(layout.devices)}
    half = np.array([d.length / 2 if d.type in M.LINE_DEVICES else 0.0 for d in layout.devices])
    lines = []
    for i, el in enumerate(layout.work_zone.elements):
        ids = [j for j in el.device_ids if j in by_id]
        if not ids:
            continue
        k = np.array([pos[j] for j in ids])
        order = np.argsort(all_s[k], kind="stable")
        k = k[order]
        line = DeviceLine(el.kind, i, [ids[o] for o in order], [by_id[ids[o]].type for o in order], all_s[k],
                          all_d[k], np.array([by_id[ids[o]].length for o in order]))
        line.s_first, line.s_last = float(line.s[0] - half[k[0]]), float(line.s[-1] + half[k[-1]])
        others = np.setdiff1d(np.arange(len(all_s)), k)
        if len(line.s) >= 2 and len(others):
            line.s_first = _line_start(line, all_s[others] + half[others], all_d[others])
        lines.append(line)
    return lines


def _line_start(line: DeviceLine, ends: np.ndarray, d: np.ndarray) -> float:
    """Where a device line starts when the device line before it ends just upstream: a taper starts where its
    fitted line leaves the offset of that line's last device; a tangent starts at that device."""
    step = float(np.median(np.diff(line.s)))
    near = (ends < line.s_first) & (ends >= line.s_first - 1.5 * step - LINE_REACH)
    slope = float(np.polyfit(line.s, line.d, 1)[0]) if np.ptp(line.s) > 1e-6 else 0.0
    near &= np.abs(d - line.d[0]) <= abs(slope) * (line.s_first - ends) + ON_LINE  # on this line's way in
    if not near.any():
        return line.s_first
    j = int(np.flatnonzero(near)[np.argmax(ends[near])])  # the nearest such device upstream
    if abs(slope) > 1e-3:
        s_meet = line.s_first + (d[j] - float(line.fit(line.s_first))) / slope
        if ends[j] - 1.0 <= s_meet <= line.s_first:
            return float(max(s_meet, ends[j]))
        return line.s_first
    if abs(d[j] - float(line.fit(ends[j]))) < ON_LINE:
        return float(ends[j])
    return line.s_first


@dataclass
class LaneAt:
    lane_id: str
    kind: str
    direction: int
    width: float
    d: float  # centre offset at the station asked


def lanes_at(layout: M.Layout, frame: RoadFrame, station: float) -> list[LaneAt]:
    """Map lanes covering `station`, with their centre offsets there (from their centre polylines)."""
    out = []
    for lane in layout.road.lanes:
        if lane.lane_id not in frame.lane_sd:
            c = np.asarray(lane.centre, dtype=float)
            s, d = frame.project(c[:: max(1, len(c) // 400)])
            o = np.argsort(s)
            frame.lane_sd[lane.lane_id] = s[o], d[o]
        s, d = frame.lane_sd[lane.lane_id]
        if len(s) < 2 or not s[0] - 1.0 <= station <= s[-1] + 1.0:
            continue
        out.append(LaneAt(lane.lane_id, lane.kind, lane.direction, lane.width, float(np.interp(station, s, d))))
    return out


def crossed_width(lanes: list[LaneAt], d_a: float, d_b: float, kinds: tuple[str, ...]) -> tuple[float, list[str]]:
    """Total width of the lanes of `kinds` whose centres lie between offsets d_a and d_b (the lanes a taper closes or
    a device line sweeps across), and their ids."""
    lo, hi = min(d_a, d_b), max(d_a, d_b)
    hit = [ln for ln in lanes if ln.kind in kinds and lo < ln.d < hi]
    return float(sum(ln.width for ln in hit)), [ln.lane_id for ln in hit]


def road_speed(layout: M.Layout) -> float:
    """Posted speed of the road (m/s): the fastest forward travel lane of the map."""
    speeds = [ln.speed_limit for ln in layout.road.lanes if ln.kind == "travel" and ln.direction > 0]
    return max(speeds) if speeds else layout.road.speed_limit


def is_one_way(layout: M.Layout) -> bool:
    return not any(ln.kind == "travel" and ln.direction < 0 for ln in layout.road.lanes)


def forward_lane_count(layout: M.Layout) -> int:
    return len({ln.lane_id for ln in layout.road.lanes if ln.kind == "travel" and ln.direction > 0
                and ln.lane_id.startswith("f")})
