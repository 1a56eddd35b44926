"""Run an agent written for the CARLA leaderboard inside wzbench (registry name `leaderboard`).

    WZBENCH_LB_AGENT=path/to/agent.py WZBENCH_LB_CONFIG=path/to/conf wzbench run --agent leaderboard ...

(defaults: agents/examples/lb_example_agent.py, no config). The agent module's `get_entry_point()` names its
class; the adapter builds it the way leaderboard 2.0 does (`Cls(host, port, debug)` then `setup(conf)`; a
leaderboard-1.0 `__init__(path_to_conf_file)` is detected and called instead), hands it the route with
`set_global_plan(gps_plan, world_plan)` ([({"lat", "lon", "z"}, RoadOption)], [(Transform, RoadOption)], the
route plan's 50 m points and command changes), renders the sensors its `sensors()` dicts declare (cameras BGRA,
LiDAR (N, 4), IMU, GNSS, speedometer) and calls `run_step(input_data, timestamp)` every tick (20 Hz) with
`input_data = {id: (frame, data)}`. Any returned object with `throttle`, `steer`, `brake` (optional
`hand_brake`, `reverse`) becomes a wzbench Control; values are clipped to their ranges like CARLA's physics
does, NaN / missing attributes are the agent's fault.

Without a `carla` package the adapter installs small stand-ins before importing the agent: `carla`
(VehicleControl, Location, Rotation, Transform), `leaderboard.autonomous_agents.autonomous_agent`
(AutonomousAgent, Track) and `leaderboard.utils.route_manipulation` (downsample_route, a no-op here);
`agents.navigation.local_planner.RoadOption` is part of this package. docs/baselines.md lists what a real
TransFuser++ or SimLingo agent needs beyond these.
"""
from __future__ import annotations

import importlib.util
import inspect
import math
import os
import sys
import types
from enum import Enum
from pathlib import Path

import numpy as np

from agents.navigation.local_planner import RoadOption
from wzbench.agent import (CAMERA, GNSS, IMU, LIDAR, MAP, SENSORS, SPEEDOMETER, SensorError, SensorSpec)
from wzbench.control import Control

EXAMPLE = Path(__file__).resolve().parent / "examples" / "lb_example_agent.py"
SUPPORTED = (CAMERA, LIDAR, IMU, GNSS, SPEEDOMETER)


# ----------------------------------------------------------------------------------------------- shims
class VehicleControl:
    def __init__(self, throttle=0.0, steer=0.0, brake=0.0, hand_brake=False, reverse=False, manual_gear_shift=False,
                 gear=0):
        self.throttle, self.steer, self.brake = throttle, steer, brake
        self.hand_brake, self.reverse, self.manual_gear_shift, self.gear = hand_brake, reverse, manual_gear_shift, gear

    def __repr__(self):
        return f"VehicleControl(throttle={self.throttle}, steer={self.steer}, brake={self.brake})"


class Location:
    def __init__(self, x=0.0, y=0.0, z=0.0):
        self.x, self.y, self.z = float(x), float(y), float(z)

    def distance(self, other) -> float:
        return math.dist((self.x, self.y, self.z), (other.x, other.y, other.z))


class Rotation:
    def __init__(self, pitch=0.0, yaw=0.0, roll=0.0):
        self.pitch, self.yaw, self.roll = float(pitch), float(yaw), float(roll)


class Transform:
    def __init__(self, location=None, rotation=None):
        self.location = location or Location()
        self.rotation = rotation or Rotation()


class Track(Enum):
    SENSORS = "SENSORS"
    MAP = "MAP"
    SENSORS_QUALIFIER = "SENSORS_QUALIFIER"
    MAP_QUALIFIER = "MAP_QUALIFIER"


class AutonomousAgent:
    """Stand-in for leaderboard.autonomous_agents.autonomous_agent.AutonomousAgent (2.0 signature)."""

    def __init__(self, carla_host="localhost", carla_port=2000, debug=False):
        self.track = Track.SENSORS
        self._global_plan = None
        self._global_plan_world_coord = None
        self.sensor_interface = None
        self.wallclock_t0 = None

    def setup(self, path_to_conf_file):
        pass

    def sensors(self):
        return []

    def run_step(self, input_data, timestamp):
        return VehicleControl()

    def destroy(self):
        pass

    def set_global_plan(self, global_plan_gps, global_plan_world_coord):
        self._global_plan = global_plan_gps
        self._global_plan_world_coord = global_plan_world_coord


def install_shims(force: bool = False) -> bool:
    """Register the stand-in modules unless a real `carla` is importable; True when installed."""
    if not force and "carla" not in sys.modules and importlib.util.find_spec("carla") is not None:
        return False
    if "carla" not in sys.modules or force:
        carla = types.ModuleType("carla")
        carla.VehicleControl, carla.Location, carla.Rotation, carla.Transform = (VehicleControl, Location, Rotation,
                                                                                  Transform)
        carla.__wzbench_shim__ = True
        sys.modules["carla"] = carla
    lb = sys.modules.setdefault("leaderboard", types.ModuleType("leaderboard"))
    lb.__path__ = getattr(lb, "__path__", [])
    aa_pkg = sys.modules.setdefault("leaderboard.autonomous_agents", types.ModuleType("leaderboard.autonomous_agents"))
    aa_pkg.__path__ = getattr(aa_pkg, "__path__", [])
    aa = types.ModuleType("leaderboard.autonomous_agents.autonomous_agent")
    aa.AutonomousAgent, aa.Track = AutonomousAgent, Track
    sys.modules.setdefault("leaderboard.autonomous_agents.autonomous_agent", aa)
    utils = sys.modules.setdefault("leaderboard.utils", types.ModuleType("leaderboard.utils"))
    utils.__path__ = getattr(utils, "__path__", [])
    rm = types.ModuleType("leaderboard.utils.route_manipulation")
    rm.downsample_route = lambda route, sample_factor=1: list(range(len(route)))
    sys.modules.setdefault("leaderboard.utils.route_manipulation", rm)
    lb.autonomous_agents, aa_pkg.autonomous_agent, lb.utils, utils.route_manipulation = aa_pkg, aa, utils, rm
    return True


# --------------------------------------------------------------------------------------------- loading
def load_leaderboard_agent(path: str | Path, conf: str = ""):
    """Import a leaderboard agent file, build its class (get_entry_point) and set it up with `conf`."""
    install_shims()
    path = Path(path).expanduser().resolve()
    name = f"wzbench_lb_{abs(hash(str(path)))}"
    module = sys.modules.get(name)
    if module is None:
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot load {path} as a Python module")
        module = importlib.util.module_from_spec(spec)
        sys.path.insert(0, str(path.parent))  # leaderboard agents import their siblings
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except Exception:
            del sys.modules[name]
            raise
    if not hasattr(module, "get_entry_point"):
        raise AttributeError(f"{path} has no get_entry_point()")
    cls = getattr(module, module.get_entry_point())
    params = list(inspect.signature(cls.__init__).parameters)[1:]
    if params and params[0] == "path_to_conf_file":  # leaderboard 1.0: __init__ calls setup itself
        return cls(conf)
    try:
        agent = cls("localhost", 2000, False)
    except TypeError:
        agent = cls()
    agent.setup(conf)
    return agent


def _track_name(track) -> str:
    name = getattr(track, "value", track)
    name = str(name or "SENSORS").upper()
    return MAP if name.startswith("MAP") else SENSORS


def translate_sensors(lb_sensors) -> list[SensorSpec]:
    """Leaderboard sensor dicts -> SensorSpecs (unsupported types raise SensorError naming them)."""
    out = []
    for raw in lb_sensors:
        if not isinstance(raw, dict):
            raise SensorError(f"leaderboard sensors must be dicts, got {type(raw).__name__}")
        if raw.get("type") not in SUPPORTED:
            raise SensorError(f"sensor {raw.get('id')!r}: type {raw.get('type')!r} is not rendered by wzbench "
                              f"(supported: {', '.join(SUPPORTED)})")
        d = dict(raw)
        for k in ("x", "y", "z", "roll", "pitch", "yaw"):
            d[k] = float(d.get(k, 0.0))
        if d["type"] == CAMERA:
            d["width"], d["height"] = int(d.get("width", 800)), int(d.get("height", 600))
            d["fov"] = float(d.get("fov", 90.0))
        out.append(SensorSpec.from_any(d))
    return out


def global_plans(plan) -> tuple[list, list]:
    """wzbench RoutePlan -> leaderboard (gps plan, world plan) with RoadOption commands."""
    xy = np.asarray(plan.xy, dtype=float)
    heads = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0])) if len(xy) > 1 else np.zeros(len(xy))
    gps, world = [], []
    for (x, y), (lat, lon, alt), yaw, cmd in zip(xy, plan.gnss, heads, plan.commands):
        opt = RoadOption(int(cmd))
        gps.append(({"lat": float(lat), "lon": float(lon), "z": float(alt)}, opt))
        world.append((Transform(Location(x, y, 0.0), Rotation(yaw=math.degrees(float(yaw)))), opt))
    return gps, world


def to_control(ctrl) -> Control:
    """Any object with throttle / steer / brake (+ hand_brake, reverse) -> Control, clipped like CARLA."""
    missing = [k for k in ("throttle", "steer", "brake") if not hasattr(ctrl, k)]
    if missing:
        raise TypeError(f"run_step returned {type(ctrl).__name__} without {', '.join(missing)}")
    t, s, b = (float(getattr(ctrl, k)) for k in ("throttle", "steer", "brake"))
    if not all(math.isfinite(v) for v in (t, s, b)):
        raise ValueError(f"run_step returned a non-finite control ({t}, {s}, {b})")
    return Control(throttle=min(1.0, max(0.0, t)), steer=min(1.0, max(-1.0, s)), brake=min(1.0, max(0.0, b)),
                   hand_brake=bool(getattr(ctrl, "hand_brake", False)), reverse=bool(getattr(ctrl, "reverse", False)))


class LeaderboardAdapter:
    """wzbench agent wrapping a leaderboard agent (see the module docstring)."""

    decision_hz = 20.0

    def __init__(self, agent_path: str | None = None, conf: str | None = None, **_):
        self.agent_path = agent_path or os.environ.get("WZBENCH_LB_AGENT") or str(EXAMPLE)
        self.conf = conf if conf is not None else os.environ.get("WZBENCH_LB_CONFIG", "")
        self.agent = load_leaderboard_agent(self.agent_path, self.conf)
        self.track = _track_name(getattr(self.agent, "track", "SENSORS"))

    def sensors(self) -> list[SensorSpec]:
        return translate_sensors(self.agent.sensors())

    def setup(self, plan, config=None) -> None:
        gps, world = global_plans(plan)
        self.agent.set_global_plan(gps, world)

    def run_step(self, obs, timestamp: float) -> Control:
        input_data = {k: obs[k] for k in obs}
        return to_control(self.agent.run_step(input_data, timestamp))

    def destroy(self) -> None:
        if getattr(self, "agent", None) is not None:
            self.agent.destroy()
            self.agent = None


def make_adapter(agent_path: str, conf: str = "") -> type:
    """A LeaderboardAdapter subclass bound to one agent file (for `wzbench run --agent file.py:Class`):

        # my_tfpp.py
        from agents.leaderboard import make_adapter
        TFPP = make_adapter("/path/to/team_code/sensor_agent.py", "/path/to/model_dir")
    """
    return type("BoundLeaderboardAdapter", (LeaderboardAdapter,),
                {"__init__": lambda self, **kw: LeaderboardAdapter.__init__(self, agent_path, conf)})
