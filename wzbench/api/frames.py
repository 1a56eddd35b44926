"""Frames: world <-> ego (x forward, y right) and world <-> GNSS / compass, CARLA's geo-reference (lat0 = lon0 = 0).

World yaw runs from +x towards +y; +y is to the right of a vehicle heading +x (the CARLA / highway-env
convention), so +y is south and lowers the latitude.
"""
from __future__ import annotations

import math

import numpy as np

from wzbench.geometry import wrap_angle

EARTH_RADIUS = 6378137.0  # m, CARLA's geo-reference with lat0 = lon0 = 0


def world_to_ego(points, x: float, y: float, yaw: float) -> np.ndarray:
    """World (N, 2) points -> ego frame (x forward, y right) for an ego at (x, y, yaw)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    return np.column_stack([dx * c + dy * s, -dx * s + dy * c])


def ego_to_world(points, x: float, y: float, yaw: float) -> np.ndarray:
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack([x + pts[:, 0] * c - pts[:, 1] * s, y + pts[:, 0] * s + pts[:, 1] * c])


def xy_to_gnss(xy) -> np.ndarray:
    """World (N, 2) -> (N, 3) [lat, lon, alt] (deg, deg, m); +y (south in CARLA) lowers the latitude."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    lon = np.degrees(pts[:, 0] / EARTH_RADIUS)
    lat = np.degrees(2.0 * np.arctan(np.exp(-pts[:, 1] / EARTH_RADIUS)) - np.pi / 2)
    return np.column_stack([lat, lon, np.zeros(len(pts))])


def gnss_to_xy(gnss) -> np.ndarray:
    """Inverse of :func:`xy_to_gnss`: (N, >=2) [lat, lon, ...] -> world (N, 2)."""
    g = np.asarray(gnss, dtype=float).reshape(-1, np.shape(gnss)[-1])
    x = np.radians(g[:, 1]) * EARTH_RADIUS
    y = -EARTH_RADIUS * np.log(np.tan(np.pi / 4 + np.radians(g[:, 0]) / 2))
    return np.column_stack([x, y])


def compass_from_yaw(yaw: float) -> float:
    """CARLA IMU compass (rad, 0 = north = -y, clockwise towards +x) from a world yaw."""
    return float((yaw + math.pi / 2) % (2 * math.pi))


def yaw_from_compass(compass: float) -> float:
    return float(wrap_angle(compass - math.pi / 2))
