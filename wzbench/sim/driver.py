"""A minimal scripted driver (pure pursuit on a polyline + proportional speed control).

Not an agent: it drives the ego for tests, the benchmark and examples, with no perception.
"""
from __future__ import annotations

import math

import numpy as np

from wzbench import geometry as G
from wzbench.control import Control
from wzbench.sim import vehicle as V


class RouteFollower:
    def __init__(self, points, target_speed: float = 10.0, lookahead: float = 6.0):
        self.pts = G.as_points(points)
        self.s = G.cumulative_length(self.pts)
        self.target_speed = float(target_speed)
        self.lookahead = float(lookahead)
        self._i = 0

    def __call__(self, world) -> Control:
        e = world.ego
        lo, hi = max(0, self._i - 5), min(len(self.pts), self._i + 60)
        d2 = ((self.pts[lo:hi] - (e.x, e.y)) ** 2).sum(axis=1)
        self._i = lo + int(np.argmin(d2))
        la = self.lookahead + 0.3 * abs(e.speed)
        j = int(np.searchsorted(self.s, self.s[self._i] + la))
        j = min(j, len(self.pts) - 1)
        tx, ty = self.pts[j]
        # pure pursuit on the rear axle
        rx, ry = e.x - V.L_REAR * math.cos(e.yaw), e.y - V.L_REAR * math.sin(e.yaw)
        ang = math.atan2(ty - ry, tx - rx) - e.yaw
        ang = math.remainder(ang, 2 * math.pi)
        ld = max(math.hypot(tx - rx, ty - ry), 1e-3)
        delta = math.atan2(2.0 * V.WHEELBASE * math.sin(ang), ld)
        steer = max(-1.0, min(1.0, delta / V.MAX_STEER))
        err = self.target_speed - e.speed
        if self._i >= len(self.pts) - 2:
            err = -e.speed - 1.0
        throttle = max(0.0, min(1.0, 0.5 * err)) if err > 0 else 0.0
        brake = max(0.0, min(1.0, -0.3 * err)) if err < -0.5 else 0.0
        return Control(throttle=throttle, steer=steer, brake=brake)
