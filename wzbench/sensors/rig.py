"""Sensor mounts, poses and pinhole intrinsics.

Vehicle frame: x forward, y right, z up (CARLA). Mount angles in degrees: pitch > 0 looks up, yaw > 0 turns
right (towards +y), roll > 0 lowers the right side. World frame: x, y with yaw from +x towards +y, z up.
Image: pixel (col c, row r) covers [c, c+1) x [r, r+1), rows grow downwards, principal point (W/2, H/2),
fx = fy = W / (2 tan(fov/2)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_CAMERA_MOUNT = (1.6, 0.0, 1.7, 0.0, -15.0, 0.0)  # x, y, z, roll, pitch, yaw
DEFAULT_LIDAR_MOUNT = (1.6, 0.0, 1.7, 0.0, 0.0, 0.0)
UTILITY_LIDAR_MOUNT = (0.0, 0.0, 2.5, 0.0, 0.0, 0.0)  # roof mast: the ground stays below the governor's z window


@dataclass(frozen=True)
class Mount:
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    @classmethod
    def of(cls, spec) -> "Mount":
        if isinstance(spec, Mount):
            return spec
        if isinstance(spec, (tuple, list)):
            return cls(*map(float, spec))
        return cls(*(float(getattr(spec, k)) for k in ("x", "y", "z", "roll", "pitch", "yaw")))

    def axes_vehicle(self) -> np.ndarray:
        """(3, 3) rows: the sensor's forward, right and up unit vectors in the vehicle frame."""
        p, y, r = (math.radians(a) for a in (self.pitch, self.yaw, self.roll))
        f = np.array([math.cos(p) * math.cos(y), math.cos(p) * math.sin(y), math.sin(p)])
        rt = np.array([-math.sin(y), math.cos(y), 0.0])
        up = np.array([-math.sin(p) * math.cos(y), -math.sin(p) * math.sin(y), math.cos(p)])
        rt, up = math.cos(r) * rt - math.sin(r) * up, math.sin(r) * rt + math.cos(r) * up
        return np.stack([f, rt, up])

    def pose(self, ego_x: float, ego_y: float, ego_yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and (3, 3) rows forward / right / up of the sensor on an ego at (x, y, yaw)."""
        c, s = math.cos(ego_yaw), math.sin(ego_yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # vehicle -> world
        pos = np.array([ego_x + c * self.x - s * self.y, ego_y + s * self.x + c * self.y, self.z])
        return pos, self.axes_vehicle() @ rot.T


def intrinsics(width: int, height: int, fov_deg: float) -> np.ndarray:
    f = width / (2.0 * math.tan(math.radians(fov_deg) / 2.0))
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def view_matrix(pos: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """World -> GL view space (X right, Y up, Z = forward depth; not GL's -Z, the projection accounts for it)."""
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = axes[1], axes[2], axes[0]
    m[:3, 3] = -m[:3, :3] @ pos
    return m


def projection(k: np.ndarray, width: int, height: int, near: float, far: float) -> np.ndarray:
    """View (X right, Y up, Z depth) -> clip, with image row 0 at framebuffer row 0 (no read-back flip)."""
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    p = np.zeros((4, 4))
    p[0, 0], p[0, 2] = 2 * fx / width, 2 * cx / width - 1
    p[1, 1], p[1, 2] = -2 * fy / height, 2 * cy / height - 1
    p[2, 2], p[2, 3] = (far + near) / (far - near), -2 * far * near / (far - near)
    p[3, 2] = 1.0
    return p


def frustum_projection(u0, u1, v0, v1, near, far) -> np.ndarray:
    """Off-axis frustum over tan-space u in [u0, u1] (right), v in [v0, v1] (up); row 0 = v1 (top)."""
    p = np.zeros((4, 4))
    p[0, 0], p[0, 2] = 2 / (u1 - u0), -(u1 + u0) / (u1 - u0)
    p[1, 1], p[1, 2] = -2 / (v1 - v0), (v1 + v0) / (v1 - v0)
    p[2, 2], p[2, 3] = (far + near) / (far - near), -2 * far * near / (far - near)
    p[3, 2] = 1.0
    return p


def project(points_world, pos, axes, k) -> tuple[np.ndarray, np.ndarray]:
    """World (N, 3) -> pixel coordinates (N, 2) [u, v] (continuous) and planar depth (N,)."""
    p = np.asarray(points_world, dtype=float).reshape(-1, 3) - pos
    cam = p @ axes.T  # forward, right, up
    z = cam[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = k[0, 2] + k[0, 0] * cam[:, 1] / z
        v = k[1, 2] - k[1, 1] * cam[:, 2] / z
    return np.column_stack([u, v]), z


def unproject(uv, depth, pos, axes, k) -> np.ndarray:
    """Pixel coordinates (N, 2) and planar depth (N,) -> world (N, 3)."""
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    z = np.asarray(depth, dtype=float).reshape(-1)
    right = (uv[:, 0] - k[0, 2]) / k[0, 0] * z
    up = -(uv[:, 1] - k[1, 2]) / k[1, 1] * z
    return pos + np.column_stack([z, right, up]) @ axes
