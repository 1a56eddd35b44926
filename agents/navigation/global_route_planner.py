"""GlobalRoutePlanner on a ``carla.Map`` (CARLA PythonAPI's interface; wzbench's own search, docs/leaderboard.md).

``GlobalRoutePlanner(wmap, sampling_resolution).trace_route(origin, destination)`` returns ``[(carla.Waypoint,
RoadOption)]`` from the lane nearest `origin` to the one nearest `destination`: an A* search over the map's
waypoints every `sampling_resolution` m, moving along a lane (LANEFOLLOW, or LEFT / RIGHT / STRAIGHT where the
next waypoint enters a junction) or to a neighbouring driving lane (CHANGELANELEFT / CHANGELANERIGHT, which
costs an extra 10 m).
"""
from __future__ import annotations

import heapq
import itertools
import math

from agents.navigation.local_planner import RoadOption

LANE_CHANGE_COST = 10.0  # m


def _key(wp, res: float) -> tuple:
    return (wp.road_id, wp.section_id, wp.lane_id, int(round(wp.s / (res / 2))))


def _dist(a, b) -> float:
    return math.hypot(a.x - b.x, a.y - b.y)


def _turn(wp, nxt) -> RoadOption:
    if not nxt.is_junction or wp.is_junction:
        return RoadOption.LANEFOLLOW
    d = math.remainder(nxt.transform.rotation.yaw - wp.transform.rotation.yaw, 360.0)
    return RoadOption.STRAIGHT if abs(d) < 15 else RoadOption.RIGHT if d > 0 else RoadOption.LEFT


class GlobalRoutePlanner:
    def __init__(self, wmap, sampling_resolution: float = 2.0):
        self._map = wmap
        self._res = float(sampling_resolution)

    def _neighbours(self, wp):
        import carla

        for nxt in wp.next(self._res):
            yield nxt, _turn(wp, nxt), self._res
        for lane, opt in ((wp.get_left_lane(), RoadOption.CHANGELANELEFT),
                          (wp.get_right_lane(), RoadOption.CHANGELANERIGHT)):
            if lane is not None and lane.lane_type == carla.LaneType.Driving and \
                    (lane.lane_id > 0) == (wp.lane_id > 0):
                for nxt in lane.next(self._res):
                    yield nxt, opt, self._res + LANE_CHANGE_COST

    def trace_route(self, origin, destination) -> list:
        """[(waypoint, RoadOption)] from `origin` to `destination` (carla.Location); [] when unreachable."""
        start = self._map.get_waypoint(origin)
        goal = self._map.get_waypoint(destination)
        if start is None or goal is None:
            return []
        goal_loc = goal.transform.location
        tie = itertools.count()
        frontier = [(_dist(start.transform.location, goal_loc), next(tie), 0.0, start, RoadOption.LANEFOLLOW, None)]
        done: dict[tuple, tuple] = {}  # key -> (waypoint, option, parent key)
        best: dict[tuple, float] = {}
        limit = 20 * max(_dist(start.transform.location, goal_loc), 50.0) / self._res
        while frontier and len(done) < limit:
            _, _, cost, wp, opt, parent = heapq.heappop(frontier)
            k = _key(wp, self._res)
            if k in done:
                continue
            done[k] = (wp, opt, parent)
            if (wp.road_id, wp.lane_id) == (goal.road_id, goal.lane_id) and \
                    _dist(wp.transform.location, goal_loc) <= self._res:
                out = []
                while k is not None:
                    wp, opt, k = done[k]
                    out.append((wp, opt))
                return out[::-1]
            for nxt, nopt, step in self._neighbours(wp):
                nk, c = _key(nxt, self._res), cost + step
                if nk in done or c >= best.get(nk, math.inf):
                    continue
                best[nk] = c
                heapq.heappush(frontier, (c + _dist(nxt.transform.location, goal_loc), next(tie), c, nxt, nopt, k))
        return []
