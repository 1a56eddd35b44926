"""wzbench.sensors: OpenGL (moderngl, headless EGL) camera and LiDAR with weather, built from a World's layout.

    from wzbench.sensors import Renderer
    r = Renderer([SensorSpec(CAMERA, "front", 1.6, 0, 1.7, pitch=-15, width=768, height=432, fov=90)],
                 layout, weather="storm_night", seed=0)
    data = r.render(world)          # {"front": (432, 768, 4) uint8 BGRA}

Lower level: Scene / GPUScene (geometry), Camera (rgb / depth / semantic), Lidar (+ lidar_raster),
weather (lighting, dataset_weather, DATASET_CONDITIONS), rig (mounts, intrinsics, project / unproject),
semantic (ids, palette). See docs/sensors.md.
"""
from wzbench.sensors.gl import RendererUnavailable, context
from wzbench.sensors.renderer import Renderer, raster_for

__all__ = ["Renderer", "RendererUnavailable", "context", "raster_for"]


def __getattr__(name):  # lazy access to the submodules' main classes
    if name in ("Camera",):
        from wzbench.sensors.camera import Camera
        return Camera
    if name in ("Lidar", "LidarConfig", "PRESETS", "lidar_raster"):
        from wzbench.sensors import lidar
        return getattr(lidar, name)
    if name in ("Scene", "GPUScene"):
        from wzbench.sensors import scene
        return getattr(scene, name)
    if name in ("lighting", "dataset_weather", "DATASET_CONDITIONS", "weather_params"):
        from wzbench.sensors import weather
        return getattr(weather, name)
    raise AttributeError(name)
