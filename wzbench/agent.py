"""The agent side of the benchmark: protocol, sensor specs, observations, the route plan and the registry.

An agent is any object with::

    track: str                     # SENSORS (default) or MAP (privileged ground truth allowed)
    decision_hz: float             # optional, 20 (every tick) by default; 10 -> called every other tick
    sensors() -> list[SensorSpec | dict]
    setup(plan: RoutePlan, config: dict) -> None
    check_config(config: dict) -> None   # optional classmethod, run once before any route (InputError)
    weights_files(config: dict) -> list   # optional classmethod: the files it drives with (provenance)
    run_step(obs: Observation, timestamp: float) -> wzbench.control.Control
    destroy() -> None

`obs` maps a sensor id to ``(frame, data)`` like the CARLA leaderboard's ``input_data``: camera uint8
(H, W, 4) BGRA, LiDAR float32 (N, 4), GNSS [lat, lon, alt], IMU [acc xyz, gyro xyz, compass], speedometer
``{"speed": m/s}`` and, on the MAP track only, the privileged ``sensor.privileged.ground_truth`` whose data is a
:class:`GroundTruth` snapshot (wzbench.privileged: sealed copies, never the live world).

Everything an agent receives is a copy or read-only: sensor arrays and the route plan's arrays have
``writeable=False``, specs and snapshots are frozen dataclasses, the config is the route's own deep copy.

Agents are named: :func:`resolve_agent` turns ``expert`` / ``map_follower`` / ``bfpp_cam`` ... or
``path/to/file.py:ClassName`` into an :class:`AgentSpec`; modules are imported only when resolved.
"""
from __future__ import annotations

import copy
import importlib
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from wzbench.control import Control
from wzbench.errors import InputError
from wzbench.geometry import cumulative_length, headings, project_points, wrap_angle
from wzbench.privileged import GroundTruth, read_only  # noqa: F401  (GroundTruth: part of this API)
from wzbench.scenarios.model import COMMANDS

# --------------------------------------------------------------------------------------------------- tracks
SENSORS = "SENSORS"  # sensor-only: cameras, LiDAR, GNSS, IMU, speedometer
MAP = "MAP"  # privileged: may also ask for the ground-truth sensor (like CARLA's map track)
TRACKS = (SENSORS, MAP)

# ------------------------------------------------------------------------------------------------- sensors
CAMERA = "sensor.camera.rgb"
LIDAR = "sensor.lidar.ray_cast"
GNSS = "sensor.other.gnss"
IMU = "sensor.other.imu"
SPEEDOMETER = "sensor.speedometer"
GROUND_TRUTH = "sensor.privileged.ground_truth"
RADAR = "sensor.other.radar"
OPENDRIVE_MAP = "sensor.opendrive_map"  # MAP track: the layout's OpenDRIVE text at reading_frequency
SENSOR_TYPES = (CAMERA, LIDAR, RADAR, GNSS, IMU, SPEEDOMETER, OPENDRIVE_MAP, GROUND_TRUTH)
RENDERED_TYPES = (CAMERA, LIDAR)  # produced by wzbench.sensors; the others come from the ego state
MAX_CAMERA_PX = 4096


class SensorError(ValueError):
    """The agent's sensor list is invalid: scored as `Agent's sensors were invalid`."""


@dataclass(frozen=True)
class SensorSpec:
    """One sensor of the rig. Mount frame: x forward, y right, z up (m); roll, pitch, yaw in degrees."""

    type: str
    id: str
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    width: int | None = None  # cameras
    height: int | None = None
    fov: float | None = None
    params: dict = field(default_factory=dict)  # type-specific extras (LiDAR channels, range, ...)

    @classmethod
    def from_any(cls, spec) -> "SensorSpec":
        """Accept a SensorSpec or a CARLA-style dict (unknown keys go into `params`)."""
        if isinstance(spec, SensorSpec):
            return spec
        if not isinstance(spec, Mapping):
            raise SensorError(f"a sensor must be a SensorSpec or a dict, got {type(spec).__name__}")
        names = {f.name for f in fields(cls)} - {"params"}
        known = {k: v for k, v in spec.items() if k in names}
        extra = {k: v for k, v in spec.items() if k not in names}
        extra.update(spec.get("params", {}) or {})
        if "type" not in known or "id" not in known:
            raise SensorError(f"sensor {dict(spec)!r} needs 'type' and 'id'")
        return cls(**known, params=extra)

    def to_dict(self) -> dict:
        return asdict(self)


def validate_sensors(specs, track: str) -> list[SensorSpec]:
    """Check an agent's sensor list for its track; raises SensorError naming the sensor and the rule."""
    if track not in TRACKS:
        raise SensorError(f"agent track {track!r} is not one of {', '.join(TRACKS)}")
    if specs is None or isinstance(specs, (str, bytes, Mapping)):
        raise SensorError("sensors() must return a list of sensor specs")
    out: list[SensorSpec] = []
    seen: set[str] = set()
    for raw in specs:
        spec = SensorSpec.from_any(raw)
        where = f"sensor {spec.id!r}"
        if not isinstance(spec.id, str) or not spec.id:
            raise SensorError(f"sensor ids must be non-empty strings, got {spec.id!r}")
        if spec.id in seen:
            raise SensorError(f"{where}: duplicate id")
        seen.add(spec.id)
        if spec.type not in SENSOR_TYPES:
            raise SensorError(f"{where}: unknown type {spec.type!r} (allowed: {', '.join(SENSOR_TYPES)})")
        problem = leaderboard_rules(spec, track)  # wzbench.sensor_rules: the leaderboard's own rules
        if problem:
            raise SensorError(problem)
        if spec.type == GROUND_TRUTH and track != MAP:
            raise SensorError(f"{where}: {GROUND_TRUTH} is privileged and needs track {MAP!r}")
        for name in ("x", "y", "z", "roll", "pitch", "yaw"):
            v = getattr(spec, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise SensorError(f"{where}: {name} must be a finite number, got {v!r}")
        if spec.type == CAMERA:
            for name in ("width", "height"):
                v = getattr(spec, name)
                if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_CAMERA_PX:
                    raise SensorError(f"{where}: {name} must be an integer in [1, {MAX_CAMERA_PX}], got {v!r}")
            if not isinstance(spec.fov, (int, float)) or isinstance(spec.fov, bool) or not 1 <= spec.fov <= 179:
                raise SensorError(f"{where}: fov must be in [1, 179] degrees, got {spec.fov!r}")
        if not isinstance(spec.params, Mapping):
            raise SensorError(f"{where}: params must be a mapping, got {type(spec.params).__name__}")
        out.append(replace(spec, params=copy.deepcopy(dict(spec.params))))  # the harness's own copy
    from wzbench import sensor_rules

    problem = sensor_rules.check_counts([s.type for s in out])
    if problem:
        raise SensorError(problem)
    return out


def leaderboard_rules(spec: SensorSpec, track: str) -> str | None:
    """The leaderboard's per-sensor rules (type per track, attributes, mount radius) for one spec, or None."""
    from wzbench import sensor_rules

    if spec.type != GROUND_TRUTH:
        problem = sensor_rules.check_type(spec.id, spec.type, track)
        if problem:
            return problem
    attrs = dict(spec.params) if isinstance(spec.params, Mapping) else {}
    attrs.update(width=spec.width, height=spec.height, fov=spec.fov)
    problem = sensor_rules.check_attributes(spec.id, spec.type, attrs)
    if problem:
        return problem
    pose = [spec.x, spec.y, spec.z]
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pose):
        return sensor_rules.check_mount(spec.id, *map(float, pose))
    return None


def track_of(agent) -> str:
    return getattr(agent, "track", SENSORS)


def provenance_of(agent) -> dict | None:
    """What the agent says it ran with (e.g. {"weights": .., "weights_sha256": ..}), read after setup() and kept
    in every route record as `agent_provenance`: a JSON object of at most 4 kB, else nothing is recorded (an
    optional attribute never fails a route)."""
    import json

    try:
        prov = getattr(agent, "provenance", None)  # a property may compute it
        if callable(prov):
            prov = prov()
    except Exception:  # noqa: BLE001 - optional metadata never fails a route
        return None
    if not isinstance(prov, dict):
        return None
    try:
        text = json.dumps(prov, sort_keys=True)
    except (TypeError, ValueError):
        return None
    return json.loads(text) if len(text) <= 4096 else None


# -------------------------------------------------------------------------------------------- observation
class Observation(Mapping):
    """Sensor id -> (frame, data), plus the tick's `frame` and `timestamp` (s)."""

    __slots__ = ("frame", "timestamp", "_data")

    def __init__(self, frame: int, timestamp: float, data: dict[str, tuple[int, Any]]):
        self.frame = frame
        self.timestamp = timestamp
        self._data = data

    def __getitem__(self, key):
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self):
        return len(self._data)

    def __repr__(self):
        return f"Observation(frame={self.frame}, timestamp={self.timestamp:.2f}, sensors={list(self._data)})"


# --------------------------------------------------------------------------------------- frames and GNSS
EARTH_RADIUS = 6378137.0  # m, CARLA's geo-reference with lat0 = lon0 = 0


def world_to_ego(points, x: float, y: float, yaw: float) -> np.ndarray:
    """World (N, 2) points -> ego frame (x forward, y right) for an ego at (x, y, yaw)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    return np.column_stack([dx * c + dy * s, -dx * s + dy * c])


def ego_to_world(points, x: float, y: float, yaw: float) -> np.ndarray:
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack([x + pts[:, 0] * c - pts[:, 1] * s, y + pts[:, 0] * s + pts[:, 1] * c])


def xy_to_gnss(xy) -> np.ndarray:
    """World (N, 2) -> (N, 3) [lat, lon, alt] (deg, deg, m); +y (south in CARLA) lowers the latitude."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    lon = np.degrees(pts[:, 0] / EARTH_RADIUS)
    lat = np.degrees(2.0 * np.arctan(np.exp(-pts[:, 1] / EARTH_RADIUS)) - np.pi / 2)
    return np.column_stack([lat, lon, np.zeros(len(pts))])


def gnss_to_xy(gnss) -> np.ndarray:
    """Inverse of :func:`xy_to_gnss`: (N, >=2) [lat, lon, ...] -> world (N, 2)."""
    g = np.asarray(gnss, dtype=float).reshape(-1, np.shape(gnss)[-1])
    x = np.radians(g[:, 1]) * EARTH_RADIUS
    y = -EARTH_RADIUS * np.log(np.tan(np.pi / 4 + np.radians(g[:, 0]) / 2))
    return np.column_stack([x, y])


def compass_from_yaw(yaw: float) -> float:
    """CARLA IMU compass (rad, 0 = north = -y, clockwise towards +x) from a world yaw."""
    return float((yaw + math.pi / 2) % (2 * math.pi))


def yaw_from_compass(compass: float) -> float:
    return float(wrap_angle(compass - math.pi / 2))


# --------------------------------------------------------------------------------------------- route plan
PLAN_SPACING_M = 50.0  # the global plan keeps a point every 50 m plus every command change (leaderboard style)
COMMAND_NAMES = {v: k for k, v in COMMANDS.items()}


@dataclass(frozen=True)
class RoutePlan:
    """The global plan an agent gets: downsampled route points with the command in force at each.

    `xy` world metres (N, 2), `commands` ints (VOID -1, LEFT 1, RIGHT 2, STRAIGHT 3, LANEFOLLOW 4,
    CHANGELANELEFT 5, CHANGELANERIGHT 6), `gnss` (N, 3) the same points as [lat, lon, alt].
    Use :meth:`local` for the points in an ego frame and :class:`RouteTracker` to follow them.
    """

    xy: np.ndarray
    commands: np.ndarray
    gnss: np.ndarray
    length: float  # length of the dense route (m)

    def local(self, x: float, y: float, yaw: float) -> np.ndarray:
        return world_to_ego(self.xy, x, y, yaw)

    def command_names(self) -> list[str]:
        return [COMMAND_NAMES[int(c)] for c in self.commands]


def dense_commands(n_points: int, commands) -> np.ndarray:
    """Command in force at each of `n_points` dense waypoints from [[first_index, NAME], ...] (LANEFOLLOW before
    the first entry)."""
    out = np.full(n_points, COMMANDS["LANEFOLLOW"], dtype=int)
    for start, name in sorted(((int(i), str(c)) for i, c in commands), key=lambda e: e[0]):
        out[max(0, start):] = COMMANDS[name]
    return out


def make_route_plan(waypoints, commands, spacing: float = PLAN_SPACING_M, map_lanes=None) -> RoutePlan:
    """Downsample dense route waypoints: first and last point, one every `spacing` m, every command change.

    With `map_lanes` (the layout's `road.lanes`) every kept point is snapped to the centre of the nearest map
    lane running the same way, as a global planner on the HD map would give it: the plan follows the map's
    lanes, not the work zone's detour, so it never reveals the corridor (that is what the agent must see).
    """
    xy = np.asarray(waypoints, dtype=float)[:, :2]
    cmd = dense_commands(len(xy), commands)
    s = cumulative_length(xy)
    keep = {0, len(xy) - 1}
    keep.update(int(i) for i in np.flatnonzero(np.diff(cmd)) + 1)
    keep.update(int(i) for i in np.searchsorted(s, np.arange(spacing, s[-1], spacing)))
    idx = np.array(sorted(k for k in keep if 0 <= k < len(xy)))
    pts = xy[idx]
    if map_lanes:
        pts = snap_to_map_lanes(pts, headings(xy)[idx], map_lanes)
    return RoutePlan(xy=read_only(pts), commands=read_only(cmd[idx]), gnss=read_only(xy_to_gnss(pts)),
                     length=float(s[-1]))


def snap_to_map_lanes(points: np.ndarray, yaws: np.ndarray, lanes, max_heading_deg: float = 60.0) -> np.ndarray:
    """Move each point onto the nearest centre line of a map lane (travel / ramp / branch) whose direction is
    within `max_heading_deg` of the route's; points with no such lane nearby (< 15 m) stay where they are."""
    out = np.array(points, dtype=float)
    for k, (p, yaw) in enumerate(zip(points, yaws)):
        best, best_d = None, 15.0
        for lane in lanes:
            if lane.kind == "shoulder":
                continue
            c = np.asarray(lane.centre, dtype=float)
            dist, s_proj, _, seg = project_points(c, p[None])
            i = int(seg[0])
            lane_yaw = math.atan2(c[i + 1, 1] - c[i, 1], c[i + 1, 0] - c[i, 0])
            if abs(float(wrap_angle(lane_yaw - yaw))) > math.radians(max_heading_deg) or dist[0] >= best_d:
                continue
            cs = cumulative_length(c)
            best_d = float(dist[0])
            best = (np.interp(s_proj[0], cs, c[:, 0]), np.interp(s_proj[0], cs, c[:, 1]))
        if best is not None:
            out[k] = best
    return out


class RouteTracker:
    """Pops plan points as the ego reaches them; returns the next target and its command.

    A point is reached within `min_distance` metres (7.5 m, as TransFuser-style planners do) or once it is
    behind the ego.
    """

    def __init__(self, plan: RoutePlan, min_distance: float = 7.5):
        self.plan = plan
        self.min_distance = float(min_distance)
        self.index = 0

    def step(self, x: float, y: float, yaw: float | None = None) -> tuple[np.ndarray, int]:
        xy = self.plan.xy
        while self.index < len(xy) - 1:
            dx, dy = xy[self.index, 0] - x, xy[self.index, 1] - y
            behind = yaw is not None and dx * math.cos(yaw) + dy * math.sin(yaw) < 0
            if math.hypot(dx, dy) < self.min_distance or behind:
                self.index += 1
            else:
                break
        return xy[self.index], int(self.plan.commands[self.index])


# ------------------------------------------------------------------------------------ privileged helpers
def posted_speed_limits(layout, points) -> np.ndarray:
    """Posted speed (m/s) at each point: the work-zone speed inside the zone span, the road's elsewhere (the
    same per-point limits the runner's route timeout uses). For MAP-track agents, which hold the layout."""
    from wzbench.runner.route import speed_limits

    return speed_limits(layout, points)


def route_option(layout):
    """The layout's trajectory option for its route command: the option whose command matches the route's
    turn command (LEFT / RIGHT / STRAIGHT), else the route's own option."""
    options = {o.option_id: o for o in layout.trajectory_options}
    turns = [c for _, c in layout.route.commands if c in ("LEFT", "RIGHT", "STRAIGHT")]
    if turns:
        matching = [o for o in layout.trajectory_options if o.command == turns[-1]]
        if len(matching) == 1:
            return matching[0]
    return options[layout.route.option_id]


# -------------------------------------------------------------------------------------------- protocol
@runtime_checkable
class Agent(Protocol):
    def sensors(self) -> list: ...

    def setup(self, plan: RoutePlan, config: dict) -> None: ...

    def run_step(self, obs: Observation, timestamp: float) -> Control: ...

    def destroy(self) -> None: ...


class BaseAgent:
    """Convenience base: SENSORS track, called every tick, speedometer only, nothing to destroy."""

    track = SENSORS
    decision_hz = 20.0

    def sensors(self) -> list:
        return [SensorSpec(SPEEDOMETER, "speed")]

    def setup(self, plan: RoutePlan, config: dict) -> None:
        self.plan = plan
        self.config = dict(config)

    def run_step(self, obs: Observation, timestamp: float) -> Control:  # pragma: no cover - abstract
        raise NotImplementedError

    def destroy(self) -> None:
        pass


# -------------------------------------------------------------------------------------------- registry
# name -> ("module:Class", default config). Modules are imported only when a name is resolved.
REGISTRY: dict[str, tuple[str, dict]] = {
    "expert": ("agents.expert:ExpertAgent", {}),
    "map_follower": ("agents.map_follower:MapFollowerAgent", {}),
    "bfpp_cam": ("agents.bfpp.agent:BFPPCameraAgent", {}),
    "bfpp_camlidar": ("agents.bfpp.agent:BFPPCameraLidarAgent", {}),
    "bfpp_lidar": ("agents.bfpp.agent:BFPPCameraLidarAgent", {}),
    "bf_distinct": ("agents.bf.agent:BFDistinctAgent", {}),
    "bf_integrated": ("agents.bf.agent:BFIntegratedAgent", {}),
    "tfpp_style": ("agents.tfpp.agent:TFPPAgent", {}),
    "rules": ("agents.rules:RulesAgent", {}),
    "rules_hull": ("agents.rules:RulesAgent", {"grouping": "hull"}),
    "leaderboard": ("agents.leaderboard:LeaderboardAdapter", {}),
}


@dataclass(frozen=True)
class AgentSpec:
    """A resolved agent: picklable (workers re-import it), with its class loaded on demand."""

    name: str  # registry name or the path:Class text
    target: str  # "package.module:Class" or "/abs/path/file.py:Class"
    defaults: dict = field(default_factory=dict)

    def load_class(self):
        module_ref, _, cls_name = self.target.rpartition(":")
        if module_ref.endswith(".py"):
            return self._load_file_class(Path(module_ref), cls_name)
        else:
            try:
                module = importlib.import_module(module_ref)
            except ModuleNotFoundError as exc:
                raise InputError("--agent", self.name,
                                 f"module {module_ref} is not available ({exc.name} not found)") from None
        cls = getattr(module, cls_name, None)
        if cls is None or not callable(cls):
            raise InputError("--agent", self.name, f"{module_ref} has no class {cls_name!r}")
        return cls

    def _load_file_class(self, path: Path, cls_name: str):
        """A class from an agent file: native as is; a Leaderboard 2.0 AutonomousAgent subclass (named, or the
        file's get_entry_point()) wrapped in agents.leaderboard's adapter (docs/leaderboard.md)."""
        from wzbench.lbcompat import is_leaderboard_class, load_agent_module

        try:
            module = load_agent_module(path)
        except Exception as exc:
            raise InputError("--agent", self.name, f"importing {path} failed: {type(exc).__name__}: {exc}") from None
        if not cls_name:
            entry = getattr(module, "get_entry_point", None)
            if not callable(entry):
                raise InputError("--agent", self.name, f"{path} has no get_entry_point(); name the class as "
                                 f"{path}:ClassName")
            cls_name = str(entry())
        cls = getattr(module, cls_name, None)
        if cls is None or not callable(cls):
            raise InputError("--agent", self.name, f"{path} has no class {cls_name!r}")
        if is_leaderboard_class(cls):
            return importlib.import_module("agents.leaderboard").make_adapter(path, cls_name)
        return cls

    def config(self, overrides: dict | None = None) -> dict:
        cfg = dict(self.defaults)
        cfg.update(overrides or {})
        return cfg

    def check_config(self, config: dict) -> None:
        """Run the class's optional ``check_config(config)`` classmethod once, before any route: it checks the
        keys it takes and the files they name (weights ...) and raises InputError; any other exception it raises
        is reported as one too. A class without the hook accepts any config."""
        hook = getattr(self.load_class(), "check_config", None)
        if hook is None:
            return
        try:
            hook(dict(config))
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - a bad config is the user's input, never a traceback
            raise InputError("--agent-config", self.name, f"{type(exc).__name__}: {exc}") from None

    def weights_files(self, config: dict) -> list[Path]:
        """The weights files the agent drives with, from the class's optional ``weights_files(config)``
        classmethod (recorded with their sha256 in the run's provenance); [] without the hook."""
        hook = getattr(self.load_class(), "weights_files", None)
        return [Path(p) for p in hook(dict(config))] if hook is not None else []


def check_config_keys(config: dict, allowed, agent: str) -> None:
    """InputError for the first key of `config` not in `allowed` (for agents' ``check_config`` hooks)."""
    for key in config:
        if key not in allowed:
            names = ", ".join(sorted(allowed)) or "none"
            raise InputError("--agent-config", str(key), f"not a config key of {agent} (allowed: {names})")


def resolve_agent(name: str) -> AgentSpec:
    """Registry name or ``path/to/file.py:ClassName`` -> AgentSpec; raises InputError naming the choices.

    The class is imported here once, so a bad name fails before any route runs.
    """
    if not isinstance(name, str) or not name:
        raise InputError("--agent", repr(name), f"expected a registered name ({', '.join(REGISTRY)}) or file.py:Class")
    if name in REGISTRY:
        target, defaults = REGISTRY[name]
        spec = AgentSpec(name, target, dict(defaults))
    elif name.endswith(".py") or ":" in name and name.rpartition(":")[0].endswith(".py"):
        path_text, _, cls_name = name.rpartition(":") if not name.endswith(".py") else (name, "", "")
        path = Path(path_text).expanduser().resolve()
        if not path.is_file():
            raise InputError("--agent", name, f"file {path_text} does not exist")
        if cls_name and not cls_name.isidentifier():
            raise InputError("--agent", name, f"{cls_name!r} is not a class name")
        spec = AgentSpec(name, f"{path}:{cls_name}", {})
    else:
        raise InputError("--agent", name,
                         f"unknown agent (allowed: {', '.join(REGISTRY)}, path/to/file.py:ClassName or "
                         "path/to/file.py)")
    spec.load_class()
    return spec
