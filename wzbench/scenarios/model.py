"""Layout data model: plain dataclasses with a JSON round trip (schema version 1).

Frames: world x/y in metres with yaw measured from +x towards +y (highway-env's and CARLA's convention:
for a vehicle heading along +x, +y is to its right). Lateral offsets `d` are positive to the right of the
reference line's direction of travel. Angles are stored in degrees in the files (`*_deg` fields) and in
radians inside code that computes with them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

SCHEMA_VERSION = 1

TOWNS = ("town01", "town02", "town03", "town04", "town05", "town10")
FAMILIES = (
    "lane_closure_merge",
    "lane_shift_return",
    "merge_detour_return",
    "straight_within_lane",
    "open_lane_straight",
    "exit_ramp",
    "fork",
)
# device type -> (height, width across traffic, length along road) in metres (spec sec. 4)
DEVICE_SIZES: dict[str, tuple[float, float, float]] = {
    "traffic_cone": (0.71, 0.36, 0.36),
    "drum": (1.0, 0.58, 0.58),
    "type3_barricade": (1.52, 0.8, 2.4),
    "fence_panel": (1.83, 0.6, 3.4),
    "movable_barrier": (0.81, 0.61, 1.0),
    "vertical_panel": (1.0, 0.45, 0.45),  # panel 0.3 x 0.05 on a 0.45 m base: the base is the footprint
    "jersey_barrier": (0.81, 0.61, 3.81),
    "fshape_barrier": (0.81, 0.61, 3.81),
    "constant_slope_barrier": (1.07, 0.6, 6.1),
    # trailer-mounted flashing arrow board, MUTCD 6F.61 Type C: a 96 x 48 in panel (2.44 x 1.22 m) facing traffic,
    # its bottom 7 ft (2.13 m) above the road, on a 3.0 m trailer; static (it blocks like a barrier)
    "arrow_board": (3.35, 2.44, 3.0),
}
DEVICE_TYPES = tuple(DEVICE_SIZES)
SIGNAL_DEVICES = ("arrow_board",)  # devices that warn and guide but do not channelise
# the nine channelising device types: what a layout's `device_type` label names (its main device)
CHANNELISING_TYPES = tuple(t for t in DEVICE_TYPES if t not in SIGNAL_DEVICES)
POINT_DEVICES = ("traffic_cone", "drum", "type3_barricade", "vertical_panel")
LINE_DEVICES = ("fence_panel", "movable_barrier", "jersey_barrier", "fshape_barrier", "constant_slope_barrier")
# CARLA-style blueprint names used in collision messages
DEVICE_BLUEPRINTS = {
    "traffic_cone": "static.prop.trafficcone",
    "drum": "static.prop.drum",
    "type3_barricade": "static.prop.barricade",
    "fence_panel": "static.prop.fence",
    "movable_barrier": "static.prop.movablebarrier",
    "vertical_panel": "static.prop.verticalpanel",
    "jersey_barrier": "static.prop.jerseybarrier",
    "fshape_barrier": "static.prop.fshapebarrier",
    "constant_slope_barrier": "static.prop.constantslopebarrier",
    "arrow_board": "static.prop.trafficwarning",  # CARLA's trailer-mounted arrow board
}
PROP_KINDS = ("work_vehicle", "worker", "parked_car", "sign", "flagger", "temporary_signal")
CONTROL_PROPS = ("flagger", "temporary_signal")  # props showing a traffic control's state (v4)
# one colour per device type and prop kind (0-255 RGB) for every top-down picture (atlas, sim render)
OBJECT_COLOURS: dict[str, tuple[int, int, int]] = {
    "traffic_cone": (255, 120, 0),
    "drum": (255, 80, 20),
    "type3_barricade": (250, 250, 250),
    "fence_panel": (70, 110, 200),
    "movable_barrier": (250, 210, 0),
    "vertical_panel": (255, 160, 40),
    "jersey_barrier": (185, 185, 180),
    "fshape_barrier": (205, 200, 190),
    "constant_slope_barrier": (160, 160, 150),
    "arrow_board": (255, 245, 120),
    "work_vehicle": (250, 190, 20),
    "worker": (190, 255, 40),
    "parked_car": (120, 80, 160),
    "sign": (255, 60, 200),
    "flagger": (255, 150, 200),
    "temporary_signal": (40, 160, 255),
}
LINE_TYPES = ("none", "dashed_white", "solid_white", "solid_yellow", "double_yellow")
LANE_KINDS = ("travel", "shoulder", "ramp", "branch")
GEOMETRY_KINDS = ("straight", "circular", "poly")
ELEMENT_KINDS = (
    "advance_sign",
    "shoulder_taper",
    "merging_taper",
    "shifting_taper",
    "flagger_taper",
    "buffer",
    "work_space",
    "crossover",
    "two_way_section",
    "return_taper",
    "downstream_taper",
    "end_sign",
    "arrow_board",
)
COMMANDS = {
    "VOID": -1,
    "LEFT": 1,
    "RIGHT": 2,
    "STRAIGHT": 3,
    "LANEFOLLOW": 4,
    "CHANGELANELEFT": 5,
    "CHANGELANERIGHT": 6,
}
TRAFFIC_KINDS = ("lead", "oncoming", "slow", "adjacent", "work_vehicle")
WEATHER_IDS = ("clear_day", "foggy_dusk", "storm_night")
# CARLA WeatherParameters for the three closed-loop weathers (docs/sensors.md, "Weather and lighting")
WEATHERS: dict[str, dict[str, float]] = {
    "clear_day": dict(cloudiness=5, precipitation=0, precipitation_deposits=0, wetness=0, wind_intensity=10,
                      sun_azimuth_angle=-1, sun_altitude_angle=45, fog_density=2),
    "foggy_dusk": dict(cloudiness=60, precipitation=0, precipitation_deposits=0, wetness=0, wind_intensity=10,
                       sun_azimuth_angle=-1, sun_altitude_angle=10, fog_density=60),
    "storm_night": dict(cloudiness=100, precipitation=90, precipitation_deposits=80, wetness=90,
                        wind_intensity=100, sun_azimuth_angle=-1, sun_altitude_angle=-25, fog_density=15),
}


@dataclass
class RefSegment:
    """One piece of the road's reference line: `straight` (curvature 0) or `arc` (signed curvature 1/m,
    positive turning towards +d, i.e. to the right)."""

    kind: str
    length: float
    curvature: float = 0.0


@dataclass
class Lane:
    """A lane of the map, as an HD map would have it (before the work zone changes anything)."""

    lane_id: str
    kind: str  # one of LANE_KINDS
    direction: int  # +1 along the route's direction of travel, -1 oncoming
    width: float
    offset: float  # lateral offset of the centre from the reference line at its start (m, + right)
    left_line: str
    right_line: str
    speed_limit: float  # m/s
    geometry: dict  # {"kind": "straight"|"circular"|"poly", ...} see wzbench.scenarios.geometry
    centre: list[list[float]]  # world [x, y] polyline in the lane's direction of travel, ~2 m spacing
    closed: list[list[float]] = field(default_factory=list)  # [s0, s1] station ranges closed by the zone
    s_start: float = 0.0  # reference stations covered by this lane
    s_end: float = 0.0


@dataclass
class Junction:
    """A split of the road: `exit` (a ramp leaves on the right) or `fork` (two branches)."""

    kind: str
    station: float
    branch_lane_ids: list[str]


@dataclass
class Road:
    reference: list[RefSegment]
    lanes: list[Lane]
    speed_limit: float
    two_way: bool
    shoulder_left: float
    shoulder_right: float
    origin: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # x, y, yaw_deg of station 0
    junctions: list[Junction] = field(default_factory=list)


@dataclass
class ZoneElement:
    """One part of the temporary traffic control zone, upstream to downstream."""

    kind: str  # one of ELEMENT_KINDS
    s_start: float
    s_end: float
    d_start: float  # lateral offset of the device line at s_start
    d_end: float
    length_min: float = 0.0  # MUTCD minimum length for this element (0 = no rule)
    spacing_max: float = 0.0  # MUTCD maximum device spacing (0 = no rule)
    device_ids: list[int] = field(default_factory=list)


REMOVALS = ("scar", "clean")  # how a removed line was taken out: ground off, leaving a scar, or leaving no trace


@dataclass
class TemporaryLine:
    """A temporary pavement marking of the work zone (MUTCD 6F.78): the centre of the line as a world polyline
    (~1 m spacing, downstream), painted like a map line of `line_type`."""

    line_type: str  # one of LINE_TYPES but "none"
    points: list[list[float]]


@dataclass
class RemovedLine:
    """A stretch of a map lane's line taken out for the work zone (MUTCD 6F.77): not painted between the reference
    stations s_start and s_end; `removal` "scar" leaves a faint scar of the line's pattern, "clean" nothing."""

    lane_id: str
    side: str  # "left" | "right": the lane's line on that side of its direction of travel
    s_start: float
    s_end: float
    removal: str = "scar"  # one of REMOVALS


@dataclass
class WorkZone:
    speed_limit: float  # posted work-zone speed, m/s
    approach_speed: float  # speed used for the MUTCD formulas, m/s
    side: str  # "left" | "right" | "centre"
    offset: float  # lateral offset W used for the merging / shifting taper
    closed_lane_ids: list[str]
    elements: list[ZoneElement]
    closed_area: list[list[float]]  # world polygon of the closed area (work space + buffer + tapers)
    # Scenarios v4 (wzbench.scenarios.remarking): temporary markings along a shifted path and the stretches of the
    # map's lines taken out under it (MUTCD 6F.77-78); left out of the file when empty (v2 layouts carry none)
    temporary_lines: list[TemporaryLine] = field(default_factory=list, metadata={"omit_empty": True})
    removed_lines: list[RemovedLine] = field(default_factory=list, metadata={"omit_empty": True})


@dataclass
class Device:
    device_id: int
    type: str  # one of DEVICE_TYPES
    x: float
    y: float
    yaw_deg: float
    length: float
    width: float
    height: float
    element: str  # ZoneElement kind it belongs to


@dataclass
class Prop:
    prop_id: int
    kind: str  # one of PROP_KINDS
    x: float
    y: float
    yaw_deg: float
    length: float
    width: float
    height: float


@dataclass
class CorridorLane:
    """A lane of the drivable corridor through the zone (open, shifted or detour lane)."""

    corridor_id: str
    direction: int
    width: float
    centre: list[list[float]]  # world polyline in its direction of travel
    option_ids: list[str]  # trajectory options this corridor lane serves


@dataclass
class TrajectoryOption:
    option_id: str
    command: str  # route command it matches (key of COMMANDS)
    points: list[list[float]]  # world polyline, 1 m spacing


@dataclass
class Route:
    option_id: str  # trajectory option this route follows
    start: list[float]  # x, y, yaw_deg
    end: list[float]
    waypoints: list[list[float]]  # dense, 1 m apart
    commands: list[list]  # [[first_waypoint_index, command], ...] in order
    trigger: list[float]  # x, y, yaw_deg of the WorkZone scenario trigger point
    length: float


@dataclass
class TrafficSpec:
    kind: str  # one of TRAFFIC_KINDS
    path: str  # "option:<id>", "corridor:<id>" or "lane:<id>"
    s0: float  # start distance along its path, m
    speed: float  # desired speed, m/s
    length: float = 4.6
    width: float = 1.9
    # a work vehicle (v4) waits parked `offset` m beside its path (right +) at s0, then pulls out over `pull_out` m
    offset: float = field(default=0.0, metadata={"omit_empty": True})
    pull_out: float = field(default=0.0, metadata={"omit_empty": True})


CONTROL_KINDS = ("flagger", "signal")  # one-lane two-way traffic control (MUTCD 6C.11 / TA-10, 6C.14 / TA-12)


@dataclass
class StopLine:
    """Where one direction of a one-lane two-way operation waits: a line across its lane (world frame)."""

    direction: int  # +1 the route's direction of travel, -1 oncoming
    x: float  # centre of the line
    y: float
    yaw_deg: float  # the direction of travel it stops
    half_width: float  # half the lane it spans, m
    lane_id: str  # the map lane it stands on


@dataclass
class TrafficControl:
    """A flagger pair or a temporary traffic signal pair alternating one lane between the two directions.

    Times (s): `green` per direction (SLOW for a flagger), `yellow` change interval (signals), `all_red` red
    clearance of the one-lane section; `offset` into the cycle at t = 0 (seeded). Its states come from
    wzbench.sim.signals; `prop_ids` are the flaggers / signal heads standing at the stop lines."""

    control_id: int
    kind: str  # one of CONTROL_KINDS
    stop_lines: list[StopLine]  # one per direction: [route direction, oncoming]
    section_length: float  # m between the stop lines, along the open lane
    green: float
    yellow: float
    all_red: float
    offset: float
    prop_ids: list[int] = field(default_factory=list)


@dataclass
class Walk:
    """A worker walking to and fro along a polyline inside the work space (v4): at `speed` m/s, `phase` m into
    its there-and-back cycle at t = 0 (wzbench.sim.movers)."""

    prop_id: int
    points: list[list[float]]
    speed: float
    phase: float


@dataclass
class Layout:
    schema_version: int
    layout_id: str
    index: int  # 0..75 in catalogue order
    town: str
    family: str
    seed: int
    device_type: str  # main channelising device type
    road: Road
    work_zone: WorkZone
    devices: list[Device]
    props: list[Prop]
    corridor: list[CorridorLane]
    trajectory_options: list[TrajectoryOption]
    route: Route
    traffic: list[TrafficSpec]
    params: dict  # recipe parameters actually drawn (for provenance)
    # Scenarios v4: one-lane two-way traffic control; left out of the file when empty (v2 layouts carry none)
    controls: list[TrafficControl] = field(default_factory=list, metadata={"omit_empty": True})
    walks: list[Walk] = field(default_factory=list, metadata={"omit_empty": True})  # v4: workers that move
