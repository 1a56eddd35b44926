"""`wzbench sensors preview`: camera / depth / semantic PNGs, LiDAR bird's-eye views (by height, by semantic tag),
the LiDAR range image (wzbench.sensors.lidar_view) and the LiDAR raster for one layout and weather, from a pose
on the route looking into the work zone. `--time` lets the traffic drive first (the ego stands at its start
meanwhile), `--speed` gives the ego a speed at the pose: the physical camera's motion blur, drop flux, spray,
traffic lamps and glare (docs/weather.md) then show as in a run."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from wzbench import geometry as G
from wzbench.errors import InputError
from wzbench.sensors import semantic

LAYOUT_DIR = Path("scenarios/layouts")


def load(layout_ref: str):
    from wzbench.scenarios.layout_io import layout_path, load_layout

    p = Path(layout_ref)
    if not p.suffix:
        p = layout_path(layout_ref, LAYOUT_DIR, "--layout", layout_ref)
    if not p.is_file():
        known = sorted(q.stem for q in LAYOUT_DIR.glob("*.json"))[:4]
        raise InputError("--layout", layout_ref, f"no layout file {p} (ids like {', '.join(known)}, ...)")
    return load_layout(p)


def preview_pose(layout, before: float = 30.0) -> tuple[float, float, float]:
    """A route pose `before` metres ahead of the route point nearest to the first work-zone device."""
    route = G.as_points(layout.route.waypoints)
    if layout.devices:
        dev = np.array([[d.x, d.y] for d in layout.devices])
        dist = np.hypot(route[:, None, 0] - dev[None, :, 0], route[:, None, 1] - dev[None, :, 1]).min(axis=1)
        i = int(np.flatnonzero(dist <= dist.min() + 2.0)[0])
    else:
        i = len(route) // 2
    s = G.cumulative_length(route)
    j = int(np.searchsorted(s, max(0.0, s[i] - before)))
    j = min(j, len(route) - 2)
    d = route[j + 1] - route[j]
    return float(route[j, 0]), float(route[j, 1]), math.atan2(d[1], d[0])


def depth_png(depth: np.ndarray) -> np.ndarray:
    d = np.clip(np.log(np.maximum(depth, 0.5)) / np.log(200.0), 0, 1)
    g = (255 * (1 - d)).astype(np.uint8)
    return np.stack([g, g, g], axis=-1)


def preview_world(layout, weather: str, seed: int, time_s: float = 0.0, speed: float = 0.0):
    """The world at the preview pose after `time_s` seconds of traffic (the ego braking at its start until
    then), the ego moving at `speed` m/s straight ahead (the renderer takes the speed; no tick runs at it)."""
    from wzbench.clock import DT
    from wzbench.control import Control
    from wzbench.sim import compile

    world = compile(layout, seed, weather=weather if weather in ("clear_day", "foggy_dusk", "storm_night")
                    else "clear_day")
    for _ in range(int(round(time_s / DT))):
        world.step(Control(throttle=0.0, steer=0.0, brake=1.0))
    world.ego.x, world.ego.y, world.ego.yaw = preview_pose(layout)
    world.ego.speed, world.ego.steer_angle = float(speed), 0.0
    return world


def run_preview(layout_ref: str, weather: str, out: str | Path, width: int = 768, height: int = 432,
                seed: int = 0, weather_model: str = "carla", time_s: float = 0.0, speed: float = 0.0) -> list[Path]:
    from PIL import Image

    from wzbench.api.sensors import CAMERA, LIDAR, SensorSpec
    from wzbench.sensors.renderer import Renderer
    from wzbench.sensors.weather import weather_params
    from wzbench.sim.tyres import WEATHER_MODELS

    if weather_model not in WEATHER_MODELS:
        raise InputError("--weather-model", str(weather_model), f"unknown value (allowed: {', '.join(WEATHER_MODELS)})")
    for name, v in (("--time", time_s), ("--speed", speed)):
        if not 0.0 <= v <= 600.0:
            raise InputError(name, str(v), "must be in 0..600")
    layout = load(layout_ref)
    weather_params(weather)  # validates the id
    world = preview_world(layout, weather, seed, time_s, speed)
    specs = [SensorSpec(CAMERA, "front", 1.6, 0.0, 1.7, pitch=-15.0, width=width, height=height, fov=90.0,
                        params={"outputs": ["rgb", "depth", "semantic"]}),
             SensorSpec(LIDAR, "lidar", 1.6, 0.0, 1.7, params={"preset": "perception", "semantic": True,
                                                                "raster_camera": "front"})]
    r = Renderer(specs, layout, weather=weather, seed=seed, model=weather_model)
    data = r.render(world)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cam, lid = data["front"], data["lidar"]
    files = {"camera.png": cam["rgb"][..., [2, 1, 0]], "depth.png": depth_png(cam["depth"]),
             "semantic.png": semantic.colourise(cam["semantic"]),
             "lidar_raster.png": (lid["raster"] * 255).astype(np.uint8)}
    paths = []
    for name, img in files.items():
        p = out / name
        Image.fromarray(np.ascontiguousarray(img)).save(p)
        paths.append(p)
    from wzbench.sensors.lidar import PRESETS
    from wzbench.sensors.lidar_view import bev_picture, range_picture

    cfg, z = PRESETS["perception"], specs[1].z  # the preview LiDAR: perception preset, mounted z m up
    paths += [bev_picture(lid["points"], lid["tags"], out / "lidar_bev.png", "height", mount_z=z),
              bev_picture(lid["points"], lid["tags"], out / "lidar_bev_semantic.png", "tag", mount_z=z),
              range_picture(lid["points"], out / "lidar_range.png", cfg.channels, cfg.upper_fov, cfg.lower_fov,
                            cfg.range, max(1, round(cfg.points_per_sweep / cfg.channels)))]
    return paths


def add_parser(subparsers) -> None:
    sp = subparsers.add_parser("sensors", help="camera / LiDAR sensor tools")
    sub = sp.add_subparsers(dest="sensors_cmd", required=True)
    p = sub.add_parser("preview", help="render camera, depth, semantic, LiDAR BEV and raster PNGs for a layout")
    p.add_argument("--layout", required=True, help="layout id (scenarios/layouts/<id>.json) or a JSON path")
    p.add_argument("--weather", default="clear_day", help="clear_day | foggy_dusk | storm_night | a dataset "
                                                          "condition such as dusk_heavy_rain")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--width", type=int, default=768)
    p.add_argument("--height", type=int, default=432)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--weather-model", default="carla", help="carla (default, wzbench-v2) | physical "
                                                            "(docs/weather.md)")
    p.add_argument("--time", type=float, default=0.0,
                   help="seconds the traffic drives before the frame, the ego standing at its start (default 0)")
    p.add_argument("--speed", type=float, default=0.0,
                   help="the ego's speed at the pose, m/s: the physical camera's motion blur and drops (default 0)")
    p.set_defaults(func=cmd_preview)


def cmd_preview(args) -> int:
    import sys

    from wzbench.sensors.gl import RendererUnavailable

    try:
        paths = run_preview(args.layout, args.weather, args.out, args.width, args.height, args.seed,
                            args.weather_model, args.time, args.speed)
    except RendererUnavailable as exc:
        print(f"wzbench: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {len(paths)} files to {args.out}: {', '.join(p.name for p in paths)}")
    return 0
