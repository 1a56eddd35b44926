"""Six road-style generators standing in for CARLA's towns (docs/scenarios.md).

A style fixes the statistics (lanes, widths, speeds, curvature, shoulders, medians); `draw_road` samples
one road from them with the route's seeded generator.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wzbench.scenarios.model import RefSegment
from wzbench.scenarios.mutcd import mph


@dataclass(frozen=True)
class TownStyle:
    town: str
    description: str
    lanes_per_direction: tuple[int, ...]
    lane_width: float
    speed_mph: tuple[int, int]  # posted speed before work, inclusive range, 5 mph steps
    curvature: str  # gentle | tight | curves | sweeping | grid | straight
    two_way: bool
    shoulder: tuple[float, float]  # right (outer) shoulder width range
    median: tuple[float, float]  # median width range (0 = painted centre line)
    urban: bool
    freeway: bool
    parked_cars: bool
    workspace_length: tuple[float, float]


STYLES: dict[str, TownStyle] = {
    "town01": TownStyle("town01", "small town, two-lane two-way", (1,), 3.5, (30, 40), "gentle", True,
                        (1.8, 2.6), (0.0, 0.0), False, False, False, (40.0, 110.0)),
    "town02": TownStyle("town02", "small town, tighter", (1,), 3.2, (25, 35), "tight", True,
                        (1.1, 1.5), (0.0, 0.0), True, False, False, (30.0, 80.0)),
    "town03": TownStyle("town03", "urban multi-lane", (2,), 3.4, (30, 45), "curves", True,
                        (1.5, 2.2), (0.0, 0.0), True, False, False, (40.0, 120.0)),
    "town04": TownStyle("town04", "freeway", (3, 4), 3.6, (55, 65), "sweeping", False,
                        (3.0, 3.6), (0.0, 0.0), False, True, False, (80.0, 200.0)),
    "town05": TownStyle("town05", "urban grid + arterial", (2, 3), 3.4, (35, 45), "grid", True,
                        (1.5, 2.4), (2.0, 4.0), True, False, False, (40.0, 120.0)),
    "town10": TownStyle("town10", "downtown avenues", (2, 3), 3.3, (25, 35), "straight", True,
                        (2.4, 2.6), (0.0, 0.0), True, False, True, (30.0, 90.0)),
}


@dataclass
class RoadDraw:
    """One sampled road: everything a recipe needs to lay lanes out."""

    style: TownStyle
    lanes_per_direction: int
    lane_width: float
    speed: float  # approach (posted) speed, m/s
    zone_speed: float  # posted work-zone speed, m/s
    two_way: bool
    shoulder_right: float
    shoulder_left: float
    median: float

    @property
    def forward_left_edge(self) -> float:
        """Offset of the forward carriageway's left edge (centre line or median edge)."""
        return self.median / 2 if self.two_way else 0.0

    def forward_centre(self, i: int) -> float:
        return self.forward_left_edge + (i + 0.5) * self.lane_width

    def oncoming_centre(self, j: int) -> float:
        return -(self.median / 2 + (j + 0.5) * self.lane_width)

    @property
    def forward_right_edge(self) -> float:
        return self.forward_left_edge + self.lanes_per_direction * self.lane_width

    @property
    def left_edge(self) -> float:
        """Offset of the leftmost paved travel edge (oncoming outer edge or the carriageway's left edge)."""
        if self.two_way:
            return -(self.median / 2 + self.lanes_per_direction * self.lane_width)
        return 0.0


def draw_road(style: TownStyle, rng: np.random.Generator, *, one_way: bool = False,
              min_lanes: int = 1, min_shoulder: float = 0.0) -> RoadDraw:
    lanes = [n for n in style.lanes_per_direction if n >= min_lanes] or [max(min_lanes, max(style.lanes_per_direction))]
    n = int(rng.choice(lanes))
    lo, hi = style.speed_mph
    speed_mph = int(rng.choice(np.arange(lo, hi + 1, 5)))
    zone_mph = max(20, speed_mph - 10)
    shoulder = max(min_shoulder, float(rng.uniform(*style.shoulder)))
    two_way = style.two_way and not one_way
    median = float(rng.uniform(*style.median)) if two_way else 0.0
    left = shoulder if two_way else float(rng.uniform(1.2, 3.0)) if style.freeway else max(min_shoulder, 1.0)
    return RoadDraw(style, n, style.lane_width, mph(speed_mph), mph(zone_mph), two_way, shoulder,
                    max(left, min_shoulder), median)


def reference_segments(style: TownStyle, rng: np.random.Generator, upstream: float, zone: float,
                       downstream: float, straight_zone: bool = False) -> list[RefSegment]:
    """Reference line: an upstream piece, the zone piece and a downstream piece, shaped by the style.

    Tight corners stay outside the zone; forks and exits (`straight_zone`) keep the zone and what follows
    it straight so branches never fold over the reference line.
    """
    sign = lambda: 1.0 if rng.random() < 0.5 else -1.0  # noqa: E731
    segs: list[RefSegment] = []
    kind = style.curvature

    def arc(length, radius):
        return RefSegment("arc", float(length), float(sign() / radius))

    def straight(length):
        return RefSegment("straight", float(length), 0.0)

    if kind == "tight":  # a corner before the zone, tight turns after it
        r = rng.uniform(35, 60)
        turn = min(np.radians(rng.uniform(45, 90)), (upstream - 40.0) / r)
        lead = upstream - 20.0 - r * turn
        segs += [straight(lead), arc(r * turn, r), straight(20.0 + zone)]
        if straight_zone:
            segs.append(straight(downstream))
        else:
            segs += [straight(downstream * 0.4), arc(downstream * 0.6, rng.uniform(40, 70))]
    elif kind == "gentle":
        segs += [arc(upstream, rng.uniform(250, 500)), straight(zone)]
        segs.append(straight(downstream) if straight_zone else arc(downstream, rng.uniform(200, 400)))
    elif kind == "curves":
        zone_piece = straight(zone) if straight_zone else arc(zone, rng.uniform(250, 450))
        segs += [straight(upstream * 0.5), arc(upstream * 0.5, rng.uniform(120, 250)), zone_piece]
        segs.append(straight(downstream) if straight_zone else arc(downstream, rng.uniform(120, 250)))
    elif kind == "sweeping":
        segs += [arc(upstream, rng.uniform(900, 1800))]
        segs.append(straight(zone + downstream) if straight_zone else arc(zone + downstream, rng.uniform(1200, 2500)))
    elif kind == "grid":  # junction-dense arterial: straight blocks with slight kinks
        segs += [straight(upstream * 0.6), arc(upstream * 0.4, rng.uniform(300, 600)), straight(zone)]
        segs.append(straight(downstream))
    else:  # straight avenues
        segs += [straight(upstream + zone + downstream)]
    return [s for s in segs if s.length > 0.5]
