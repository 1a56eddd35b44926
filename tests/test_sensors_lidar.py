"""LiDAR: a cone at a known range with the right tag, exact ground, weather loss, determinism, raster; the
Renderer through the runner's Observer; the dataset weather mapping; the preview command."""
from __future__ import annotations

import numpy as np
import pytest

from sim_fixtures import single_object_layout
from wzbench.sensors import semantic as S

import moderngl  # noqa: E402,F401  (a hard dependency: never skip)
from wzbench.sensors.gl import RendererUnavailable, context  # noqa: E402

try:
    context()
except RendererUnavailable as exc:  # pragma: no cover
    pytest.skip(str(exc), allow_module_level=True)

from wzbench.api import CAMERA, GNSS, IMU, LIDAR, SPEEDOMETER, SensorSpec  # noqa: E402
from wzbench.sensors.lidar import PRESETS, Lidar, LidarConfig, lidar_raster  # noqa: E402
from wzbench.sensors.scene import GPUScene, Scene  # noqa: E402
from wzbench.sensors.weather import DATASET_CONDITIONS, dataset_weather  # noqa: E402
from wzbench.sim import compile  # noqa: E402

from test_sensors_camera import CONE_X, CONE_Y, EGO, cone_radius  # noqa: E402


@pytest.fixture(scope="module")
def world():
    return compile(single_object_layout("traffic_cone", CONE_X, CONE_Y), 0, traffic=False)


@pytest.fixture(scope="module")
def gpu(world):
    scene = Scene(world.layout)
    scene.update_from_world(world)
    return GPUScene(context(), scene)


def test_cone_at_known_range_with_tag(gpu):
    lid = Lidar(gpu, PRESETS["perception"])
    pts, tags = lid.sweep(*EGO)
    assert pts.dtype == np.float32 and pts.shape[1] == 4 and len(tags) == len(pts)
    assert 8000 < len(pts) <= 16384
    cone = pts[tags == S.DEVICE_IDS["traffic_cone"]].astype(float)
    assert len(cone) >= 2
    # back to the world: every cone return lies on the cone's surface
    wx, wy, wz = EGO[0] + 1.6 + cone[:, 0], EGO[1] + cone[:, 1], 1.7 + cone[:, 2]
    radial = np.hypot(wx - CONE_X, wy - CONE_Y)
    assert np.all(np.abs(radial - np.array([cone_radius(z) for z in wz])) < 0.05)
    rng = np.linalg.norm(cone[:, :3], axis=1)
    expected = np.hypot(CONE_X - cone_radius(0.4) - (EGO[0] + 1.6), 1.3)
    assert abs(rng.min() - expected) < 0.1
    # the road plane is exact: z = -1.7 in the sensor frame
    road = pts[tags == S.ROAD]
    assert np.abs(road[:, 2] + 1.7).max() < 1e-3
    assert ((pts[:, 3] >= 0) & (pts[:, 3] <= 1)).all()


def test_lidar_config_and_weather(gpu):
    util = LidarConfig.from_params({"preset": "utility"})
    assert util.channels == 32
    cfg = LidarConfig.from_params({"channels": 16, "points_per_second": 20 * 16 * 100, "range": 50})
    assert (cfg.channels, cfg.points_per_sweep, cfg.range) == (16, 1600, 50.0)
    clear = Lidar(gpu, PRESETS["utility"]).sweep(*EGO)[0]
    fog = Lidar(gpu, PRESETS["utility"], weather="foggy_dusk").sweep(*EGO)[0]
    storm = Lidar(gpu, PRESETS["utility"], weather="storm_night", seed=3)
    s1, t1 = storm.sweep(*EGO, frame=4)
    s2, t2 = Lidar(gpu, PRESETS["utility"], weather="storm_night", seed=3).sweep(*EGO, frame=4)
    assert len(fog) < 0.8 * len(clear) and len(s1) < len(clear)
    far = lambda p: (np.linalg.norm(p[:, :3], axis=1) > 30).mean()  # noqa: E731
    assert far(fog) < far(clear)
    assert np.array_equal(s1, s2) and np.array_equal(t1, t2)
    assert not np.array_equal(s1[:100], storm.sweep(*EGO, frame=5)[0][:100])


def test_raster(gpu):
    lid = Lidar(gpu, PRESETS["perception"])
    pts, _ = lid.sweep(*EGO)
    ras = lidar_raster(pts, lid.mount, (1.6, 0, 1.7, 0, -15, 0), 192, 108, 90.0)
    assert ras.shape == (108, 192, 3) and ras.dtype == np.float32
    hit = ras[..., 2] == 1
    assert hit.sum() > 500
    assert (ras[..., :2] >= 0).all() and (ras[..., :2] <= 1).all()
    # ground hits: height 0 -> (0 + 1) / 4
    assert np.median(ras[..., 1][hit]) == pytest.approx(0.25, abs=0.02)


def test_renderer_through_observer(world):
    from wzbench.runner.observe import Observer
    from wzbench.scenarios.model import WEATHERS

    specs = [SensorSpec(CAMERA, "front", 1.6, 0, 1.7, pitch=-15, width=192, height=108, fov=90),
             SensorSpec(CAMERA, "ids", 1.6, 0, 1.7, pitch=-15, width=96, height=54, fov=90,
                        params={"outputs": ["depth", "semantic"]}),
             SensorSpec(LIDAR, "lidar", 1.6, 0, 1.7, params={"preset": "perception", "raster_camera": "front"}),
             SensorSpec(LIDAR, "util", params={"preset": "utility"}),
             SensorSpec(SPEEDOMETER, "speed"), SensorSpec(IMU, "imu"), SensorSpec(GNSS, "gnss")]
    observer = Observer(specs, world, world.layout, WEATHERS["storm_night"], 0)
    obs = observer.observe(0, 0.0)
    assert obs["front"][1].shape == (108, 192, 4) and obs["front"][1].dtype == np.uint8
    assert set(obs["ids"][1]) == {"depth", "semantic"}
    assert obs["lidar"][1]["raster"].shape == (108, 192, 3)
    util = obs["util"][1]
    assert util.shape[1] == 4
    # utility LiDAR on the roof mast: the road stays below the BF++ governor's z window
    assert util[:, 2].min() < -2.2
    assert obs["imu"][1].shape == (7,) and len(obs["gnss"][1]) == 3 and "speed" in obs["speed"][1]
    # the runner closes the observer after each route: every GL object of the route is freed
    r = observer.renderer
    gpu = r.gpu
    held = [gpu.ground_vbo, *gpu.mesh_vbo.values(), *gpu.inst.values(), *gpu.vaos.values(),
            gpu._ground_tag_map.fbo, *(c[0].fbo for c in r.cameras.values()), *(l[0].fbo for l in r.lidars.values())]
    assert gpu.inst and gpu.vaos
    observer.close()
    assert all(type(o.mglo).__name__ == "InvalidObject" for o in held)
    assert observer.renderer is None
    observer.close()  # twice is harmless


def test_dataset_conditions():
    assert len(DATASET_CONDITIONS) == 9
    w = dataset_weather("dusk", "heavy")
    assert (w["sun_altitude_angle"], w["precipitation"], w["precipitation_deposits"], w["wetness"],
            w["cloudiness"]) == (10, 90, 80, 90, 90)
    assert dataset_weather("night", "medium")["precipitation"] == 50
    assert dataset_weather("day", "none")["cloudiness"] == 10


def test_preview_cli(tmp_path):
    from wzbench.cli import main

    rc = main(["sensors", "preview", "--layout", "town01_fork_01", "--weather", "storm_night",
               "--out", str(tmp_path), "--width", "192", "--height", "108"])
    assert rc == 0
    names = {p.name for p in tmp_path.iterdir()}
    assert names == {"camera.png", "depth.png", "semantic.png", "lidar_bev.png", "lidar_bev_semantic.png",
                     "lidar_range.png", "lidar_raster.png"}
    assert main(["sensors", "preview", "--layout", "nope", "--out", str(tmp_path)]) == 2


def test_beams_above_the_ground_that_meet_an_object_are_returned_in_beam_order():
    """Beams that never reach the ground in range (level or upward) return only where an object stops them;
    they are merged into the sweep in beam order (channel by channel, top channel first)."""
    import dataclasses

    vx, vy, (ln, wd, ht) = 32.0, 9.0, (6.0, 2.2, 2.8)  # a 2.8 m work vehicle centred 10.4 m ahead of the sensor
    lay = single_object_layout("work_vehicle", vx, vy, prop=True)
    lay.props = [dataclasses.replace(lay.props[0], length=ln, width=wd, height=ht)]
    w = compile(lay, 0, traffic=False)
    scene = Scene(w.layout)
    scene.update_from_world(w)
    lid = Lidar(GPUScene(context(), scene), PRESETS["perception"])
    pts, tags = lid.sweep(*EGO)  # ego at x 20; the sensor is 1.6 m forward, 1.7 m up
    veh = pts[tags == S.VEHICLE].astype(float)
    up = veh[veh[:, 2] > 0.0]  # above the sensor: a level or upward beam, which has no ground return
    assert len(up) >= 20
    px, py, pz = EGO[0] + 1.6 + veh[:, 0], EGO[1] + veh[:, 1], 1.7 + veh[:, 2]
    assert np.all(np.abs(px - vx) < ln / 2 + 0.05) and np.all(np.abs(py - vy) < wd / 2 + 0.05)
    assert np.all(pz < ht + 0.05)
    elev = np.arctan2(pts[:, 2], np.hypot(pts[:, 0], pts[:, 1]))
    assert np.all(np.diff(elev) < 1e-4)  # channel-major beam order, channels from +10 down to -30 degrees
