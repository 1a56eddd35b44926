"""Camera + LiDAR capture for the dataset through wzbench.sensors (the paper's rig, docs/sensors.md).

`SensorRig(layout, weather, width, height, seed).capture((x, y, yaw), frame, speed, yaw_rate, traffic)` -> dict
with `rgb` (H, W, 3) uint8, `depth` (H, W) float32 planar z-depth (m), and, when the sensor suite provides a
LiDAR, `lidar` (N, 4) float32 x y z intensity in the LiDAR frame (mount (1.6, 0, 1.7), level), `lidar_tags` (N,)
uint8, `raster_u8` (H, W, 3) uint8 (the LiDAR raster: depth clip(d,0,60)/60, height clip((h+1)/4,0,1), hit mask,
as 8-bit channels).

Built on the suite's scene / camera classes (wzbench.sensors.scene, wzbench.sensors.camera); one GL context
per worker process (LP_NUM_THREADS=0). The ego's speed and yaw rate and the frame's traffic reach the camera as
in a run (wzbench.sensors.renderer), so under `physical` a frame has the closed loop's weather effects.
"""
from __future__ import annotations

import numpy as np

from wzbench.errors import InputError
from wzbench.pinhole import PinholeCamera


def check_sensors() -> None:
    """InputError with one line when the sensor suite (wzbench.sensors) cannot be used."""
    try:
        from wzbench.sensors.camera import Camera  # noqa: F401
        from wzbench.sensors.gl import context
        from wzbench.sensors.scene import GPUScene, Scene  # noqa: F401
    except ImportError as exc:
        raise InputError("wzbench.sensors", "import", f"camera capture is not available ({exc}); "
                                                       "use --no-sensors for annotations only")
    try:
        context()
    except Exception as exc:  # RendererUnavailable: one line naming the missing package
        raise InputError("wzbench.sensors", "OpenGL", str(exc).splitlines()[0])


class SensorRig:
    def __init__(self, layout, weather: dict, width: int, height: int, seed: int = 0, model: str = "carla"):
        """`model`: the weather model the sensors render under (wzbench.sim.tyres.WEATHER_MODELS), as in a run."""
        check_sensors()
        from wzbench.sensors.camera import Camera
        from wzbench.sensors.gl import context
        from wzbench.sensors.scene import GPUScene, Scene

        self.scene = Scene(layout)
        devs, props = _arrays(layout)
        self.scene.update(devs, props, [])
        self._traffic: tuple = ()
        self.gpu = GPUScene(context(), self.scene)
        self.camera = Camera(self.gpu, width, height, 90.0, weather=weather, seed=seed, view_key="wave", model=model)
        self.pinhole = PinholeCamera(width, height)
        self.lidar = None
        self._raster = None
        try:  # the suite's perception LiDAR (64 ch, +10/-30 deg, 100 m, ~16k points)
            from wzbench.sensors.lidar import Lidar, lidar_raster as suite_raster

            self.lidar = Lidar(self.gpu, weather=weather, seed=seed, view_key="wave_lidar", model=model)
            self._raster = suite_raster
        except ImportError:
            self.lidar = None

    def capture(self, pose, frame: int = 0, speed: float = 0.0, yaw_rate: float = 0.0, traffic=()) -> dict:
        """`speed` (m/s) and `yaw_rate` (rad/s) of the ego and the `traffic` in the frame (objects with
        vehicle_id, x, y, yaw, speed, length, width: wzbench.wave.replay.TrafficCar, or a world's vehicles)."""
        x, y, yaw = pose
        self._show_traffic(traffic)
        out = self.camera.render(x, y, yaw, frame, outputs=("rgb", "depth"), speed=speed, yaw_rate=yaw_rate)
        res = {"rgb": np.ascontiguousarray(out["rgb"][..., [2, 1, 0]]), "depth": out["depth"]}
        if self.lidar is not None:
            from wzbench.sensors import rig

            pts, tags = self.lidar.sweep(x, y, yaw, frame)
            res["lidar"] = np.asarray(pts, np.float32)  # sensor frame (mount 1.6, 0, 1.7, level)
            res["lidar_tags"] = np.asarray(tags, np.uint8)
            r = self._raster(pts, rig.DEFAULT_LIDAR_MOUNT, rig.DEFAULT_CAMERA_MOUNT, self.pinhole.width,
                             self.pinhole.height, 90.0)
            res["raster_u8"] = np.ascontiguousarray((r * 255 + 0.5).astype(np.uint8))
        return res

    def _show_traffic(self, traffic) -> None:
        """Put `traffic` in the scene (camera and LiDAR); the devices and props keep the layout's places."""
        traffic = tuple(traffic)
        if traffic != self._traffic:
            self.scene.update(traffic=traffic)
            self._traffic = traffic

    def close(self) -> None:
        for obj in (self.camera, self.lidar, self.gpu):
            try:
                obj.release()
            except Exception:  # noqa: BLE001
                pass


def _arrays(layout):
    import math
    from types import SimpleNamespace

    def cols(items):
        xy = np.array([[o.x, o.y] for o in items], float).reshape(-1, 2)
        yaw = np.array([math.radians(o.yaw_deg) for o in items], float)
        return SimpleNamespace(xy=xy, yaw=yaw, knocked=np.zeros(len(items)))

    return cols(layout.devices), cols(layout.props)
