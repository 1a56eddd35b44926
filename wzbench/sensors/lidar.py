"""Rotating LiDAR sampled from GL renders: four 90-degree views around the sensor write each pixel's surface
plane (sensor-frame normal n and offset n.p) and its semantic tag + reflectivity; every beam is then intersected
exactly with the plane of the pixel it falls in (exact on planar faces, independent of the view resolution,
with a fall back to the pixel's own point at silhouettes).

Output: float32 (N, 4) x, y, z (sensor frame: x forward, y right, z up), intensity; uint8 tags (N,).
Weather: range loss exp(-k r) from fog and rain, random rain dropout, range jitter; seeded by (seed, frame).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wzbench.sensors import rig
from wzbench.sensors.gl import context
from wzbench.sensors.weather import Lighting, lighting

ATMOSPHERE = 0.004  # intensity attenuation 1/m (CARLA's atmosphere_attenuation_rate default)


@dataclass(frozen=True)
class LidarConfig:
    channels: int = 64
    upper_fov: float = 10.0
    lower_fov: float = -30.0
    range: float = 100.0
    points_per_sweep: int = 16384
    horizontal_fov: float = 360.0

    @classmethod
    def from_params(cls, params: dict | None) -> "LidarConfig":
        """From SensorSpec.params: a `preset` ("perception" / "utility") and CARLA-style keys (channels, range,
        upper_fov, lower_fov, points_per_second with rotation_frequency, or points_per_sweep)."""
        p = dict(params or {})
        base = PRESETS.get(p.pop("preset", "perception"), PRESETS["perception"])
        kw = {k: type(getattr(base, k))(p[k]) for k in ("channels", "upper_fov", "lower_fov", "range",
                                                         "points_per_sweep", "horizontal_fov") if k in p}
        if "points_per_sweep" not in p and "points_per_second" in p:
            hz = float(p.get("sensor_tick_hz", 20.0))
            kw["points_per_sweep"] = int(round(float(p["points_per_second"]) / hz))
        cfg = cls(**{**base.__dict__, **kw})
        if not (1 <= cfg.channels <= 256 and cfg.upper_fov > cfg.lower_fov and cfg.range > 0
                and cfg.points_per_sweep >= cfg.channels and -89 < cfg.lower_fov and cfg.upper_fov < 89):
            raise ValueError(f"invalid LiDAR configuration {cfg}")
        return cfg


PRESETS = {"perception": LidarConfig(64, 10.0, -30.0, 100.0, 16384),
           "utility": LidarConfig(32, 10.0, -30.0, 100.0, 8192)}


class Lidar:
    def __init__(self, gpu_scene, config: LidarConfig = PRESETS["perception"], mount=rig.DEFAULT_LIDAR_MOUNT,
                 weather="clear_day", seed: int = 0, view_key: str = "lidar", view_px: tuple[int, int] | None = None):
        self.ctx = context()
        self.gpu = gpu_scene
        self.cfg = config
        self.mount = rig.Mount.of(mount)
        self.light = weather if isinstance(weather, Lighting) else lighting(weather)
        self.seed = int(seed)
        self.view_key = view_key
        from wzbench.sensors.camera import programs

        p = programs(self.ctx)
        self.prog, self.gprog = p["lidar"], p["lidar_ground"]
        n_az = max(1, int(round(config.points_per_sweep / config.channels)))
        el = np.radians(np.linspace(config.upper_fov, config.lower_fov, config.channels))
        az = np.radians(-config.horizontal_fov / 2 + (np.arange(n_az) + 0.5) * config.horizontal_fov / n_az) \
            if config.horizontal_fov < 360 else np.radians(np.arange(n_az) * 360.0 / n_az)
        self.elev, self.azim = np.meshgrid(el, az, indexing="ij")  # (channels, n_az)
        e, a = self.elev.ravel(), self.azim.ravel()
        self.dirs = np.column_stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])  # sensor frame
        # views centred at 0, 90, 180, 270 deg (only those the horizontal FOV needs)
        self.view_az = np.radians([0.0, 90.0, 180.0, 270.0])
        rel = (a[:, None] - self.view_az[None, :] + np.pi) % (2 * np.pi) - np.pi
        view = np.argmin(np.abs(rel), axis=1)
        rel = rel[np.arange(len(a)), view]
        u = np.tan(rel)
        v = np.tan(e) / np.cos(rel)
        half = math.pi / 4
        self.u0, self.u1 = -1.0, 1.0
        self.v0 = math.tan(math.radians(config.lower_fov)) / math.cos(half) - 0.01
        self.v1 = math.tan(math.radians(config.upper_fov)) / math.cos(half) + 0.01
        if view_px is None:  # pixels finer than the beam spacing (the plane fit makes the exact beam hit)
            # about 2 pixels per beam across and 1.5 up; odd width puts a pixel centre on each view's axis
            w = int(min(1025, max(33, n_az // 2 + 1))) | 1
            h = int(min(512, max(32, 1.5 * config.channels * (self.v1 - self.v0) /
                                 max(math.radians(config.upper_fov - config.lower_fov), 1e-3))))
            view_px = (w, h)
        self.vw, self.vh = view_px
        self.used_views = np.unique(view)
        col = np.clip(((u - self.u0) / (self.u1 - self.u0) * self.vw).astype(int), 0, self.vw - 1)
        row = np.clip(((self.v1 - v) / (self.v1 - self.v0) * self.vh).astype(int), 0, self.vh - 1)
        self.pix = (row * (4 * self.vw) + view * self.vw + col).astype(np.int64)
        # each pixel's own ray (sensor frame) for the silhouette fall back
        uc = self.u0 + (col + 0.5) / self.vw * (self.u1 - self.u0)
        vc = self.v1 - (row + 0.5) / self.vh * (self.v1 - self.v0)
        va = self.view_az[view]
        fwd = np.column_stack([np.cos(va), np.sin(va), np.zeros_like(va)])
        rgt = np.column_stack([-np.sin(va), np.cos(va), np.zeros_like(va)])
        pr = fwd + uc[:, None] * rgt + vc[:, None] * np.array([0.0, 0.0, 1.0])
        self.pix_dirs = pr / np.linalg.norm(pr, axis=1, keepdims=True)
        self.dirs_cols = np.ascontiguousarray(self.dirs.T)  # (3, beams): column math in sweep()
        self.pix_dirs_cols = np.ascontiguousarray(self.pix_dirs.T)
        self.pix_angle = np.arccos(np.clip(np.einsum("ij,ij->i", self.pix_dirs, self.dirs), -1.0, 1.0))
        size = (4 * self.vw, self.vh)
        self.rb_plane = self.ctx.renderbuffer(size, 4, dtype="f4")
        self.rb_tag = self.ctx.renderbuffer(size, 1, dtype="f4")
        self.zbuf = self.ctx.depth_renderbuffer(size)
        self.fbo = self.ctx.framebuffer([self.rb_plane, self.rb_tag], self.zbuf)
        self.proj = rig.frustum_projection(self.u0, self.u1, self.v0, self.v1, 0.2, config.range * 1.5)
        self.last_tags = np.zeros(0, np.uint8)

    def _cull(self, origin, view_az, yaw):
        rng = self.cfg.range
        c = math.cos(yaw + view_az)
        s = math.sin(yaw + view_az)

        def cull(xy, radius):
            d = xy - origin[:2]
            dist = np.hypot(d[:, 0], d[:, 1])
            along = d[:, 0] * c + d[:, 1] * s
            return (dist < rng + radius) & ((dist < radius + 1.0) | (along >= dist * 0.70710678 - radius - 0.5))

        return cull

    def sweep(self, ego_x: float, ego_y: float, ego_yaw: float, frame: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """One sweep: (points float32 (N, 4) x, y, z, intensity in the sensor frame, tags uint8 (N,))."""
        ctx = self.ctx
        pos, axes = self.mount.pose(ego_x, ego_y, ego_yaw)
        # a "level" sensor frame: mount yaw / pitch / roll included in axes
        prog, gprog = self.prog, self.gprog
        for p in (prog, gprog):
            p["u_rot"].write(axes.astype("f4").T.copy().tobytes())  # GLSL column-major: rows = axes
            p["u_origin"].value = tuple(float(v) for v in pos)
        self.fbo.use()
        self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.disable(ctx.CULL_FACE | ctx.BLEND)
        sensor_yaw = math.atan2(axes[0, 1], axes[0, 0])
        for k in self.used_views:
            va = float(self.view_az[k])
            vaxes = np.stack([axes[0] * math.cos(va) + axes[1] * math.sin(va),
                              -axes[0] * math.sin(va) + axes[1] * math.cos(va), axes[2]])
            vp = (self.proj @ rig.view_matrix(pos, vaxes)).T.astype("f4").tobytes()
            prog["u_vp"].write(vp)
            gprog["u_vp"].write(vp)
            ctx.viewport = (k * self.vw, 0, self.vw, self.vh)
            cull = self._cull(pos, va, sensor_yaw)
            self.gpu.draw_ground(gprog, cull)
            ctx.depth_func = "<"
            self.gpu.draw_objects(prog, (self.view_key, int(k)), cull)
        plane = np.frombuffer(self.fbo.read(components=4, attachment=0, dtype="f4"), np.float32).reshape(-1, 4)
        tagf = np.frombuffer(self.fbo.read(components=1, attachment=1, dtype="f4"), np.float32)
        tf = tagf[self.pix]
        hit = np.flatnonzero(tf > 0.5)  # beams that met a surface (integer index: one gather per array)
        nx, ny, nz, off = plane[self.pix[hit]].T.astype(np.float64)
        dx, dy, dz = self.dirs_cols[:, hit]
        qx, qy, qz = self.pix_dirs_cols[:, hit]
        dn = dx * nx + dy * ny + dz * nz
        with np.errstate(divide="ignore", invalid="ignore"):
            t_beam = off / dn
            t_pix = off / (qx * nx + qy * ny + qz * nz)
        cos_inc = np.abs(dn)
        # on one plane the beam and pixel ranges differ by about t * angle / cos(incidence); more means the beam
        # left the pixel's surface (a silhouette): keep the pixel's own point then
        allowed = 2.0 * np.abs(t_pix) * (self.pix_angle[hit] + 1e-4) / np.maximum(cos_inc, 0.02) + 0.02
        bad = ~np.isfinite(t_beam) | (t_beam <= 0) | (np.abs(t_beam - t_pix) > allowed)
        r = np.where(bad, t_pix, t_beam)
        tf = tf[hit]
        tags = tf.astype(np.int64)
        refl = tf - tags
        # weather: deterministic for (seed, frame)
        rng = np.random.default_rng([self.seed & 0x7FFFFFFF, int(frame), 7])
        lt = self.light
        u = rng.random(len(r))
        keep = (r > 0.3) & (r <= self.cfg.range) & np.isfinite(r)
        keep &= u < np.exp(-lt.lidar_k * r) * (1.0 - lt.lidar_dropout)
        if lt.lidar_jitter > 0:
            r = r + rng.normal(0.0, lt.lidar_jitter, len(r))
        inten = refl * (0.3 + 0.7 * cos_inc) * np.exp(-(ATMOSPHERE + 2 * lt.lidar_k) * r)
        kept = np.flatnonzero(keep)
        rk = r[kept]
        pts = np.empty((len(kept), 4), dtype=np.float32)
        pts[:, 0] = dx[kept] * rk
        pts[:, 1] = dy[kept] * rk
        pts[:, 2] = dz[kept] * rk
        pts[:, 3] = inten[kept]
        self.last_tags = tags[kept].astype(np.uint8)
        return pts, self.last_tags

    def release(self) -> None:
        for r in (self.fbo, self.rb_plane, self.rb_tag, self.zbuf):
            r.release()


def lidar_raster(points: np.ndarray, lidar_mount, camera_mount, width: int, height: int, fov: float) -> np.ndarray:
    """BF++ LiDAR raster: project a sweep (sensor-frame (N, >=3)) through the fixed LiDAR -> camera extrinsics and
    z-buffer it into (H, W, 3) float32: depth clip(d, 0, 60) / 60, height clip((h + 1) / 4, 0, 1) with h the
    point's height above the ground (vehicle frame z), hit mask."""
    lm, cm = rig.Mount.of(lidar_mount), rig.Mount.of(camera_mount)
    pts = np.asarray(points, dtype=np.float64)[:, :3]
    veh = pts @ lm.axes_vehicle() + np.array([lm.x, lm.y, lm.z])
    k = rig.intrinsics(width, height, fov)
    uv, z = rig.project(veh, np.array([cm.x, cm.y, cm.z]), cm.axes_vehicle(), k)
    out = np.zeros((height, width, 3), dtype=np.float32)
    ok = (z > 0.1) & np.isfinite(uv).all(axis=1)
    c = np.floor(uv[:, 0]).astype(np.int64)
    r = np.floor(uv[:, 1]).astype(np.int64)
    ok &= (c >= 0) & (c < width) & (r >= 0) & (r < height)
    if not ok.any():
        return out
    pix = r[ok] * width + c[ok]
    zz, hh = z[ok], veh[ok, 2]
    order = np.lexsort((zz, pix))  # nearest first within each pixel
    pix, zz, hh = pix[order], zz[order], hh[order]
    first = np.concatenate([[True], pix[1:] != pix[:-1]])
    flat = out.reshape(-1, 3)
    flat[pix[first], 0] = np.clip(zz[first], 0, 60) / 60.0
    flat[pix[first], 1] = np.clip((hh[first] + 1.0) / 4.0, 0, 1)
    flat[pix[first], 2] = 1.0
    return out
