"""Posted speed limits along a layout: the work-zone span on the road's reference line and the limit at any point.

Used by the runner's criteria (route timeout, speeding) and, through wzbench.api.map_track, by MAP-track agents
that hold the layout; it sits below both so that neither imports the other.
"""
from __future__ import annotations

import math

import numpy as np

from wzbench.geometry import as_points
from wzbench.scenarios import model as M

# Zone elements outside the speed-controlled span (the advance warning signs and the END ROAD WORK sign).
_UNPOSTED_ELEMENTS = ("advance_sign", "end_sign")


def reference_stations(layout: M.Layout, points) -> np.ndarray:
    """Station along the road's reference line of each point (nearest sample, 0.25 m resolution)."""
    from wzbench.scenarios.frenet import ReferenceLine

    ref = ReferenceLine(layout.road.reference, layout.road.origin)
    s = np.linspace(0.0, ref.length, max(2, int(math.ceil(ref.length / 0.25)) + 1))
    xy = ref.to_world(s, np.zeros_like(s))
    from scipy.spatial import cKDTree  # loaded on first use: agent processes import this module

    _, idx = cKDTree(xy).query(as_points(points))
    return s[idx]


def zone_span(layout: M.Layout) -> tuple[float, float]:
    """Reference stations [s0, s1] where the work-zone speed limit is posted: transition to termination."""
    els = [e for e in layout.work_zone.elements if e.kind not in _UNPOSTED_ELEMENTS] or layout.work_zone.elements
    if not els:
        return (math.inf, -math.inf)
    return (min(min(e.s_start, e.s_end) for e in els), max(max(e.s_start, e.s_end) for e in els))


def zone_mask(layout: M.Layout, points) -> np.ndarray:
    """True for points inside the posted work-zone span."""
    s0, s1 = zone_span(layout)
    st = reference_stations(layout, points)
    return (st >= s0) & (st <= s1)


def speed_limits(layout: M.Layout, points) -> np.ndarray:
    """Posted speed (m/s) at each point: the work-zone speed inside the zone span, the road's elsewhere."""
    inside = zone_mask(layout, points)
    return np.where(inside, layout.work_zone.speed_limit, layout.road.speed_limit)
