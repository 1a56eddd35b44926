"""Run an agent written for the CARLA Leaderboard 2.0 / Bench2Drive inside wzbench, unchanged (docs/leaderboard.md).

    wzbench run --agent path/to/agent.py ...            # the class its get_entry_point() names
    wzbench run --agent path/to/agent.py:MyAgent ...    # a named AutonomousAgent subclass
    wzbench run --agent-config '{"path_to_conf_file": "path/to/conf"}' ...   # its setup(path_to_conf_file)

(the agent's path_to_conf_file, default ""; $WZBENCH_LB_CONFIG is a documented override, printed when used)

(registry name `leaderboard`: agents/examples/lb_example_agent.py). The agent's imports resolve to wzbench's
stand-ins at the real paths (wzbench.lbcompat: ``leaderboard.autoagents.autonomous_agent``,
``leaderboard.utils.route_manipulation``, ``srunner.scenariomanager.carla_data_provider``; ``agents.navigation``
is this package's); ``carla`` is the real package when installed (``pip install 'wzbench[carla]'``: real
VehicleControl, Transform, ..., a real ``carla.Map``), else a stand-in with the value types only.

The adapter builds the agent as Leaderboard 2.0 does (``Cls(host, port, debug)`` then ``setup(conf)``; a 1.0
``__init__(path_to_conf_file)`` is detected), hands wzbench its ``sensors()`` dicts unchanged (validated by
wzbench.api.sensors.validate_sensors with the leaderboard's rules, as for native agents), gives it the route with
``set_global_plan(gps_plan, world_plan)`` and calls ``run_step(input_data, timestamp)`` with ``{id: (frame,
data)}`` at 20 Hz. On the MAP track it also asks for the privileged ground truth (id ``wzbench_world``, never
shown to the agent), which feeds ``CarlaDataProvider``. The returned control (anything with throttle, steer,
brake) is clipped like CARLA's physics; NaN or missing attributes are the agent's fault.
"""
from __future__ import annotations

import inspect
import math
from pathlib import Path

import numpy as np

from agents.navigation.local_planner import RoadOption
from wzbench.api.sensors import GROUND_TRUTH, MAP, SENSORS, SensorSpec
from wzbench.control import Control
from wzbench.errors import InputError
from wzbench.lbcompat import install, load_agent_module
from wzbench.lbcompat.world import WORLD

EXAMPLE = Path(__file__).resolve().parent / "examples" / "lb_example_agent.py"
WORLD_SENSOR = "wzbench_world"  # the hidden ground-truth sensor behind CarlaDataProvider (MAP track)


def install_shims(force: bool = False) -> bool:
    """Make the leaderboard / srunner / carla imports resolve; True when `carla` is the stand-in."""
    return install(force_shim=force)


def entry_class(module, path: str | Path, class_name: str | None = None):
    """The agent class of a leaderboard agent module: `class_name`, else what get_entry_point() names."""
    if not class_name:
        if not callable(getattr(module, "get_entry_point", None)):
            raise AttributeError(f"{path} has no get_entry_point() (name the class: {path}:ClassName)")
        class_name = module.get_entry_point()
    cls = getattr(module, str(class_name), None)
    if cls is None:
        raise AttributeError(f"{path} has no class {class_name!r}")
    return cls


def build_agent(cls, conf: str = ""):
    """Construct and set up a leaderboard agent class the way Leaderboard 2.0 (or 1.0) does."""
    params = list(inspect.signature(cls.__init__).parameters)[1:]
    if params and params[0] == "path_to_conf_file":  # leaderboard 1.0: __init__ calls setup itself
        return cls(conf)
    agent = cls("localhost", 2000, False)
    agent.setup(conf)
    return agent


def load_leaderboard_agent(path: str | Path, conf: str = "", class_name: str | None = None):
    """Import a leaderboard agent file, build its class and set it up with `conf`."""
    return build_agent(entry_class(load_agent_module(path), path, class_name), conf)


def track_name(track) -> str:
    name = str(getattr(track, "value", track) or SENSORS).upper()
    return MAP if name.startswith("MAP") else SENSORS


def translate_sensors(lb_sensors) -> list:
    """The agent's sensor dicts, each copied (wzbench.api.sensors.validate_sensors applies the leaderboard rules)."""
    return [dict(s) if isinstance(s, dict) else s for s in (lb_sensors or [])]


def global_plans(plan) -> tuple[list, list]:
    """wzbench RoutePlan -> leaderboard (gps plan, world plan) with RoadOption commands (carla.Transform)."""
    import carla

    xy = np.asarray(plan.xy, dtype=float)
    heads = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0])) if len(xy) > 1 else np.zeros(len(xy))
    gps, world = [], []
    for (x, y), (lat, lon, alt), yaw, cmd in zip(xy, plan.gnss, heads, plan.commands):
        opt = RoadOption(int(cmd))
        gps.append(({"lat": float(lat), "lon": float(lon), "z": float(alt)}, opt))
        world.append((carla.Transform(carla.Location(x=float(x), y=float(y), z=0.0),
                                      carla.Rotation(pitch=0.0, yaw=math.degrees(float(yaw)), roll=0.0)), opt))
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
    """wzbench agent wrapping one leaderboard agent class (see the module docstring)."""

    decision_hz = 20.0
    agent_path: str = str(EXAMPLE)
    agent_class: str | None = None
    CONFIG_ENV = {"path_to_conf_file": "WZBENCH_LB_CONFIG"}

    @classmethod
    def from_config(cls, config: dict) -> "LeaderboardAdapter":
        return cls(str(config.get("path_to_conf_file", "")))

    @classmethod
    def check_config(cls, config: dict) -> None:
        """Before any route: the agent file exists and its class is a leaderboard agent (a missing file is the
        user's input, not a route's `Agent couldn't be set up`)."""
        path = Path(cls.agent_path).expanduser()
        if not path.is_file():
            raise InputError(str(path), "--agent", "no such leaderboard agent file")

    def __init__(self, conf: str = ""):
        self.conf = conf
        self.agent = load_leaderboard_agent(self.agent_path, self.conf, self.agent_class)
        self.track = track_name(getattr(self.agent, "track", SENSORS))

    def sensors(self) -> list:
        specs = translate_sensors(self.agent.sensors())
        if self.track == MAP:
            specs.append(SensorSpec(GROUND_TRUTH, WORLD_SENSOR))
        return specs

    def setup(self, plan, config=None) -> None:
        WORLD.begin_route(self.track)
        gps, world = global_plans(plan)
        self.agent.set_global_plan(gps, world)

    def run_step(self, obs, timestamp: float) -> Control:
        input_data = {k: obs[k] for k in obs if k != WORLD_SENSOR}
        if WORLD_SENSOR in obs:
            frame, gt = obs[WORLD_SENSOR]
            WORLD.update(gt, frame, timestamp)
        return to_control(self.agent.run_step(input_data, timestamp))

    def destroy(self) -> None:
        if getattr(self, "agent", None) is not None:
            self.agent.destroy()
            self.agent = None


def make_adapter(agent_path: str | Path, class_name: str | None = None) -> type:
    """A LeaderboardAdapter subclass bound to one agent file (and class; default: its get_entry_point())."""
    path = str(Path(agent_path).expanduser().resolve())
    return type(f"Leaderboard_{class_name or 'entry_point'}", (LeaderboardAdapter,),
                {"agent_path": path, "agent_class": class_name})

