"""``sensor.other.radar``: CARLA's radar from the scene's geometry and the objects' velocities (CPU, no GL).

Each tick casts ``points_per_second / 20`` rays at random directions (seeded per frame) inside the horizontal
and vertical fov, up to ``range`` metres, against the ground plane and the boxes of the traffic vehicles,
devices and props. A detection is ``depth`` (m along the ray), ``altitude`` and ``azimuth`` (rad in the sensor
frame; azimuth + to the right, altitude + up) and ``velocity``: the target's velocity relative to the sensor
along the ray (m/s, negative when approaching), as CARLA computes it. Data: float32 (N, 4) in the order the
leaderboard's sensor interface hands to agents after its flip of CARLA's raw [velocity, azimuth, altitude,
depth]: **[depth, altitude, azimuth, velocity]**. Defaults are the leaderboard's (range 100 m, 1500 points/s).
"""
from __future__ import annotations

import math

import numpy as np

from wzbench.sensors.rig import Mount

DEFAULTS = {"horizontal_fov": 30.0, "vertical_fov": 30.0, "range": 100.0, "points_per_second": 1500.0}
TICK_HZ = 20.0
VEHICLE_HEIGHT = 1.5  # m, traffic vehicles' box height


class Radar:
    def __init__(self, spec, seed: int = 0):
        p = dict(DEFAULTS)
        p.update({k: float(v) for k, v in (spec.params or {}).items() if k in DEFAULTS})
        self.hfov, self.vfov = math.radians(p["horizontal_fov"]), math.radians(p["vertical_fov"])
        self.range = p["range"]
        self.rays = max(1, int(round(p["points_per_second"] / TICK_HZ)))
        self.mount = Mount.of(spec)
        self.seed = int(seed)

    def _boxes(self, world) -> np.ndarray:
        """(B, 8): x, y, yaw, half length, half width, height, vx, vy of everything the rays can hit."""
        rows = [(v.x, v.y, v.yaw, v.length / 2, v.width / 2, VEHICLE_HEIGHT, v.speed * math.cos(v.yaw),
                 v.speed * math.sin(v.yaw)) for v in world.traffic]
        for t in (world.devices, world.props):
            if len(t.ids):
                n = len(t.ids)
                rows += list(zip(t.xy[:, 0], t.xy[:, 1], t.yaw, t.length / 2, t.width / 2, t.height,
                                 np.zeros(n), np.zeros(n)))
        return np.array(rows, dtype=float).reshape(-1, 8)

    def measure(self, world, frame: int) -> np.ndarray:
        e = world.ego
        pos, axes = self.mount.pose(e.x, e.y, e.yaw)  # rows forward / right / up (world)
        rng = np.random.default_rng([self.seed, int(frame)])
        az = rng.uniform(-self.hfov / 2, self.hfov / 2, self.rays)
        alt = rng.uniform(-self.vfov / 2, self.vfov / 2, self.rays)
        local = np.column_stack([np.cos(alt) * np.cos(az), np.cos(alt) * np.sin(az), np.sin(alt)])
        dirs = local @ axes  # (R, 3) world
        depth = np.full(self.rays, np.inf)
        vel = np.zeros((self.rays, 2))
        with np.errstate(divide="ignore", invalid="ignore"):
            t_ground = np.where(dirs[:, 2] < -1e-9, -pos[2] / dirs[:, 2], np.inf)
        depth = np.minimum(depth, t_ground)
        boxes = self._boxes(world)
        if len(boxes):
            t_box = _ray_boxes(pos, dirs, boxes)  # (R, B)
            k = np.argmin(t_box, axis=1)
            tb = t_box[np.arange(self.rays), k]
            hit = tb < depth
            depth = np.where(hit, tb, depth)
            vel[hit] = boxes[k[hit], 6:8]
        ok = depth <= self.range
        ego_v = np.array([e.speed * math.cos(e.yaw), e.speed * math.sin(e.yaw)])
        rel = ((vel - ego_v) * dirs[:, :2]).sum(axis=1)
        return np.column_stack([depth, alt, az, rel])[ok].astype(np.float32)


def _ray_boxes(origin: np.ndarray, dirs: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Entry distance of each ray (R, 3) into each upright box (B, 8 as Radar._boxes), inf when missed."""
    c, s = np.cos(boxes[:, 2]), np.sin(boxes[:, 2])
    ox, oy = origin[0] - boxes[:, 0], origin[1] - boxes[:, 1]  # (B,)
    lo = np.stack([ox * c + oy * s, -ox * s + oy * c, np.full(len(boxes), origin[2])], axis=1)  # (B, 3)
    dx = dirs[:, None, 0] * c[None] + dirs[:, None, 1] * s[None]
    dy = -dirs[:, None, 0] * s[None] + dirs[:, None, 1] * c[None]
    dz = np.broadcast_to(dirs[:, None, 2], dx.shape)
    half = np.stack([boxes[:, 3], boxes[:, 4]], axis=1)
    t0, t1 = np.zeros(dx.shape), np.full(dx.shape, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for d, o, a, b in ((dx, lo[:, 0], -half[:, 0], half[:, 0]), (dy, lo[:, 1], -half[:, 1], half[:, 1]),
                           (dz, lo[:, 2], np.zeros(len(boxes)), boxes[:, 5])):
            ta, tb = (a[None] - o[None]) / d, (b[None] - o[None]) / d
            near, far = np.minimum(ta, tb), np.maximum(ta, tb)
            parallel = np.abs(d) < 1e-12
            inside = (o[None] >= a[None]) & (o[None] <= b[None])
            near = np.where(parallel, np.where(inside, -np.inf, np.inf), near)
            far = np.where(parallel, np.where(inside, np.inf, -np.inf), far)
            t0, t1 = np.maximum(t0, near), np.minimum(t1, far)
    return np.where((t1 >= t0) & (t0 > 1e-6), t0, np.inf)
