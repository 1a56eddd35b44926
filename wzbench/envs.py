"""gymnasium environment ``wzbench/WorkZone-v0`` (registered on ``import wzbench``).

One config dict in highway-env style; every default lives in :data:`DEFAULT_CONFIG`::

    env = gymnasium.make("wzbench/WorkZone-v0", config={"layout": "town10_lane_closure_merge_01",
                                                         "observation": {"type": "TopDownImage"}})

config keys
- ``layout``: a layout id (``scenarios/layouts/<id>.json``, folder overridable with ``WZBENCH_LAYOUTS``), a
  path to a layout JSON, or a ``Layout`` object; ``None`` picks the first catalogue layout, or the built-in
  synthetic closure when no catalogue is installed.
- ``weather``: ``clear_day`` | ``foggy_dusk`` | ``storm_night`` (the sim's and the sensors' weather).
- ``traffic``: spawn the layout's traffic.
- ``observation.type``: ``Kinematics`` (float32 rows [presence, x, y, a, b, cos, sin] in the ego frame: the
  ego [1, 0, 0, speed, steer_angle, 1, 0], two route points 10 / 20 m ahead, the nearest ``vehicles_count``
  traffic cars [.., vx, vy, ..], the nearest ``devices_count`` devices/props [.., length, width, ..]),
  ``TopDownImage`` (uint8 H x W x 3 picture centred on the ego) or ``Sensors``: the benchmark's sensor rig
  (``sensors``: a list of sensor specs as an agent's sensors() returns them, default :data:`DEFAULT_RIG`) as a
  Dict space: camera uint8 (H, W, 4) BGRA, LiDAR float32 (points_per_sweep, 4) zero-padded, GNSS (3,), IMU (7,),
  speedometer (1,).
- ``action.type``: ``ContinuousAction`` ([acceleration, steer] in [-1, 1]^2: acceleration > 0 is throttle,
  < 0 brake) or ``Control`` ([throttle, steer, brake] with CARLA ranges).
- ``max_ticks`` (the benchmark's tick cap: truncation), ``reward`` weights, ``render`` size for
  ``render_mode="rgb_array"``.
Reward per tick: progress * metres of route passed - collision * new contact onsets.

Termination and ``info`` come from the benchmark's own criteria (wzbench.runner.episode.Episode, protocol
wzbench-v2): terminated when the route is completed or fails (deviation, blocked, route timeout), truncated at
the tick cap; ``info["failure"]`` is the status reason the benchmark would record, ``info["route_completion"]``
its RC. The same seed, layout, weather and controls give the env and ``wzbench run`` the same drive.
"""
from __future__ import annotations

import copy
import math
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from wzbench.api.sensors import CAMERA, GNSS, IMU, LIDAR, SENSORS, SPEEDOMETER, SensorError, validate_sensors
from wzbench.control import Control
from wzbench.errors import InputError
from wzbench.runner.status import Failure
from wzbench.scenarios import model as M

DEFAULT_CONFIG: dict = {
    "layout": None,
    "weather": "clear_day",
    "traffic": True,
    "observation": {"type": "Kinematics", "vehicles_count": 5, "devices_count": 10, "range": 60.0,
                    "width": 128, "height": 128, "metres_per_px": 0.5, "sensors": None},
    "action": {"type": "ContinuousAction"},
    "max_ticks": 4000,
    "reward": {"progress": 0.1, "collision": 1.0},
    "render": {"width": 640, "height": 480, "metres_per_px": 0.25},
}


# the benchmark's sensor agents' rig (BF++ / TF++: agents/bfpp/agent.py), at the tiny models' resolution
DEFAULT_RIG = (
    {"type": CAMERA, "id": "rgb_front", "x": 1.6, "z": 1.7, "pitch": -15.0, "width": 192, "height": 108, "fov": 90.0},
    {"type": LIDAR, "id": "lidar", "x": 1.6, "z": 1.7, "preset": "perception"},
    {"type": GNSS, "id": "gnss"},
    {"type": IMU, "id": "imu"},
    {"type": SPEEDOMETER, "id": "speed"},
)
OBSERVATION_TYPES = ("Kinematics", "TopDownImage", "Sensors")


def layouts_dir() -> Path:
    env = os.environ.get("WZBENCH_LAYOUTS")
    return Path(env) if env else Path(__file__).resolve().parents[1] / "scenarios" / "layouts"


def resolve_layout(spec) -> M.Layout:
    """Layout object, id, or path -> Layout (InputError naming the config field otherwise)."""
    from wzbench.scenarios.layout_io import layout_path, load_layout
    from wzbench.sim.synthetic import closure_layout

    if isinstance(spec, M.Layout):
        return spec
    if spec is None:
        files = sorted(layouts_dir().glob("*.json"))
        return load_layout(files[0]) if files else closure_layout()
    if isinstance(spec, (str, os.PathLike)):
        p = Path(spec)
        if p.suffix == ".json" or p.exists():
            return load_layout(p)
        if str(spec) == "synthetic_closure":
            return closure_layout()
        cand = layout_path(str(spec), layouts_dir(), "env config", "layout")
        if cand.exists():
            return load_layout(cand)
        known = sorted(f.stem for f in layouts_dir().glob("*.json"))
        raise InputError("env config", "layout", f"unknown layout id {spec!r} (allowed: {', '.join(known[:5])}"
                                                 f"{', ...' if len(known) > 5 else ''} or a .json path)")
    raise InputError("env config", "layout", f"expected a layout id, path or Layout, got {type(spec).__name__}")


def _merge(base: dict, over: dict | None) -> dict:
    out = copy.deepcopy(base)
    for k, v in (over or {}).items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


class SensorRig:
    """The Sensors observation: the benchmark's Observer (wzbench.runner.observe) on the env's world, as arrays of a
    fixed Dict space (LiDAR zero-padded to its points per sweep)."""

    def __init__(self, raw_specs, weather: str):
        try:
            self.specs = validate_sensors(list(raw_specs), SENSORS)
        except SensorError as exc:
            raise InputError("env config", "observation.sensors", str(exc)) from None
        self.weather = weather
        self.observer = None
        boxes = {}
        for spec in self.specs:
            if spec.type == CAMERA:
                boxes[spec.id] = spaces.Box(0, 255, shape=(spec.height, spec.width, 4), dtype=np.uint8)
            elif spec.type == LIDAR:
                from wzbench.sensors.lidar import LidarConfig

                n = LidarConfig.from_params(dict(spec.params)).points_per_sweep
                boxes[spec.id] = spaces.Box(-1e4, 1e4, shape=(n, 4), dtype=np.float32)
            elif spec.type in (GNSS, IMU, SPEEDOMETER):
                size = {GNSS: 3, IMU: 7, SPEEDOMETER: 1}[spec.type]
                boxes[spec.id] = spaces.Box(-1e6, 1e6, shape=(size,), dtype=np.float64)
            else:
                raise InputError("env config", "observation.sensors",
                                 f"sensor {spec.id!r}: type {spec.type} is not offered by the env "
                                 f"(allowed: {', '.join((CAMERA, LIDAR, GNSS, IMU, SPEEDOMETER))})")
        self.space = spaces.Dict(boxes)

    def attach(self, world, layout, seed: int) -> None:
        from wzbench.runner.observe import Observer

        self.close()
        self.observer = Observer(self.specs, world, layout, self.weather, seed)

    def observe(self, tick: int, timestamp: float) -> dict:
        obs = self.observer.observe(tick, timestamp)
        out = {}
        for spec in self.specs:
            _, data = obs[spec.id]
            box = self.space[spec.id]
            if spec.type == SPEEDOMETER:
                value = np.array([data["speed"]], dtype=box.dtype)
            elif spec.type == LIDAR:
                pts = np.asarray(data, dtype=np.float32)[: box.shape[0]]
                value = np.zeros(box.shape, dtype=np.float32)
                value[: len(pts)] = pts
            else:
                value = np.array(data, dtype=box.dtype)
            out[spec.id] = value
        return out

    def close(self) -> None:
        if self.observer is not None:
            self.observer.close()
            self.observer = None


class WorkZoneEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, config: dict | None = None, render_mode: str | None = None):
        self.config = _merge(DEFAULT_CONFIG, config)
        self.render_mode = render_mode
        self.layout = resolve_layout(self.config["layout"])
        obs = self.config["observation"]
        self._obs_type = str(obs["type"]).lower()
        self.rig: SensorRig | None = None
        if self._obs_type == "kinematics":
            rows = 3 + int(obs["vehicles_count"]) + int(obs["devices_count"])
            self.observation_space = spaces.Box(-1e4, 1e4, shape=(rows, 7), dtype=np.float32)
        elif self._obs_type in ("topdownimage", "topdown"):
            self.observation_space = spaces.Box(0, 255, shape=(int(obs["height"]), int(obs["width"]), 3),
                                                dtype=np.uint8)
        elif self._obs_type == "sensors":
            self.rig = SensorRig(obs.get("sensors") or DEFAULT_RIG, str(self.config["weather"]))
            self.observation_space = self.rig.space
        else:
            raise InputError("env config", "observation.type",
                             f"unknown value {obs['type']!r} (allowed: {', '.join(OBSERVATION_TYPES)})")
        self._act_type = str(self.config["action"]["type"]).lower()
        if self._act_type == "continuousaction":
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        elif self._act_type == "control":
            self.action_space = spaces.Box(np.array([0, -1, 0], np.float32), np.array([1, 1, 1], np.float32),
                                           dtype=np.float32)
        else:
            raise InputError("env config", "action.type",
                             f"unknown value {self.config['action']['type']!r} (allowed: ContinuousAction, Control)")
        self.episode = None

    @property
    def world(self):
        return self.episode.world if self.episode is not None else None

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        from wzbench.runner.episode import Episode

        world_seed = int(self.np_random.integers(0, 2 ** 31 - 1)) if seed is None else int(seed)
        self.episode = Episode(self.layout, world_seed, str(self.config["weather"]),
                               tick_cap=int(self.config["max_ticks"]), traffic=bool(self.config["traffic"]))
        w = self.episode.world
        self._objects = {int(i): (table, k) for table in (w.devices, w.props) for k, i in enumerate(table.ids)}
        if self.rig is not None:
            self.rig.attach(w, self.layout, world_seed)
        return self._observe(), self._info([])

    def step(self, action):
        control = self._to_control(action)
        ep = self.episode
        before = ep.evaluator.completion.passed_length
        events = ep.step(control)
        progress = float(ep.evaluator.completion.passed_length - before)
        onsets = sum(1 for e in events if e.onset and e.ego_speed >= 0.1)
        rw = self.config["reward"]
        reward = rw["progress"] * progress - rw["collision"] * onsets
        truncated = bool(ep.done and ep.failure is Failure.TICK_RUNTIME)
        terminated = bool(ep.done and not truncated)
        return self._observe(), float(reward), terminated, truncated, self._info(events)

    def render(self):
        if self.render_mode != "rgb_array" or self.world is None:
            return None
        r = self.config["render"]
        return self.world.render_topdown(int(r["width"]), int(r["height"]), float(r["metres_per_px"]))

    def close(self):
        if self.rig is not None:
            self.rig.close()

    # ------------------------------------------------------------------ helpers
    def _to_control(self, action) -> Control:
        """Action -> Control; finite values are clipped to range, NaN / inf pass through so that
        Control.validated (inside World.step) rejects them as an agent fault."""
        a = np.asarray(action, dtype=float).reshape(-1)

        def clip(v: float, lo: float, hi: float) -> float:
            return min(hi, max(lo, v)) if math.isfinite(v) else v

        if self._act_type == "continuousaction":
            acc, steer = float(a[0]), float(a[1])
            if not math.isfinite(acc):
                return Control(throttle=acc, steer=clip(steer, -1.0, 1.0))
            acc = clip(acc, -1.0, 1.0)
            return Control(throttle=max(acc, 0.0), steer=clip(steer, -1.0, 1.0), brake=max(-acc, 0.0))
        return Control(throttle=clip(float(a[0]), 0.0, 1.0), steer=clip(float(a[1]), -1.0, 1.0),
                       brake=clip(float(a[2]), 0.0, 1.0))

    def _info(self, events) -> dict:
        """The tick, the ego's speed, this tick's contacts and the benchmark's criteria: RC, failure, infractions."""
        ep = self.episode
        w = ep.world
        failure = ep.failure
        return {"tick": w.tick, "time": w.time, "speed": w.ego.speed, "events": events,
                "route_completion": float(ep.evaluator.completion.percentage), "completed": ep.completed,
                "failure": failure.value if failure is not None else None,
                "deviated": failure is Failure.DEVIATED,
                "infractions": {k: len(v) for k, v in ep.evaluator.infractions().items() if v}}

    def _observe(self):
        w = self.world
        obs = self.config["observation"]
        if self.rig is not None:
            return self.rig.observe(w.tick, w.time)
        if self._obs_type != "kinematics":
            return w.render_topdown(int(obs["width"]), int(obs["height"]), float(obs["metres_per_px"]))
        e = w.ego
        c, s = math.cos(e.yaw), math.sin(e.yaw)

        def local(x, y):
            dx, dy = x - e.x, y - e.y
            return dx * c + dy * s, -dx * s + dy * c

        nv, nd, rng = int(obs["vehicles_count"]), int(obs["devices_count"]), float(obs["range"])
        out = np.zeros(self.observation_space.shape, dtype=np.float32)
        out[0] = (1.0, 0.0, 0.0, e.speed, e.steer_angle, 1.0, 0.0)
        route = self.episode.route
        passed = self.episode.evaluator.completion.index
        for row, ahead in ((1, 10.0), (2, 20.0)):
            k = min(int(np.searchsorted(route.s, route.s[passed] + ahead)), len(route.xy) - 1)
            lx, ly = local(*route.xy[k])
            fx, fy = route.fx[k], route.fy[k]
            out[row] = (1.0, lx, ly, 0.0, 0.0, fx * c + fy * s, -fx * s + fy * c)
        cars = sorted(w.traffic, key=lambda v: (v.x - e.x) ** 2 + (v.y - e.y) ** 2)[:nv]
        for i, v in enumerate(cars):
            lx, ly = local(v.x, v.y)
            if lx * lx + ly * ly > rng * rng:
                continue
            vx, vy = v.speed * math.cos(v.yaw), v.speed * math.sin(v.yaw)
            out[3 + i] = (1.0, lx, ly, vx * c + vy * s, -vx * s + vy * c, math.cos(v.yaw - e.yaw),
                          math.sin(v.yaw - e.yaw))
        near = [self._objects[int(i)] for i in w.objects_near(e.x, e.y, rng)]
        near.sort(key=lambda tk: (tk[0].xy[tk[1], 0] - e.x) ** 2 + (tk[0].xy[tk[1], 1] - e.y) ** 2)
        for j, (table, k) in enumerate(near[:nd]):
            lx, ly = local(table.xy[k, 0], table.xy[k, 1])
            yaw = float(table.yaw[k])
            out[3 + nv + j] = (1.0, lx, ly, table.length[k], table.width[k], math.cos(yaw - e.yaw),
                               math.sin(yaw - e.yaw))
        return out
