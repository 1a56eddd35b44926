"""Sensor speed on one core (LP_NUM_THREADS=0: llvmpipe rasterises in the calling thread): ms per camera frame
(RGB read back, clear_day) at 192x108, 384x216 and 768x432, ms per 64-channel and 32-channel LiDAR sweep, and as
a yardstick the same 64-channel rays
cast through pymunk segment queries (2-D: each ray from the sensor to where it meets the ground or its range,
against the footprints of every device and prop) in the same run.

Scene: the catalogue layout with the most devices (the synthetic closure if no catalogue is built), the ego at
the preview pose looking into the work zone, traffic at its start positions.

    .venv/bin/python benchmarks/bench_sensors.py [--layout ID_OR_PATH] [--frames N]

Last line: ``camera_192x108_ms=.. camera_384x216_ms=.. camera_768x432_ms=.. lidar64_ms=.. lidar32_ms=..
pymunk_ratio=..`` (pymunk ms / lidar64 ms).
"""
from __future__ import annotations

import argparse
import glob
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402


def pick_layout(ref: str | None):
    from wzbench.scenarios.layout_io import load_layout
    from wzbench.sensors.preview import load
    from wzbench.sim.synthetic import closure_layout

    if ref:
        return load(ref)
    files = sorted(glob.glob(str(ROOT / "scenarios/layouts/*.json")))
    if not files:
        return closure_layout()
    return max((load_layout(f) for f in files), key=lambda lay: len(lay.devices))


def median_ms(fn, n: int, ctx=None) -> float:
    fn()
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        if ctx is not None:
            ctx.finish()
        times.append(1000 * (time.perf_counter() - t))
    return float(np.median(times))


def pymunk_rays(world, lidar, pose, reps: int = 1) -> float:
    import pymunk

    space = pymunk.Space()
    for arr in (world.devices, world.props):
        for k in range(len(arr)):
            c, s = math.cos(arr.yaw[k]), math.sin(arr.yaw[k])
            hl, hw = arr.length[k] / 2, arr.width[k] / 2
            pts = [(arr.xy[k, 0] + c * a - s * b, arr.xy[k, 1] + s * a + c * b)
                   for a, b in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))]
            space.add(pymunk.Poly(space.static_body, pts))
    for v in world.traffic:
        space.add(pymunk.Poly.create_box(space.static_body, (v.length, v.width)))
    pos, axes = lidar.mount.pose(*pose)
    dirs = lidar.dirs @ axes
    rng = lidar.cfg.range
    t_ground = np.where(dirs[:, 2] < -1e-6, -pos[2] / np.minimum(dirs[:, 2], -1e-6), rng)
    reach = np.minimum(t_ground, rng) * np.hypot(dirs[:, 0], dirs[:, 1])
    h = np.hypot(dirs[:, 0], dirs[:, 1])
    ends = pos[:2] + dirs[:, :2] / np.maximum(h, 1e-9)[:, None] * reach[:, None]
    a = (float(pos[0]), float(pos[1]))
    flt = pymunk.ShapeFilter()
    t = time.perf_counter()
    for _ in range(reps):
        for e in ends:
            space.segment_query_first(a, (float(e[0]), float(e[1])), 0.0, flt)
    return 1000 * (time.perf_counter() - t) / reps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layout", default=None)
    ap.add_argument("--frames", type=int, default=30)
    args = ap.parse_args(argv)

    from wzbench.sensors.camera import Camera
    from wzbench.sensors.gl import context, renderer_name
    from wzbench.sensors.lidar import PRESETS, Lidar
    from wzbench.sensors.preview import preview_pose
    from wzbench.sensors.rig import UTILITY_LIDAR_MOUNT
    from wzbench.sensors.scene import GPUScene, Scene
    from wzbench.sim import compile

    layout = pick_layout(args.layout)
    world = compile(layout, 0)
    pose = preview_pose(layout)
    t0 = time.perf_counter()
    ctx = context()
    t_ctx = time.perf_counter() - t0
    t0 = time.perf_counter()
    scene = Scene(layout)
    gpu = GPUScene(ctx, scene)
    t_scene = time.perf_counter() - t0

    def update():
        scene.update_from_world(world)

    print(f"renderer: {renderer_name()}, LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS')}")
    print(f"layout {layout.layout_id}: {len(layout.devices)} devices, {len(layout.props)} props, "
          f"{len(world.traffic)} traffic; context {t_ctx:.2f} s, scene build {t_scene:.2f} s, "
          f"ground triangles {len(scene.ground) // 3}")
    res = {}
    for w, h in ((192, 108), (384, 216), (768, 432)):
        cam = Camera(gpu, w, h, 90.0, weather="clear_day")
        res[f"camera_{w}x{h}_ms"] = median_ms(lambda: (update(), cam.render(*pose)), args.frames)
        for wx in ("foggy_dusk", "storm_night"):
            c2 = Camera(gpu, w, h, 90.0, weather=wx)
            print(f"  camera {w}x{h} {wx}: {median_ms(lambda: (update(), c2.render(*pose)), args.frames):.2f} ms")
        full = median_ms(lambda: cam.render(*pose, outputs=("rgb", "depth", "semantic")), args.frames)
        print(f"  camera {w}x{h} clear_day: {res[f'camera_{w}x{h}_ms']:.2f} ms (rgb), {full:.2f} ms "
              f"(rgb + depth + semantic)")
    l64 = Lidar(gpu, PRESETS["perception"])
    l32 = Lidar(gpu, PRESETS["utility"], mount=UTILITY_LIDAR_MOUNT)
    res["lidar64_ms"] = median_ms(lambda: (update(), l64.sweep(*pose)), args.frames)
    res["lidar32_ms"] = median_ms(lambda: (update(), l32.sweep(*pose)), args.frames)
    n64 = len(l64.sweep(*pose)[0])
    pm = float(np.median([pymunk_rays(world, l64, pose) for _ in range(3)]))
    print(f"  lidar64: {len(l64.dirs)} beams, {n64} returns, views {l64.vw}x{l64.vh}; pymunk 2-D segment "
          f"queries for the same beams: {pm:.1f} ms")
    res["pymunk_ratio"] = pm / res["lidar64_ms"]
    print(" ".join(f"{k}={v:.2f}" for k, v in res.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
