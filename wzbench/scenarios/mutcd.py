"""MUTCD Part 6 formulas (MUTCD 2009 Tables 6C-2 to 6C-4; docs/scenarios.md), metric units: metres, m/s.

L is the merging taper length for a lateral offset W at speed v; the other tapers are fractions of it.
"""
from __future__ import annotations

MPH = 0.44704  # m/s per mph
HIGH_SPEED = 20.1  # m/s (45 mph): the formula switches here

# advance warning sign spacing A, B, C (m) by road type
SIGN_SPACING = {
    "urban_low": (30.0, 30.0, 30.0),
    "urban_high": (107.0, 107.0, 107.0),
    "rural": (152.0, 152.0, 152.0),
    "freeway": (305.0, 457.0, 805.0),
}
LATERAL_BUFFER_TYPICAL = 0.6
MIN_OPEN_LANE_WIDTH = 3.0  # to the near face of devices
MIN_SHOULDER_AS_LANE = 3.0
DOWNSTREAM_TAPER = (15.0, 30.0)  # length range, spacing about 6 m
DOWNSTREAM_TAPER_RULE = (50 * 0.3048, 100 * 0.3048)  # m a lane: 50-100 ft (Table 6C-3; the recipes draw the above)
FLAGGER_TAPER = (15.0, 30.0)
FLAGGER_TAPER_MIN = 50 * 0.3048  # m: a one-lane, two-way traffic taper is 50-100 ft (MUTCD Table 6C-3)
FLAGGER_TAPER_MAX = 100 * 0.3048
DOWNSTREAM_SPACING = 6.0
TAPER_SPACING_S = 0.68  # s * v: 1.0 x speed (mph) in feet
TANGENT_SPACING_S = 1.36  # s * v: 2.0 x speed (mph) in feet


def mph(v_mph: float) -> float:
    return v_mph * MPH


def taper_length(offset: float, speed: float) -> float:
    """Merging taper L (m) for lateral offset W (m) at speed v (m/s)."""
    if offset <= 0 or speed <= 0:
        raise ValueError("offset and speed must be positive")
    if speed < HIGH_SPEED:
        return offset * speed**2 / 12.0
    return 2.237 * offset * speed


def min_taper_length(kind: str, offset: float, speed: float) -> float:
    """Minimum length of a taper of the given kind (MUTCD Table 6C-3/6C-4)."""
    if kind == "merging_taper":
        return taper_length(offset, speed)
    if kind in ("shifting_taper", "return_taper"):
        return 0.5 * taper_length(offset, speed)
    if kind == "shoulder_taper":
        return taper_length(offset, speed) / 3.0
    if kind in ("flagger_taper",):
        return FLAGGER_TAPER[0]
    if kind == "downstream_taper":
        return DOWNSTREAM_TAPER[0]
    raise ValueError(f"no taper rule for {kind!r}")


def taper_spacing_max(speed: float) -> float:
    return TAPER_SPACING_S * speed


def tangent_spacing_max(speed: float) -> float:
    return TANGENT_SPACING_S * speed


def buffer_length(speed: float) -> float:
    """Longitudinal buffer B ~ stopping sight distance (Table 6C-2)."""
    return 2.5 * speed + speed**2 / 6.8


# longitudinal buffer of each scenario family as a fraction of B (MUTCD 6C.06 makes the buffer optional; each
# family documents its rule, docs/scenarios.md): recipes build B x U(1.0, 1.2) x fraction, the validator requires
# >= fraction x B. None: no longitudinal buffer (the fork's gore nose).
BUFFER_FRACTION: dict[str, float | None] = {
    "lane_closure_merge": 1.0, "lane_shift_return": 0.5, "merge_detour_return": 0.5, "straight_within_lane": 0.3,
    "open_lane_straight": 0.5, "exit_ramp": 0.6, "fork": None,
}
FREEWAY_SPEED = 22.352  # m/s (50 mph): a one-way multilane road at or above it is treated as a freeway


def arrow_board_required(one_way: bool, lanes: int, speed: float) -> bool:
    """MUTCD 6F.61: an arrow board shall be used for a lane closure on a freeway (here: a one-way carriageway of
    >= 2 lanes posted >= 50 mph)."""
    return bool(one_way and lanes >= 2 and speed >= FREEWAY_SPEED - 1e-6)


def road_type(speed: float, freeway: bool, urban: bool) -> str:
    if freeway:
        return "freeway"
    if urban:
        return "urban_high" if speed >= mph(40) else "urban_low"
    return "rural"


# MUTCD 2009 Table 6E-1, distance of the flagger station in advance of the work space (ft) by speed (mph): the
# stopping sight distance; speeds between the rows take the next higher row
FLAGGER_STATION_FT = {20: 115, 25: 155, 30: 200, 35: 250, 40: 305, 45: 360, 50: 425, 55: 495, 60: 570, 65: 645,
                      70: 730, 75: 820}
FT = 0.3048


def flagger_station_distance(speed: float) -> float:
    """Distance (m) of a flagger station (and its stop line) in advance of the work space (MUTCD Table 6E-1)."""
    mph_ = speed / MPH
    row = next((k for k in sorted(FLAGGER_STATION_FT) if k >= mph_ - 1e-6), max(FLAGGER_STATION_FT))
    return FLAGGER_STATION_FT[row] * FT


# Temporary signal timing (MUTCD 6F.84 leaves it to the engineer; the ITE Traffic Signal Timing Manual's formulas):
# yellow change interval y = t + v / (2 a), t = 1 s perception-reaction, a = 3.05 m/s^2 (10 ft/s^2), level road,
# kept to MUTCD 4D.26's 3-6 s; red clearance of the one-lane section r = (W + L) / v, W the section, L a vehicle
PERCEPTION_REACTION_S = 1.0
YELLOW_DECEL = 3.05
YELLOW_RANGE = (3.0, 6.0)
DESIGN_VEHICLE_LENGTH = 6.1  # m (20 ft, ITE's passenger car for the red clearance)


def yellow_interval(speed: float) -> float:
    y = PERCEPTION_REACTION_S + speed / (2.0 * YELLOW_DECEL)
    return min(max(y, YELLOW_RANGE[0]), YELLOW_RANGE[1])


def red_clearance(section_length: float, speed: float) -> float:
    return (section_length + DESIGN_VEHICLE_LENGTH) / max(speed, 0.1)
