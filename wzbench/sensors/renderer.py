"""Renderer: the camera / LiDAR sensors an agent declared, on one shared scene, rendered on demand.

``Renderer(specs, layout, weather, seed, model="carla").render(world) -> {sensor id: data}`` (the contract
wzbench.runner.observe uses; `model` is the weather model, docs/weather.md). Data per sensor:

* camera (``sensor.camera.rgb``): (H, W, 4) uint8 BGRA (CARLA leaderboard layout). With
  ``params={"outputs": ["rgb", "depth", "semantic"]}`` (any subset) a dict of those arrays instead.
* LiDAR (``sensor.lidar.ray_cast``): float32 (N, 4) x, y, z, intensity in the sensor frame. With
  ``params={"semantic": True}`` and / or ``{"raster_camera": "<camera id>"}`` a dict {"points", "tags",
  "raster"}. ``params`` may hold ``preset`` ("perception" 64 ch / "utility" 32 ch) and CARLA-style keys.
"""
from __future__ import annotations

import numpy as np

from wzbench.api.sensors import CAMERA, LIDAR, SensorError, SensorSpec
from wzbench.sensors import rig
from wzbench.sensors.camera import OUTPUTS, Camera
from wzbench.sensors.gl import context
from wzbench.sensors.lidar import Lidar, LidarConfig, lidar_raster
from wzbench.sensors.scene import GPUScene, Scene
from wzbench.sensors.weather import Weather, as_lighting


def _mount(spec: SensorSpec, default) -> rig.Mount:
    vals = (spec.x, spec.y, spec.z, spec.roll, spec.pitch, spec.yaw)
    return rig.Mount(*default) if not any(vals) else rig.Mount(*map(float, vals))


class Renderer:
    def __init__(self, specs, layout, weather: Weather = "clear_day", seed: int = 0, model: str = "carla"):
        """`model`: the weather model (`carla`, wzbench-v2's sensors; `physical`, docs/weather.md)."""
        self.specs = [SensorSpec.from_any(s) for s in specs]
        self.ctx = context()
        self.scene = Scene(layout)
        self.gpu = GPUScene(self.ctx, self.scene)
        self.light = as_lighting(weather, model)
        self.seed = int(seed)
        self.cameras: dict[str, tuple[Camera, tuple, SensorSpec]] = {}
        self.lidars: dict[str, tuple[Lidar, SensorSpec]] = {}
        for k, s in enumerate(self.specs):
            if s.type == CAMERA:
                outputs = tuple(s.params.get("outputs", ("rgb",)))
                bad = [o for o in outputs if o not in OUTPUTS]
                if bad or not outputs:
                    raise SensorError(f"sensor {s.id!r}: outputs must be a subset of {', '.join(OUTPUTS)}")
                cam = Camera(self.gpu, s.width or 384, s.height or 216, s.fov or 90.0,
                             _mount(s, rig.DEFAULT_CAMERA_MOUNT), self.light, self.seed + 7919 * k,
                             view_key=f"cam:{s.id}")
                self.cameras[s.id] = (cam, outputs, s)
            elif s.type == LIDAR:
                try:
                    cfg = LidarConfig.from_params(s.params)
                except (TypeError, ValueError) as exc:
                    raise SensorError(f"sensor {s.id!r}: {exc}") from None
                default = rig.UTILITY_LIDAR_MOUNT if s.params.get("preset") == "utility" else rig.DEFAULT_LIDAR_MOUNT
                self.lidars[s.id] = (Lidar(self.gpu, cfg, _mount(s, default), self.light, self.seed + 7919 * k,
                                           view_key=f"lidar:{s.id}"), s)
        for lid, (_, s) in self.lidars.items():
            cam_id = s.params.get("raster_camera")
            if cam_id is not None and cam_id not in self.cameras:
                raise SensorError(f"sensor {lid!r}: raster_camera {cam_id!r} is not a camera of this agent")

    def render(self, world, frame: int | None = None) -> dict:
        frame = world.tick if frame is None else int(frame)
        self.scene.update_from_world(world)
        e = world.ego
        out: dict = {}
        motion = {}
        if self.light.model == "physical":  # motion blur and the windscreen's drop flux (weather_effects)
            from wzbench.sim.vehicle import yaw_rate

            speed = float(e.speed)
            motion = dict(speed=speed, yaw_rate=yaw_rate(speed, float(e.steer_angle)))
        for sid, (cam, outputs, _s) in self.cameras.items():
            res = cam.render(e.x, e.y, e.yaw, frame=frame, outputs=outputs, **motion)
            out[sid] = res["rgb"] if outputs == ("rgb",) else res
        for sid, (lid, s) in self.lidars.items():
            pts, tags = lid.sweep(e.x, e.y, e.yaw, frame=frame)
            cam_id = s.params.get("raster_camera")
            if s.params.get("semantic") or cam_id is not None:
                d = {"points": pts, "tags": tags}
                if cam_id is not None:
                    cam = self.cameras[cam_id][0]
                    d["raster"] = lidar_raster(pts, lid.mount, cam.mount, cam.width, cam.height, cam.fov)
                out[sid] = d
            else:
                out[sid] = pts
        return out

    def release(self) -> None:
        for cam, _, _ in self.cameras.values():
            cam.release()
        for lid, _ in self.lidars.values():
            lid.release()
        self.gpu.release()
        self.cameras, self.lidars = {}, {}


def raster_for(points: np.ndarray, lidar_spec, camera_spec) -> np.ndarray:
    """The BF++ LiDAR raster for an agent's own LiDAR and camera specs (SensorSpec or dicts)."""
    ls, cs = SensorSpec.from_any(lidar_spec), SensorSpec.from_any(camera_spec)
    lm = _mount(ls, rig.UTILITY_LIDAR_MOUNT if ls.params.get("preset") == "utility" else rig.DEFAULT_LIDAR_MOUNT)
    return lidar_raster(points, lm, _mount(cs, rig.DEFAULT_CAMERA_MOUNT), cs.width or 768, cs.height or 432,
                        cs.fov or 90.0)
