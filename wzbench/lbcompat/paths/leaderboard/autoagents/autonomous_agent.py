"""AutonomousAgent and Track with Leaderboard 2.0's signatures (wzbench stand-in, docs/leaderboard.md).

Agents subclass AutonomousAgent and override ``setup(path_to_conf_file)``, ``sensors()``,
``run_step(input_data, timestamp)`` and ``destroy()``; wzbench's adapter calls ``set_global_plan(gps, world)``
with the route (``[({"lat", "lon", "z"}, RoadOption)]`` and ``[(carla.Transform, RoadOption)]``), which keeps
a point every 50 m and every command change, as the leaderboard does.
"""
from __future__ import annotations

from enum import Enum

import carla

from leaderboard.utils.route_manipulation import downsample_route


class Track(Enum):
    SENSORS = "SENSORS"
    MAP = "MAP"
    SENSORS_QUALIFIER = "SENSORS_QUALIFIER"
    MAP_QUALIFIER = "MAP_QUALIFIER"


class AutonomousAgent:
    """Base class of a leaderboard agent."""

    def __init__(self, carla_host="localhost", carla_port=2000, debug=False):
        self.track = Track.SENSORS
        self._global_plan = None
        self._global_plan_world_coord = None
        self._plan_gps_HACK = None  # Bench2Drive keeps the full GPS plan under this name
        self.sensor_interface = None
        self.wallclock_t0 = None

    def setup(self, path_to_conf_file):
        pass

    def sensors(self):
        return []

    def run_step(self, input_data, timestamp):
        return carla.VehicleControl(throttle=0.0, steer=0.0, brake=0.0)

    def destroy(self):
        pass

    @staticmethod
    def get_ros_version():
        return -1

    def set_global_plan(self, global_plan_gps, global_plan_world_coord):
        keep = downsample_route(global_plan_world_coord, 50)
        self._global_plan_world_coord = [(global_plan_world_coord[i][0], global_plan_world_coord[i][1]) for i in keep]
        self._global_plan = [global_plan_gps[i] for i in keep]
        self._plan_gps_HACK = global_plan_gps

    @property
    def hero_actor(self):
        """The ego as a CARLA-like actor (MAP track only, as all world state in wzbench)."""
        from srunner.scenariomanager.carla_data_provider import CarlaDataProvider

        return CarlaDataProvider.get_hero_actor()

    def get_metric_info(self) -> dict:
        """Bench2Drive's per-tick ego record (acceleration, angular velocity, vectors, location, rotation)."""
        actor = self.hero_actor
        t = actor.get_transform()
        vec = lambda v: [v.x, v.y, v.z]  # noqa: E731
        return {"acceleration": vec(actor.get_acceleration()), "angular_velocity": vec(actor.get_angular_velocity()),
                "forward_vector": vec(t.get_forward_vector()), "right_vector": vec(t.get_right_vector()),
                "location": vec(t.location), "rotation": [t.rotation.roll, t.rotation.pitch, t.rotation.yaw]}
