"""Seeded ego poses along a trajectory option (lateral offset, heading noise, speed) for recovery views.

Frames are taken every `frame_dt` seconds of driving: the station advances by the (perturbed) speed times
frame_dt. The lateral offset is an Ornstein-Uhlenbeck process in the station (correlation length 30 m,
stationary sigma 0.45 m, clipped to +-1.2 m); the heading follows the offset's slope plus Gaussian noise
(sigma 1.5 deg; one frame in ten gets sigma 5 deg); the speed wanders between 35 % and 100 % of the limit.
Everything comes from one numpy Generator, so a sequence replays identically for its seed. A pose's yaw rate
is its speed times the option's curvature there (the heading noise perturbs the view, it is not a turn); a
replay has no traffic. An agent's rollout (wzbench.wave.dagger) records both from the world.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wzbench import geometry as G

LATERAL_SIGMA = 0.45
LATERAL_MAX = 1.2
LATERAL_CORR = 30.0
HEADING_SIGMA_DEG = 1.5
HEADING_WIDE_DEG = 5.0
WIDE_FRACTION = 0.1
END_MARGIN = 32.0  # m of option left ahead of the last frame (the centre-line window is 30 m)


@dataclass(frozen=True)
class TrafficCar:
    """A traffic vehicle as a frame's renderer takes it (wzbench.sensors.scene.Scene.update)."""
    vehicle_id: int
    x: float
    y: float
    yaw: float  # rad
    speed: float
    length: float
    width: float


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    yaw: float  # rad
    speed: float
    station: float
    lateral: float  # m, + right of the option
    yaw_rate: float = 0.0  # rad/s: with the speed, the physical camera's motion blur (docs/weather.md)
    traffic: tuple[TrafficCar, ...] = ()  # the traffic of the frame (rollouts; replays have none)

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.yaw)


def replay_poses(points, rng: np.random.Generator, speed_limit: float, frame_dt: float = 0.4,
                 perturb: bool = True) -> list[Pose]:
    pts = G.resample(points, 1.0)
    cum = G.cumulative_length(pts)
    total = cum[-1] - END_MARGIN
    if total <= 1.0:
        return []
    heads = np.unwrap(G.headings(pts))
    curvature = np.gradient(heads, cum)  # rad/m along the option
    s = float(rng.uniform(0.0, 5.0))
    d = float(rng.normal(0.0, LATERAL_SIGMA)) if perturb else 0.0
    v_frac = float(rng.uniform(0.35, 1.0))
    out: list[Pose] = []
    while s < total:
        v = max(2.0, v_frac * speed_limit)
        step = v * frame_dt
        x = float(np.interp(s, cum, pts[:, 0]))
        y = float(np.interp(s, cum, pts[:, 1]))
        h = float(np.interp(s, cum, heads))
        if perturb:
            rho = math.exp(-step / LATERAL_CORR)
            d_next = float(np.clip(d * rho + LATERAL_SIGMA * math.sqrt(1 - rho * rho) * rng.normal(),
                                   -LATERAL_MAX, LATERAL_MAX))
            slope = math.atan2(d_next - d, step)
            wide = rng.random() < WIDE_FRACTION
            noise = math.radians(rng.normal(0.0, HEADING_WIDE_DEG if wide else HEADING_SIGMA_DEG))
            v_frac = float(np.clip(v_frac + rng.normal(0.0, 0.05), 0.35, 1.0))
        else:
            d_next, slope, noise = 0.0, 0.0, 0.0
        nx, ny = -math.sin(h), math.cos(h)
        out.append(Pose(x + d * nx, y + d * ny, float(G.wrap_angle(h + slope + noise)), v, s, d,
                        v * float(np.interp(s, cum, curvature))))
        s += step
        d = d_next
    return out
