"""BasicAgent with CARLA PythonAPI's interface, as far as leaderboard agents use it (Bench2Drive's npc_agent).

``BasicAgent(vehicle, target_speed=20 km/h)``; ``trace_route(start_wp, end_wp)`` (GlobalRoutePlanner on the
vehicle's world map), ``set_global_plan(plan)`` / ``set_destination(location)``, ``run_step() ->
carla.VehicleControl``, ``done()``. Driving (wzbench's own): pure pursuit on the plan's waypoints, a
proportional speed controller, and a stop for a vehicle in the lane ahead (CARLA's BasicAgent, too, stops for
vehicles only). The vehicle is any actor with get_transform / get_velocity / get_world (in wzbench: the
CarlaDataProvider's hero, MAP track).
"""
from __future__ import annotations

import math
from collections import deque

from agents.navigation.global_route_planner import GlobalRoutePlanner
from agents.navigation.local_planner import RoadOption

WHEELBASE = 2.9  # m
MAX_STEER_RAD = math.radians(35.0)


class BasicAgent:
    def __init__(self, vehicle, target_speed: float = 20, opt_dict=None, map_inst=None, grp_inst=None):
        opt = dict(opt_dict or {})
        self._vehicle = vehicle
        self._world = vehicle.get_world()
        self._map = map_inst or self._world.get_map()
        self._target_speed = float(target_speed) / 3.6  # km/h -> m/s
        self._planner = grp_inst or GlobalRoutePlanner(self._map, float(opt.get("sampling_resolution", 2.0)))
        self._plan: deque = deque()
        self._ignore_vehicles = bool(opt.get("ignore_vehicles", False))
        self._base_distance = float(opt.get("base_vehicle_threshold", 5.0))

    # ---------------------------------------------------------------------------------------------- route
    def trace_route(self, start_waypoint, end_waypoint) -> list:
        return self._planner.trace_route(start_waypoint.transform.location, end_waypoint.transform.location)

    def set_global_plan(self, plan, stop_waypoint_creation: bool = True, clean_queue: bool = True) -> None:
        if clean_queue:
            self._plan.clear()
        self._plan.extend(plan)

    def set_destination(self, end_location, start_location=None) -> None:
        start = start_location or self._vehicle.get_location()
        self.set_global_plan(self._planner.trace_route(start, end_location))

    def set_target_speed(self, speed: float) -> None:
        self._target_speed = float(speed) / 3.6

    def ignore_vehicles(self, active: bool = True) -> None:
        self._ignore_vehicles = bool(active)

    def done(self) -> bool:
        return not self._plan

    def get_local_planner(self):
        return self

    # -------------------------------------------------------------------------------------------- control
    def run_step(self):
        import carla

        t = self._vehicle.get_transform()
        v = self._vehicle.get_velocity()
        speed = math.hypot(v.x, v.y)
        loc, yaw = t.location, math.radians(t.rotation.yaw)
        while self._plan and self._ahead(self._plan[0][0].transform.location, loc, yaw) < 1.0 and len(self._plan) > 1:
            self._plan.popleft()
        if not self._plan:
            return carla.VehicleControl(throttle=0.0, steer=0.0, brake=1.0)
        lookahead = max(4.0, 0.9 * speed)
        target = self._plan[-1][0].transform.location
        for wp, _ in self._plan:
            if wp.transform.location.distance(loc) >= lookahead:
                target = wp.transform.location
                break
        dx, dy = target.x - loc.x, target.y - loc.y
        alpha = math.atan2(dy, dx) - yaw
        alpha = math.atan2(math.sin(alpha), math.cos(alpha))
        steer = math.atan2(2 * WHEELBASE * math.sin(alpha), max(math.hypot(dx, dy), 1e-3)) / MAX_STEER_RAD
        want = 0.0 if self._vehicle_ahead(loc, yaw, speed) else self._target_speed
        err = want - speed
        throttle = min(0.75, max(0.0, 0.4 * err)) if want > 0 else 0.0
        brake = 1.0 if want == 0.0 else min(1.0, max(0.0, -0.3 * err)) if err < -1.0 else 0.0
        return carla.VehicleControl(throttle=throttle if brake == 0 else 0.0, steer=max(-1.0, min(1.0, steer)),
                                    brake=brake)

    @staticmethod
    def _ahead(p, loc, yaw) -> float:
        return (p.x - loc.x) * math.cos(yaw) + (p.y - loc.y) * math.sin(yaw)

    def _vehicle_ahead(self, loc, yaw, speed: float) -> bool:
        if self._ignore_vehicles:
            return False
        reach = self._base_distance + 1.5 * speed + 2.5
        for other in self._world.get_actors().filter("*vehicle*"):
            if other.id == self._vehicle.id:
                continue
            p = other.get_location()
            fwd = self._ahead(p, loc, yaw)
            side = -(p.x - loc.x) * math.sin(yaw) + (p.y - loc.y) * math.cos(yaw)
            if 0.0 < fwd < reach and abs(side) < 1.8:
                return True
        return False


__all__ = ["BasicAgent", "RoadOption"]
