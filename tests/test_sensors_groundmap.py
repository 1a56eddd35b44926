"""Ground semantics against the layout's lane geometry (inside a lane: road or shoulder by its kind; far from every
lane: off-road): the LiDAR's top-down tag map, every LiDAR ground return (whose range is exact), and the camera's
ground pixels (the off-road ground once won the depth test over the lanes near the camera in a quarter of the
frames)."""
from __future__ import annotations

import numpy as np
import pytest

from wzbench import geometry as G
from wzbench.sensors.gl import RendererUnavailable, context

try:
    context()
except RendererUnavailable as exc:  # pragma: no cover - machines without EGL
    pytest.skip(str(exc), allow_module_level=True)

from wzbench.sensors import rig  # noqa: E402
from wzbench.sensors import semantic as S  # noqa: E402
from wzbench.sensors.camera import Camera  # noqa: E402
from wzbench.sensors.groundmap import GroundTagMap  # noqa: E402
from wzbench.sensors.lidar import PRESETS, Lidar  # noqa: E402
from wzbench.sensors.preview import load, preview_pose  # noqa: E402
from wzbench.sensors.rig import UTILITY_LIDAR_MOUNT  # noqa: E402
from wzbench.sensors.scene import GPUScene, Scene  # noqa: E402
from wzbench.sim import compile  # noqa: E402

MARGIN = 0.3  # m kept clear of lane edges (markings, overlaps) and ends


def _setup(layout_id):
    layout = load(layout_id)
    scene = Scene(layout)
    scene.update_from_world(compile(layout, 0))
    return layout, GPUScene(context(), scene)


@pytest.fixture(scope="module")
def fork():
    return _setup("town10_fork_01")  # curves and a split


def expected_tags(layout, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(tag, decided): the lane geometry's class where it is unambiguous: well inside exactly one lane and near no
    other (road / shoulder by the lane's kind), or well away from every lane (off-road)."""
    n = len(xy)
    inside = np.zeros(n, int)
    near = np.zeros(n, int)
    tag = np.full(n, S.OFFROAD)
    for ln in layout.road.lanes:
        c = G.as_points(ln.centre)
        if len(c) < 2:
            continue
        dist, s, _, _ = G.project_points(c, xy)
        hw = ln.width / 2
        length = G.cumulative_length(c)[-1]
        ins = (dist <= hw - MARGIN) & (s > MARGIN) & (s < length - MARGIN)
        inside += ins
        near += dist <= hw + MARGIN
        tag[ins] = S.SHOULDER if ln.kind == "shoulder" else S.ROAD
    decided = ((inside == 1) & (near == 1)) | (near == 0)
    return tag, decided


def test_tag_map_matches_lane_geometry(fork):
    layout, gpu = fork
    wp = G.as_points(layout.route.waypoints)
    rng = np.random.default_rng(0)
    lo, hi = wp.min(axis=0) - 15, wp.max(axis=0) + 15
    xy = rng.uniform(lo, hi, size=(4000, 2))
    want, decided = expected_tags(layout, xy)
    got = GroundTagMap.of(gpu).lookup(xy[:, 0], xy[:, 1])
    assert decided.sum() > 2000 and (want[decided] == S.ROAD).sum() > 200 and (want[decided] == S.OFFROAD).sum() > 200
    assert np.array_equal(got[decided], want[decided])
    assert set(np.unique(got)) <= {S.ROAD, S.MARKING, S.SHOULDER, S.OFFROAD}


@pytest.mark.parametrize("layout_id, preset", [("town10_fork_01", "perception"),
                                               ("town04_lane_closure_merge_02", "utility")])
def test_ground_returns_tagged_by_the_lane_geometry(fork, layout_id, preset):
    layout, gpu = fork if layout_id == fork[0].layout_id else _setup(layout_id)
    mount = UTILITY_LIDAR_MOUNT if preset == "utility" else (1.6, 0.0, 1.7)
    lidar = Lidar(gpu, PRESETS[preset], mount=mount)
    x, y, yaw = preview_pose(layout)
    checked = 0
    for k, (dx, dyaw) in enumerate([(0.0, 0.0), (21.0, 0.15), (35.0, -0.3)]):
        pose = (x + dx * np.cos(yaw), y + dx * np.sin(yaw), yaw + dyaw)
        pts, tags = lidar.sweep(*pose, frame=k)
        pos, axes = lidar.mount.pose(*pose)
        world = pos + pts[:, :3].astype(np.float64) @ axes
        ground = np.flatnonzero(tags <= S.OFFROAD)
        assert np.abs(world[ground, 2]).max() < 2e-3  # exact z = 0 hits (float32 sensor-frame points)
        ground = ground[::3]  # the geometry check is O(points x lane vertices)
        want, decided = expected_tags(layout, world[ground, :2])
        assert np.array_equal(tags[ground][decided], want[decided])
        checked += decided.sum()
    assert checked > 5000


@pytest.mark.parametrize("layout_id, dx, dyaw", [("town04_lane_closure_merge_02", 0.0, 0.0),
                                                 ("town10_fork_01", 21.0, 0.9)])
def test_camera_ground_pixels_tagged_by_the_lane_geometry(layout_id, dx, dyaw):
    layout, gpu = _setup(layout_id)
    cam = Camera(gpu, 192, 108, 90.0)
    x, y, yaw = preview_pose(layout)
    pose = (x + dx * np.cos(yaw), y + dx * np.sin(yaw), yaw + dyaw)
    out = cam.render(*pose, outputs=("depth", "semantic"))
    sem, depth = out["semantic"], out["depth"]
    rows, cols = np.nonzero((sem >= S.ROAD) & (sem <= S.OFFROAD) & (depth < 60))
    pos, axes = cam.pose(*pose)
    world = rig.unproject(np.column_stack([cols + 0.5, rows + 0.5]), depth[rows, cols], pos, axes,
                          rig.intrinsics(192, 108, 90.0))[::4]
    assert np.abs(world[:, 2]).max() < 0.01
    want, decided = expected_tags(layout, world[:, :2])
    assert decided.sum() > 1500
    assert np.array_equal(sem[rows, cols][::4][decided], want[decided])
