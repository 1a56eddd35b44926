"""gymnasium environment ``wzbench/WorkZone-v0`` (registered on ``import wzbench``).

One config dict in highway-env style; every default lives in :data:`DEFAULT_CONFIG`::

    env = gymnasium.make("wzbench/WorkZone-v0", config={"layout": "town10_lane_closure_merge_01",
                                                         "observation": {"type": "TopDownImage"}})

config keys
- ``layout``: a layout id (``scenarios/layouts/<id>.json``, folder overridable with ``WZBENCH_LAYOUTS``), a
  path to a layout JSON, or a ``Layout`` object; ``None`` picks the first catalogue layout, or the built-in
  synthetic closure when no catalogue is installed.
- ``weather``: ``clear_day`` | ``foggy_dusk`` | ``storm_night`` (recorded on the world for sensors).
- ``traffic``: spawn the layout's traffic.
- ``observation.type``: ``Kinematics`` (float32 rows [presence, x, y, a, b, cos, sin] in the ego frame: the
  ego [1, 0, 0, speed, steer_angle, 1, 0], two route points 10 / 20 m ahead, the nearest ``vehicles_count``
  traffic cars [.., vx, vy, ..], the nearest ``devices_count`` devices/props [.., length, width, ..]) or
  ``TopDownImage`` (uint8 H x W x 3 picture centred on the ego).
- ``action.type``: ``ContinuousAction`` ([acceleration, steer] in [-1, 1]^2: acceleration > 0 is throttle,
  < 0 brake) or ``Control`` ([throttle, steer, brake] with CARLA ranges).
- ``max_ticks`` (truncation), ``reward`` weights, ``render`` size for ``render_mode="rgb_array"``.
Reward per tick: progress * metres of route passed - collision * new contact onsets.
Terminates when the route is completed (> 99 % and within 10 m of the end) or the ego is 30 m off the route.
"""
from __future__ import annotations

import copy
import math
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from wzbench.control import Control
from wzbench.errors import InputError
from wzbench.scenarios import model as M

DEFAULT_CONFIG: dict = {
    "layout": None,
    "weather": "clear_day",
    "traffic": True,
    "observation": {"type": "Kinematics", "vehicles_count": 5, "devices_count": 10, "range": 60.0,
                    "width": 128, "height": 128, "metres_per_px": 0.5},
    "action": {"type": "ContinuousAction"},
    "max_ticks": 4000,
    "reward": {"progress": 0.1, "collision": 1.0},
    "render": {"width": 640, "height": 480, "metres_per_px": 0.25},
}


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


class WorkZoneEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, config: dict | None = None, render_mode: str | None = None):
        self.config = _merge(DEFAULT_CONFIG, config)
        self.render_mode = render_mode
        self.layout = resolve_layout(self.config["layout"])
        obs = self.config["observation"]
        self._obs_type = str(obs["type"]).lower()
        if self._obs_type == "kinematics":
            rows = 3 + int(obs["vehicles_count"]) + int(obs["devices_count"])
            self.observation_space = spaces.Box(-1e4, 1e4, shape=(rows, 7), dtype=np.float32)
        elif self._obs_type in ("topdownimage", "topdown"):
            self.observation_space = spaces.Box(0, 255, shape=(int(obs["height"]), int(obs["width"]), 3),
                                                dtype=np.uint8)
        else:
            raise InputError("env config", "observation.type",
                             f"unknown value {obs['type']!r} (allowed: Kinematics, TopDownImage)")
        self._act_type = str(self.config["action"]["type"]).lower()
        if self._act_type == "continuousaction":
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        elif self._act_type == "control":
            self.action_space = spaces.Box(np.array([0, -1, 0], np.float32), np.array([1, 1, 1], np.float32),
                                           dtype=np.float32)
        else:
            raise InputError("env config", "action.type",
                             f"unknown value {self.config['action']['type']!r} (allowed: ContinuousAction, Control)")
        self.world = None
        self._route = np.asarray(self.layout.route.waypoints, dtype=float)
        seg = np.diff(self._route, axis=0)
        self._route_s = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        yaw = np.arctan2(seg[:, 1], seg[:, 0])
        self._route_fwd = np.column_stack([np.cos(np.append(yaw, yaw[-1:])), np.sin(np.append(yaw, yaw[-1:]))])

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        from wzbench.sim import compile

        world_seed = int(self.np_random.integers(0, 2 ** 31 - 1)) if seed is None else int(seed)
        self.world = compile(self.layout, world_seed, traffic=bool(self.config["traffic"]),
                             weather=self.config["weather"])
        self._passed = 0
        return self._observe(), self._info([])

    def step(self, action):
        control = self._to_control(action)
        events = self.world.step(control)
        before = self._route_s[self._passed]
        self._advance_route()
        progress = float(self._route_s[self._passed] - before)
        onsets = sum(1 for e in events if e.onset and e.ego_speed >= 0.1)
        rw = self.config["reward"]
        reward = rw["progress"] * progress - rw["collision"] * onsets
        e = self.world.ego
        end = self._route[-1]
        rc = self._route_s[self._passed] / max(self._route_s[-1], 1e-9)
        completed = rc > 0.99 and math.hypot(e.x - end[0], e.y - end[1]) < 10.0
        ahead = self._route[self._passed:self._passed + 6]
        deviated = bool(np.min(np.hypot(ahead[:, 0] - e.x, ahead[:, 1] - e.y)) >= 30.0)
        terminated = bool(completed or deviated)
        truncated = bool(self.world.tick >= int(self.config["max_ticks"]))
        info = self._info(events)
        info.update(completed=bool(completed), deviated=deviated)
        return self._observe(), float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array" or self.world is None:
            return None
        r = self.config["render"]
        return self.world.render_topdown(int(r["width"]), int(r["height"]), float(r["metres_per_px"]))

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

    def _advance_route(self) -> None:
        e = self.world.ego
        last = len(self._route) - 1
        for k in range(self._passed + 1, min(self._passed + 4, last + 1)):
            p, f = self._route[k], self._route_fwd[k]
            if (e.x - p[0]) * f[0] + (e.y - p[1]) * f[1] > 0.0:
                self._passed = k

    def _info(self, events) -> dict:
        w = self.world
        return {"tick": w.tick, "time": w.time, "speed": w.ego.speed, "events": events,
                "route_completion": float(100.0 * self._route_s[self._passed] / max(self._route_s[-1], 1e-9))}

    def _observe(self):
        w = self.world
        obs = self.config["observation"]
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
        for row, ahead in ((1, 10.0), (2, 20.0)):
            k = int(np.searchsorted(self._route_s, self._route_s[self._passed] + ahead))
            k = min(k, len(self._route) - 1)
            lx, ly = local(*self._route[k])
            f = self._route_fwd[k]
            out[row] = (1.0, lx, ly, 0.0, 0.0, f[0] * c + f[1] * s, -f[0] * s + f[1] * c)
        cars = sorted(w.traffic, key=lambda v: (v.x - e.x) ** 2 + (v.y - e.y) ** 2)[:nv]
        for i, v in enumerate(cars):
            lx, ly = local(v.x, v.y)
            if lx * lx + ly * ly > rng * rng:
                continue
            vx, vy = v.speed * math.cos(v.yaw), v.speed * math.sin(v.yaw)
            out[3 + i] = (1.0, lx, ly, vx * c + vy * s, -vx * s + vy * c, math.cos(v.yaw - e.yaw),
                          math.sin(v.yaw - e.yaw))
        ids = w.objects_near(e.x, e.y, rng)
        if len(ids):
            idx = np.array([w._id_to_idx[int(i)] for i in ids])
            d2 = (w._xy[idx, 0] - e.x) ** 2 + (w._xy[idx, 1] - e.y) ** 2
            idx = idx[np.argsort(d2, kind="stable")][:nd]
            for j, i in enumerate(idx):
                lx, ly = local(w._xy[i, 0], w._xy[i, 1])
                out[3 + nv + j] = (1.0, lx, ly, w._len[i], w._wid[i], math.cos(w._yaw[i] - e.yaw),
                                   math.sin(w._yaw[i] - e.yaw))
        return out
