"""Ground cells: every triangle lies inside its cell's bound; the camera's per-view ground culling draws the same
pixels as drawing the whole ground, and the LiDAR's object culling the same beams as drawing every object."""
from __future__ import annotations

import numpy as np
import pytest

from wzbench import geometry as G
from wzbench.sensors.gl import RendererUnavailable, context

try:
    context()
except RendererUnavailable as exc:  # pragma: no cover - machines without EGL
    pytest.skip(str(exc), allow_module_level=True)

from wzbench.sensors.camera import Camera  # noqa: E402
from wzbench.sensors.lidar import PRESETS, Lidar  # noqa: E402
from wzbench.sensors.preview import load  # noqa: E402
from wzbench.sensors.scene import GPUScene, Scene  # noqa: E402
from wzbench.sim import compile  # noqa: E402

LAYOUT = "town10_fork_01"  # curves and a split: cells of many shapes


@pytest.fixture(scope="module")
def setup():
    layout = load(LAYOUT)
    scene = Scene(layout)
    scene.update_from_world(compile(layout, 0))
    wp = G.as_points(layout.route.waypoints)
    poses = []
    for k in np.linspace(0, len(wp) - 2, 5).astype(int):
        d = wp[k + 1] - wp[k]
        poses.append((float(wp[k, 0]), float(wp[k, 1]), float(np.arctan2(d[1], d[0]))))
    return scene, GPUScene(context(), scene), poses


def test_cells_cover_their_triangles_and_every_triangle_once(setup):
    scene, _, _ = setup
    seen = 0
    for (first, n), ch in zip(scene.ground_spans, scene.ground_chunks):
        assert ch.count.sum() == n and (ch.count % 3 == 0).all()
        seen += n
        for f, c, xy, r in zip(ch.first, ch.count, ch.xy, ch.radius):
            assert first <= f and f + c <= first + n
            v = scene.ground[f:f + c, 0:2]
            assert np.hypot(*(v - xy).T).max() <= r + 1e-3
    assert seen == len(scene.ground)


def _whole_ground(gpu, monkeypatch):
    draw = gpu.draw_ground
    monkeypatch.setattr(gpu, "draw_ground", lambda prog, cull=None: draw(prog, None))


def test_camera_culling_changes_no_pixel(setup, monkeypatch):
    _, gpu, poses = setup
    cam = Camera(gpu, 192, 108, 90.0, weather="foggy_dusk")
    culled = [cam.render(*p, outputs=("rgb", "depth", "semantic")) for p in poses]
    _whole_ground(gpu, monkeypatch)
    for p, a in zip(poses, culled):
        b = cam.render(*p, outputs=("rgb", "depth", "semantic"))
        for k in a:
            assert np.array_equal(a[k], b[k]), k


def test_lidar_culling_changes_no_beam(setup, monkeypatch):
    """The LiDAR draws only objects (its ground is analytic): per-view object culling against drawing every
    instance in every view."""
    _, gpu, poses = setup
    lidar = Lidar(gpu, PRESETS["perception"])
    culled = [lidar.sweep(*p, frame=i) for i, p in enumerate(poses)]
    views = lidar.used_views

    def cull_nothing(origin, yaw):
        return lambda xy, radius: (np.repeat(views, len(xy)), np.tile(np.arange(len(xy)), len(views)))

    monkeypatch.setattr(lidar, "_cull_views", cull_nothing)
    assert sum(int((t >= 5).sum()) for _, t in culled) > 50  # the poses see objects
    for i, (p, (pts, tags)) in enumerate(zip(poses, culled)):
        pts2, tags2 = lidar.sweep(*p, frame=i)
        assert np.array_equal(pts, pts2) and np.array_equal(tags, tags2)
