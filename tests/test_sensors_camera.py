"""Camera: projection round trip through depth, a cone at a known range, fog, night, determinism."""
from __future__ import annotations

import numpy as np
import pytest

from sim_fixtures import single_object_layout
from wzbench.scenarios.model import DEVICE_SIZES
from wzbench.sensors import semantic as S

import moderngl  # noqa: E402,F401  (a hard dependency: never skip)
from wzbench.sensors.gl import RendererUnavailable, context  # noqa: E402

try:
    context()
except RendererUnavailable as exc:  # pragma: no cover - machines without EGL
    pytest.skip(str(exc), allow_module_level=True)

from wzbench.sensors.camera import Camera  # noqa: E402
from wzbench.sensors.scene import GPUScene, Scene  # noqa: E402
from wzbench.sim import compile  # noqa: E402

EGO = (20.0, 9.0, 0.0)  # in the right lane of the synthetic road, heading +x
CONE_X, CONE_Y = 40.0, 9.0


def cone_radius(z: float) -> float:
    h = DEVICE_SIZES["traffic_cone"][0]
    return 0.16 + (0.035 - 0.16) * (z - 0.03) / (h - 0.03)


@pytest.fixture(scope="module")
def gpu():
    lay = single_object_layout("traffic_cone", CONE_X, CONE_Y)
    world = compile(lay, 0, traffic=False)
    scene = Scene(lay)
    scene.update_from_world(world)
    return GPUScene(context(), scene)


def test_projection_round_trip_through_depth(gpu):
    cam = Camera(gpu, 384, 216, 90.0)
    out = cam.render(*EGO, outputs=("depth", "semantic"))
    pts = np.array([[30.0, 7.5, 0.0], [26.0, 10.5, 0.0], [45.0, 8.0, 0.0]])
    uv, z = cam.project(pts)
    assert np.allclose(cam.k, [[192, 0, 192], [0, 192, 108], [0, 0, 1]])
    for p, (u, v), zz in zip(pts, uv, z):
        c, r = int(u), int(v)
        assert 0 <= c < 384 and 0 <= r < 216
        back = cam.unproject([[c + 0.5, r + 0.5]], [out["depth"][r, c]])[0]
        assert np.hypot(*(back[:2] - p[:2])) < 0.05 * zz + 0.05  # within the pixel footprint
        assert abs(back[2]) < 0.01  # back on the road plane
        assert out["semantic"][r, c] in (S.ROAD, S.MARKING)
    # pixel centres: exact inverse
    uv2, z2 = cam.project(cam.unproject(uv, z))
    assert np.allclose(uv2, uv) and np.allclose(z2, z)


def test_cone_at_known_range_in_depth_and_semantic(gpu):
    cam = Camera(gpu, 768, 432, 90.0)
    out = cam.render(*EGO, outputs=("rgb", "depth", "semantic"))
    z = 0.4
    front = np.array([[CONE_X - cone_radius(z), CONE_Y, z]])
    (u, v), = cam.project(front)[0]
    c, r = int(u), int(v)
    expected = cam.project(front)[1][0]
    assert out["semantic"][r, c] == S.DEVICE_IDS["traffic_cone"]
    assert abs(out["depth"][r, c] - expected) < 0.05
    assert out["rgb"].shape == (432, 768, 4) and out["rgb"].dtype == np.uint8
    assert (out["semantic"] == 0).any() and out["depth"].max() == pytest.approx(1000.0)


def _contrast(gpu, fog):
    w = dict(cloudiness=10, precipitation=0, precipitation_deposits=0, wetness=0, wind_intensity=0,
             sun_azimuth_angle=-1, sun_altitude_angle=45, fog_density=fog)
    cam = Camera(gpu, 384, 216, 90.0, mount=(1.6, 0, 1.7, 0, 0, 0), weather=w)
    out = cam.render(-10.0, 9.0, 0.0, outputs=("rgb", "semantic"))  # the cone ~48 m ahead
    rgb = out["rgb"][..., :3].astype(float)
    cone = out["semantic"] == S.DEVICE_IDS["traffic_cone"]
    rows = np.flatnonzero(cone.any(axis=1))
    road = (out["semantic"] == S.ROAD)
    road[:rows.min()] = False
    road[rows.max() + 3:] = False
    return np.abs(rgb[cone].mean(axis=0) - rgb[road].mean(axis=0)).sum()


def test_fog_lowers_far_contrast_monotonically(gpu):
    c = [_contrast(gpu, f) for f in (0, 10, 30, 60, 90)]
    assert all(a > b for a, b in zip(c, c[1:])), c
    assert c[-1] < 0.3 * c[0]


def test_night_darker_except_headlight_cone(gpu):
    night = dict(cloudiness=10, precipitation=0, precipitation_deposits=0, wetness=0, wind_intensity=0,
                 sun_azimuth_angle=-1, sun_altitude_angle=-25, fog_density=2)
    day = Camera(gpu, 384, 216, weather="clear_day").render(*EGO, outputs=("rgb",))["rgb"][..., :3].astype(float)
    cam = Camera(gpu, 384, 216, weather=night)
    on = cam.render(*EGO, outputs=("rgb", "semantic"))
    off = cam.render(*EGO, outputs=("rgb",), headlights_on=False)["rgb"][..., :3].astype(float)
    on_rgb = on["rgb"][..., :3].astype(float)
    assert on_rgb.mean() < 0.5 * day.mean()
    lit = on_rgb.sum(axis=2) > off.sum(axis=2) + 3  # where the headlights add light
    assert lit.any()
    # the lit region lies ahead of the car in the lower image; outside it headlights change nothing
    rows, cols = np.nonzero(lit)
    assert rows.mean() > 216 * 0.5 and abs(cols.mean() - 192) < 60
    assert np.abs(on_rgb[~lit] - off[~lit]).max() <= 3
    # the retroreflective cone bands shine in the beam: brighter than the road around them
    cone = on["semantic"] == S.DEVICE_IDS["traffic_cone"]
    assert on_rgb[cone].max() > 2 * on_rgb[on["semantic"] == S.ROAD].mean()


def test_identical_seeds_identical_images(gpu):
    a = Camera(gpu, 192, 108, weather="storm_night", seed=5).render(*EGO, frame=12)["rgb"].copy()
    b = Camera(gpu, 192, 108, weather="storm_night", seed=5).render(*EGO, frame=12)["rgb"].copy()
    c = Camera(gpu, 192, 108, weather="storm_night", seed=6).render(*EGO, frame=12)["rgb"].copy()
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)  # rain streaks and noise follow the seed


def test_missing_gl_is_one_line(monkeypatch):
    import moderngl

    from wzbench.sensors import gl

    monkeypatch.setattr(gl, "_CTX", None)

    def boom(**kw):
        raise Exception("eglGetDisplay failed\nmore")

    monkeypatch.setattr(moderngl, "create_standalone_context", boom)
    monkeypatch.setattr(gl, "_missing_library", lambda: "libegl1 (and libegl-mesa0)")
    with pytest.raises(RendererUnavailable) as exc:
        gl.context()
    assert "\n" not in str(exc.value) and "libegl1" in str(exc.value)


def test_indexed_meshes_draw_the_same_triangles():
    """Each mesh is uploaded as its distinct vertices plus indices: the index list rebuilds the triangle list bit
    for bit, with fewer vertices to shade."""
    from wzbench.sensors import meshes as MS
    from wzbench.sensors.scene import indexed_mesh

    for kind, make in {**MS.DEVICE_MESHES, **MS.PROP_MESHES}.items():
        mesh = make()
        verts, index = indexed_mesh(mesh)
        assert index.dtype == np.uint32 and len(index) == len(mesh), kind
        assert np.array_equal(verts[index], mesh), kind
        assert len(verts) < len(mesh), kind
        assert len(np.unique(verts, axis=0)) == len(verts), kind


def test_an_arrow_board_is_seen_with_its_own_id_by_camera_and_lidar():
    from wzbench.sensors.lidar import PRESETS, Lidar

    lay = single_object_layout("arrow_board", CONE_X, CONE_Y)
    world = compile(lay, 0, traffic=False)
    scene = Scene(lay)
    scene.update_from_world(world)
    gpu = GPUScene(context(), scene)
    sem = Camera(gpu, 384, 216, 90.0).render(*EGO, outputs=("semantic",))["semantic"]
    assert (sem == S.ARROW_BOARD).sum() > 200 and S.NAMES[S.ARROW_BOARD] == "arrow_board"
    _pts, tags = Lidar(gpu, PRESETS["perception"]).sweep(*EGO)
    assert (tags == S.ARROW_BOARD).sum() >= 5
