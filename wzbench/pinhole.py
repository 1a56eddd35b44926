"""Pinhole model of the front camera (docs/sensors.md) and an analytic occlusion ray cast.

Vehicle frame: x forward, y right, z up, origin at the ego reference point (footprint centre) on the ground.
Mount (1.6, 0, 1.7) m, pitch -15 deg (down), 90 deg horizontal FOV; fx = fy = W / (2 tan(fov/2)), cx = W/2,
cy = H/2. Pixel u grows to the right, v downwards. `depth` is the z-depth along the optical axis (the value a
rendered depth image holds); ``ray`` distances are Euclidean from the camera centre.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

CAMERA_MOUNT = (1.6, 0.0, 1.7)
CAMERA_PITCH_DEG = -15.0
CAMERA_FOV_DEG = 90.0


@dataclass(frozen=True)
class PinholeCamera:
    """The front camera as an analytic pinhole model (projection, rays) for annotations; the rendered camera that
    produces images is wzbench.sensors.camera.Camera."""

    width: int = 192
    height: int = 108
    fov_deg: float = CAMERA_FOV_DEG
    x: float = CAMERA_MOUNT[0]
    y: float = CAMERA_MOUNT[1]
    z: float = CAMERA_MOUNT[2]
    pitch_deg: float = CAMERA_PITCH_DEG

    @property
    def fx(self) -> float:
        return self.width / (2.0 * math.tan(math.radians(self.fov_deg) / 2.0))

    @property
    def cx(self) -> float:
        return self.width / 2.0

    @property
    def cy(self) -> float:
        return self.height / 2.0

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Forward, right, up unit vectors of the camera in the vehicle frame."""
        p = math.radians(self.pitch_deg)
        return (np.array([math.cos(p), 0.0, math.sin(p)]), np.array([0.0, 1.0, 0.0]),
                np.array([-math.sin(p), 0.0, math.cos(p)]))

    def project(self, pts_ego: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, 3) vehicle-frame points -> u, v (pixels, float) and z-depth (m; <= 0 behind the camera)."""
        f, r, u = self.axes()
        rel = np.asarray(pts_ego, float) - np.array([self.x, self.y, self.z])
        depth = rel @ f
        with np.errstate(divide="ignore", invalid="ignore"):
            uu = self.cx + self.fx * (rel @ r) / depth
            vv = self.cy - self.fx * (rel @ u) / depth
        return uu, vv, depth

    def in_image(self, u, v, depth) -> np.ndarray:
        return (depth > 0.1) & (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(fx=self.fx, fy=self.fx, cx=self.cx, cy=self.cy)
        return d


def ray_box_entry(origin: np.ndarray, targets: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Distance along each ray origin -> target (N, 3) to the first entry into any of the boxes.

    boxes: (B, 6) [x, y, yaw, length, width, height] in the same frame as origin / targets, standing on z = 0.
    Returns (N, B) entry distances (inf where the segment misses the box; a box the ray starts inside counts 0).
    """
    n, nb = len(targets), len(boxes)
    if n == 0 or nb == 0:
        return np.full((n, nb), np.inf)
    d = targets - origin  # (N, 3)
    length = np.linalg.norm(d, axis=1)
    c, s = np.cos(boxes[:, 2]), np.sin(boxes[:, 2])
    ox, oy = origin[0] - boxes[:, 0], origin[1] - boxes[:, 1]  # (B,)
    # origin and directions in each box's local frame
    lo_x = ox * c + oy * s
    lo_y = -ox * s + oy * c
    dx = d[:, None, 0] * c[None] + d[:, None, 1] * s[None]  # (N, B)
    dy = -d[:, None, 0] * s[None] + d[:, None, 1] * c[None]
    dz = np.broadcast_to(d[:, None, 2], dx.shape)
    t0 = np.zeros(dx.shape)
    t1 = np.ones(dx.shape)
    for o, dd, half_lo, half_hi in ((lo_x, dx, -boxes[:, 3] / 2, boxes[:, 3] / 2),
                                    (lo_y, dy, -boxes[:, 4] / 2, boxes[:, 4] / 2),
                                    (np.full(nb, origin[2]), dz, np.zeros(nb), boxes[:, 5])):
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (half_lo[None] - o[None]) / dd
            tb = (half_hi[None] - o[None]) / dd
        inside = (o[None] >= half_lo[None]) & (o[None] <= half_hi[None])
        par = dd == 0
        ta = np.where(par, np.where(inside, -np.inf, np.inf), ta)
        tb = np.where(par, np.where(inside, np.inf, -np.inf), tb)
        t0 = np.maximum(t0, np.minimum(ta, tb))
        t1 = np.minimum(t1, np.maximum(ta, tb))
    hit = t0 <= t1
    return np.where(hit, t0 * length[:, None], np.inf)
