"""Camera + LiDAR capture for the dataset through wzbench.sensors (the paper's rig, sensors-and-control.md).

`SensorRig(layout, weather, width, height, seed).capture((x, y, yaw))` -> dict with `rgb` (H, W, 3) uint8,
`depth` (H, W) float32 z-depth (m), `lidar` (N, 4) float32 x y z intensity in the LiDAR frame, `lidar_tags`
(N,) uint8, `raster` (3, H, W) float32 and `raster_u8` (H, W, 3) uint8 (the LiDAR raster as an 8-bit image).
"""
from __future__ import annotations

from wzbench.errors import InputError


def check_sensors() -> None:
    """InputError with one line when the sensor suite (wzbench.sensors) cannot be used."""
    try:
        import wzbench.sensors  # noqa: F401
        from wzbench.sensors import Renderer  # noqa: F401
    except ImportError as exc:
        raise InputError("wzbench.sensors", "import", f"camera / LiDAR capture is not available ({exc}); "
                                                       "use --no-sensors for annotations only")


class SensorRig:  # filled in against the wzbench.sensors API
    def __init__(self, layout, weather: dict, width: int, height: int, seed: int = 0):
        check_sensors()
        raise InputError("wzbench.sensors", "api", "the sensor suite's API is not wired into wzbench.wave yet")

    def capture(self, pose):
        raise NotImplementedError

    def close(self) -> None:
        pass
