"""The live state behind the stand-in ``CarlaDataProvider``: a CARLA-like world of read-only actor views.

The leaderboard adapter calls :func:`begin_route` once per route (the agent's track) and :func:`update`
every decision with the privileged ground-truth snapshot it requested for a MAP-track agent. Actor views
answer ``get_transform`` / ``get_location`` / ``get_velocity`` / ``get_acceleration`` /
``get_angular_velocity`` (deg/s, as CARLA) in CARLA's frame, which is wzbench's world frame (x forward along
yaw 0, y to the right, yaw in degrees). The map is a real ``carla.Map`` of the layout's OpenDRIVE.

World state is privileged: on the SENSORS track every call raises :class:`PrivilegedAccess` naming the rule.
"""
from __future__ import annotations

import fnmatch
import math
from types import SimpleNamespace

from wzbench.clock import DT
from wzbench.scenarios.model import DEVICE_BLUEPRINTS

HERO_BLUEPRINT = "vehicle.lincoln.mkz_2020"
TRAFFIC_BLUEPRINT = "vehicle.tesla.model3"


class PrivilegedAccess(RuntimeError):
    """World state asked for by an agent whose track does not allow it."""


class ActorList(list):
    def filter(self, pattern: str) -> "ActorList":
        return ActorList(a for a in self if fnmatch.fnmatch(a.type_id, pattern))

    def find(self, actor_id: int):
        return next((a for a in self if a.id == actor_id), None)


class ActorView:
    """One actor at the current tick (read-only)."""

    def __init__(self, actor_id: int, type_id: str, role: str, length: float, width: float, height: float):
        self.id, self.type_id = int(actor_id), type_id
        self.attributes = {"role_name": role}
        self.is_alive = True
        self._size = (length, width, height)
        self._pose = (0.0, 0.0, 0.0)  # x, y, yaw (rad)
        self._vel = (0.0, 0.0)
        self._acc = (0.0, 0.0)
        self._yaw_rate = 0.0

    def _set(self, x, y, yaw, speed, prev=None) -> None:
        vx, vy = speed * math.cos(yaw), speed * math.sin(yaw)
        if prev is not None:
            (px, py, pyaw), (pvx, pvy) = prev
            self._acc = ((vx - pvx) / DT, (vy - pvy) / DT)
            self._yaw_rate = math.remainder(yaw - pyaw, 2 * math.pi) / DT
        self._pose, self._vel = (float(x), float(y), float(yaw)), (vx, vy)

    def get_world(self):
        return WORLD

    def get_transform(self):
        import carla

        x, y, yaw = self._pose
        return carla.Transform(carla.Location(x=x, y=y, z=0.0), carla.Rotation(yaw=math.degrees(yaw)))

    def get_location(self):
        return self.get_transform().location

    def get_velocity(self):
        import carla

        return carla.Vector3D(x=self._vel[0], y=self._vel[1], z=0.0)

    def get_acceleration(self):
        import carla

        return carla.Vector3D(x=self._acc[0], y=self._acc[1], z=0.0)

    def get_angular_velocity(self):
        import carla

        return carla.Vector3D(x=0.0, y=0.0, z=math.degrees(self._yaw_rate))

    @property
    def bounding_box(self):
        import carla

        length, width, height = self._size
        return carla.BoundingBox(carla.Location(x=0.0, y=0.0, z=height / 2),
                                 carla.Vector3D(x=length / 2, y=width / 2, z=height / 2))

    def __repr__(self):
        return f"ActorView(id={self.id}, type_id={self.type_id!r})"


class WorldView:
    """What ``CarlaDataProvider.get_world()`` returns."""

    def __init__(self):
        self.track = None
        self.layout = None
        self.frame, self.time = 0, 0.0
        self.actors: dict[tuple, ActorView] = {}
        self._prev: dict[tuple, tuple] = {}
        self._map = None

    def require(self, what: str) -> None:
        if self.track != "MAP":
            raise PrivilegedAccess(f"{what} is privileged world state in wzbench: only MAP-track agents may use "
                                   f"it (set self.track = Track.MAP in setup()); this agent's track is "
                                   f"{self.track or 'unknown (no route running)'}")
        if self.layout is None:
            raise PrivilegedAccess(f"{what}: no world yet (it is there from the first run_step on)")

    def get_map(self):
        self.require("CarlaDataProvider.get_map()")
        if self._map is None:
            from wzbench.scenarios.opendrive import carla_map

            self._map = carla_map(self.layout)
        return self._map

    def get_actors(self, actor_ids=None) -> ActorList:
        self.require("world.get_actors()")
        out = ActorList(self.actors.values())
        return out if actor_ids is None else ActorList(a for a in out if a.id in set(actor_ids))

    def get_actor(self, actor_id: int):
        return self.get_actors().find(actor_id)

    def get_settings(self):
        return SimpleNamespace(synchronous_mode=True, fixed_delta_seconds=DT, no_rendering_mode=False)

    def get_snapshot(self):
        return SimpleNamespace(frame=self.frame, timestamp=SimpleNamespace(elapsed_seconds=self.time,
                                                                           delta_seconds=DT, frame=self.frame))

    def hero(self) -> ActorView:
        self.require("the hero actor")
        return self.actors[("hero", 0)]

    # ------------------------------------------------------------------------------------ adapter side
    def begin_route(self, track: str) -> None:
        self.track, self.layout, self._map = track, None, None
        self.actors, self._prev = {}, {}
        self.frame, self.time = 0, 0.0

    def update(self, gt, frame: int, timestamp: float) -> None:
        """Refresh the actor views from a ground-truth snapshot (wzbench.privileged.GroundTruth)."""
        if self.layout is None or getattr(self.layout, "layout_id", None) != gt.layout.layout_id:
            self.layout, self._map = gt.layout, None
        self.frame, self.time = int(frame), float(timestamp)
        live: dict[tuple, ActorView] = {}
        e = gt.ego
        self._put(live, ("hero", 0), HERO_BLUEPRINT, "hero", e.length, e.width, 1.5, e.x, e.y, e.yaw, e.speed)
        for v in gt.traffic:
            self._put(live, ("traffic", v.vehicle_id), TRAFFIC_BLUEPRINT, "background", v.length, v.width, 1.5,
                      v.x, v.y, v.yaw, v.speed)
        for name in ("devices", "props"):
            t = getattr(gt, name)
            for i in range(len(t)):
                bp = str(t.blueprints[i]) if len(t.blueprints) else DEVICE_BLUEPRINTS.get(str(t.types[i]), "")
                self._put(live, (name, int(t.ids[i])), bp or f"static.prop.{t.types[i]}", "scenario",
                          float(t.length[i]), float(t.width[i]), float(t.height[i]), float(t.xy[i, 0]),
                          float(t.xy[i, 1]), float(t.yaw[i]), 0.0)
        self.actors = live

    def _put(self, live, key, bp, role, length, width, height, x, y, yaw, speed) -> None:
        actor = self.actors.get(key) or ActorView(_actor_id(key), bp, role, length, width, height)
        actor._set(x, y, yaw, speed, self._prev.get(key))
        self._prev[key] = (actor._pose, actor._vel)
        live[key] = actor


def _actor_id(key: tuple) -> int:
    base = {"hero": 1, "traffic": 1000, "devices": 10000, "props": 20000}[key[0]]
    return base + int(key[1])


WORLD = WorldView()
