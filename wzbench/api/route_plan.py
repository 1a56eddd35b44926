"""The global plan an agent gets at set-up (RoutePlan, downsampled like the leaderboard's) and a tracker for it."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wzbench.api.frames import world_to_ego, xy_to_gnss
from wzbench.geometry import cumulative_length, headings, project_points, wrap_angle
from wzbench.privileged import read_only
from wzbench.scenarios.model import COMMANDS  # command name -> the int in RoutePlan.commands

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
