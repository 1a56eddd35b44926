"""Bench2Drive's extra metrics for a route: the per-route ``metric_info.json``, minimum-speed events, and Driving
Efficiency / Smoothness computed with Bench2Drive's formulas (tools/efficiency_smoothness_benchmark.py).

:class:`B2DRecorder` is fed every tick. At 10 Hz (every other 20 Hz tick) it keeps the ego's record in
Bench2Drive's layout (``AutonomousAgent.get_metric_info``: acceleration and angular velocity vectors, forward
and right vectors, location, rotation [roll, pitch, yaw] in CARLA's frame and units: m/s^2, deg/s, m, deg) plus
``speed`` and ``surrounding_speeds`` (m/s). Minimum speed follows scenario_runner's MinimumSpeedRouteTest as
Leaderboard 2.0 runs it (the route split into 20 checkpoints; at each, the ego's mean speed as a percentage of
the surrounding vehicles' mean speed over the ticks with any, 100 when there were none; the last checkpoint
recorded once the ego is past 95 % of the route). Min-speed events never change the driving score (as in
Bench2Drive). :func:`efficiency` and :func:`smoothness` read these the way Bench2Drive's tool does.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
from scipy.signal import savgol_filter

from wzbench.scenarios.layout_io import atomic_write_text

METRIC_INFO = "metric_info.json"
CHECKPOINTS = 20
WINDOW = 2  # route points looked ahead per tick (MinimumSpeedRouteTest.WINDOWS_SIZE)
# Bench2Drive's comfort bounds (nuPlan's): lon / lat acceleration, jerk, yaw acceleration, yaw rate
LON_ACC = (-4.05, 2.40)
LAT_ACC = 4.89
MAG_JERK = 8.37
LON_JERK = 4.13
YAW_ACC = 1.93
YAW_RATE = 0.95
SEGMENT = 20  # 10 Hz records per smoothness segment
MIN_SPEED_TEXT = "Average speed is {}% of the surrounding traffic's one"


class B2DRecorder:
    def __init__(self, route_xy, checkpoints: int = CHECKPOINTS, dt: float = 0.05):
        self.route = np.asarray(route_xy, dtype=float)[:, :2]
        d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(self.route, axis=0).T))]
        self.accum = d
        self.checkpoint_dist = d[-1] / checkpoints
        head = np.arctan2(np.gradient(self.route[:, 1]), np.gradient(self.route[:, 0]))
        self.fwd = np.column_stack([np.cos(head), np.sin(head)])
        self.dt = dt
        self.index, self.current = 0, 0.0
        self.ego_sum, self.mean_sum, self.points = 0.0, 0.0, 0
        self.values: list[float] = []
        self.records: dict[str, dict] = {}
        self._prev = None  # (vx, vy, yaw)

    def update(self, tick: int, x: float, y: float, yaw: float, speed: float, traffic_speeds) -> None:
        """One 20 Hz tick after the world stepped (`tick` >= 1)."""
        for i in range(self.index, min(self.index + WINDOW + 1, len(self.route))):
            if (x - self.route[i, 0]) * self.fwd[i, 0] + (y - self.route[i, 1]) * self.fwd[i, 1] > 0:
                self.index = i
        if self.accum[self.index] - self.current > self.checkpoint_dist:
            self._checkpoint()
            self.current = self.accum[self.index]
        speeds = [float(v) for v in traffic_speeds]
        if speeds:
            self.mean_sum += sum(speeds) / len(speeds)
            self.ego_sum += float(speed)
            self.points += 1
        vx, vy = speed * math.cos(yaw), speed * math.sin(yaw)
        acc, rate = (0.0, 0.0), 0.0
        if self._prev is not None:
            pvx, pvy, pyaw = self._prev
            acc = ((vx - pvx) / self.dt, (vy - pvy) / self.dt)
            rate = math.remainder(yaw - pyaw, 2 * math.pi) / self.dt
        self._prev = (vx, vy, yaw)
        if tick % 2 == 0:
            deg = math.degrees(yaw)
            self.records[str(tick)] = {
                "acceleration": [acc[0], acc[1], 0.0], "angular_velocity": [0.0, 0.0, math.degrees(rate)],
                "forward_vector": [math.cos(yaw), math.sin(yaw), 0.0],
                "right_vector": [-math.sin(yaw), math.cos(yaw), 0.0], "location": [float(x), float(y), 0.0],
                "rotation": [0.0, 0.0, deg], "speed": float(speed), "surrounding_speeds": speeds}

    def _checkpoint(self) -> None:
        if self.points > 0 and self.mean_sum:
            value = round((self.ego_sum / self.points) / (self.mean_sum / self.points) * 100, 2)
        else:
            value = 100.0
        self.values.append(value)
        self.ego_sum, self.mean_sum, self.points = 0.0, 0.0, 0

    def min_speed_events(self) -> list[str]:
        """The route's min-speed messages (call once, at the end)."""
        if self.accum[-1] > 0 and self.accum[self.index] / self.accum[-1] > 0.95:
            self._checkpoint()
        return [MIN_SPEED_TEXT.format(v) for v in self.values]

    def write(self, folder: str | Path) -> Path:
        """``<folder>/metric_info.json``, written atomically; OSError (nothing written) when `folder` or the file
        is a symbolic link: the file never lands outside `folder`'s parent, the run folder."""
        path = Path(folder) / METRIC_INFO
        atomic_write_text(path, json.dumps(self.records, indent=1) + "\n", root=path.parent.parent)
        return path


# --------------------------------------------------------------------------------------------- the metrics
def route_efficiency(min_speed_infractions) -> float | None:
    """Mean percentage of a route's min-speed events (those over 1000 % left out), None without events."""
    vals = []
    for text in min_speed_infractions:
        m = re.search(r"\b\d+\.?\d*%", str(text))
        if m and float(m.group().rstrip("%")) <= 1000:
            vals.append(float(m.group().rstrip("%")))
    return sum(vals) / len(vals) if vals else None


def efficiency(records: list[dict]) -> float | None:
    """Driving Efficiency: the mean over routes with min-speed events of :func:`route_efficiency`."""
    per = [route_efficiency(r["infractions"].get("min_speed_infractions", [])) for r in records]
    per = [v for v in per if v is not None]
    return sum(per) / len(per) if per else None


def _bounded(values, lo: float, hi: float) -> bool:
    v = np.asarray(values)
    return bool(np.all((v > lo) & (v < hi)))


def comfortable(info: list[dict], dt: float = 0.1, window: int = 7, order: int = 2) -> bool:
    """Bench2Drive's comfort test of one stretch of 10 Hz records (savgol-filtered accelerations, jerks, yaw rate
    and yaw acceleration within nuPlan's bounds; the yaw rate is the angular velocity's z as recorded)."""
    w = min(window, len(info))
    if order >= w:
        raise ValueError(f"{order} < {w} does not hold")
    acc = np.array([r["acceleration"][:2] for r in info])
    fwd = np.array([r["forward_vector"][:2] for r in info])
    right = np.array([r["right_vector"][:2] for r in info])
    z = np.array([r["angular_velocity"][2] for r in info], dtype=float)
    z = z - 2 * np.pi * np.r_[0.0, np.cumsum(np.round(np.diff(z) / (2 * np.pi)))]
    f = lambda v, **kw: savgol_filter(v, window_length=w, polyorder=order, axis=-1, **kw)  # noqa: E731
    lon, lat, mag = (acc * fwd).sum(1), (acc * right).sum(1), np.hypot(acc[:, 0], acc[:, 1])
    yaw_acc, yaw_rate = f(z), f(z)  # Bench2Drive filters the rate twice, without a derivative, as here
    lon, lat, mag = f(lon), f(lat), f(mag)
    mag_jerk, lon_jerk = f(mag, deriv=1, delta=dt), f(lon, deriv=1, delta=dt)
    return all([_bounded(lon, *LON_ACC), _bounded(lat, -LAT_ACC, LAT_ACC), _bounded(mag_jerk, -MAG_JERK, MAG_JERK),
                _bounded(lon_jerk, -LON_JERK, LON_JERK), _bounded(yaw_acc, -YAW_ACC, YAW_ACC),
                _bounded(yaw_rate, -YAW_RATE, YAW_RATE)])


def route_smoothness(info: list[dict]) -> float:
    """Share of a route's 20-record segments (2 s) that are comfortable (the whole route when it is shorter)."""
    if len(info) <= SEGMENT:
        return 1.0 if comfortable(info) else 0.0
    segs = [info[i:i + SEGMENT] for i in range(0, len(info), SEGMENT)]
    res = [comfortable(s) for s in segs if len(s) == SEGMENT]
    return res.count(True) / len(res)


def smoothness(run_dir: str | Path, records: list[dict]) -> float | None:
    """Driving Smoothness: the mean of :func:`route_smoothness` over the routes with a metric_info.json."""
    vals = []
    for r in records:
        path = Path(run_dir) / str(r.get("save_name", "")) / METRIC_INFO
        if r.get("save_name") and path.is_file():
            info = list(json.loads(path.read_text()).values())
            if len(info) >= 3:
                vals.append(route_smoothness(info))
    return sum(vals) / len(vals) if vals else None
