"""WAVE frames under the `physical` model carry the closed loop's camera weather effects (docs/weather.md,
Datasets): a frame written from a rollout's pose (its speed, yaw rate and traffic, kept in the rollout file) is
the closed-loop renderer's frame of the same state, seed and frame index; under `carla` the frames are
byte-identical to those written before the poses carried motion and traffic."""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from wzbench.errors import InputError
from wzbench.wave.capture import check_sensors

try:
    check_sensors()
except InputError as exc:  # pragma: no cover - machines without EGL
    pytest.skip(str(exc), allow_module_level=True)

from wzbench.api.sensors import CAMERA, LIDAR, SensorSpec  # noqa: E402
from wzbench.control import Control  # noqa: E402
from wzbench.scenarios import model as M  # noqa: E402
from wzbench.sensors.renderer import Renderer  # noqa: E402
from wzbench.sim import compile  # noqa: E402
from wzbench.wave import generate as GEN  # noqa: E402
from wzbench.wave import schema  # noqa: E402
from wzbench.wave.dagger import RolloutConfig, RolloutWorker, pose_of, poses_doc, poses_from_doc  # noqa: E402

STRAIGHT = f"{Path(__file__).with_name('dagger_agents.py')}:StraightAgent"
CONDITION = "night_heavy_rain"  # lamps on, a wet road, rain: every effect can show
TOWN, K = "town10", 7  # a lane shift whose one traffic car comes the other way, 7 m to the left
SEED, FRAME = 123457, 3  # the camera's seed and the frame index, the same for both renderers
# sha256 of the carla-model frames (image and raster pixels, LiDAR points and tags, annotation bytes) written by
# the code before the poses carried motion and traffic (revision 963a994)
ROOT = Path(__file__).resolve().parents[1]
CARLA_BEFORE = {
    "town10_lane_closure_merge_000_main_r0_0000": "3dca23e0cd7c9f761db15ed7a8476f4fc01bc9dad454680dbb3824cb37878a0e",
    "town10_lane_closure_merge_000_main_r0_0073": "f76290b57f67b9b75e6bd079b0f983e1c11b3fc2e45cd65950e41ff56a7da1d3",
    "town10_lane_shift_return_007_main_a0_0003": "6aabaf4eadeee2aa0c18c1eb1195332428c86e18c053a09244634198a7223599",
}


def driven_world(model: str):
    """World of layout K after 11 s: the ego at 10 m/s, steering right for the last 0.3 s, the oncoming car
    ~50 m ahead."""
    lay = GEN.training_layout(TOWN, K, M.CHANNELISING_TYPES, 0)
    world = compile(lay, 5, weather="storm_night", weather_model=model)
    for t in range(220):
        world.step(Control(throttle=0.5 if world.ego.speed < 10.0 else 0.0, steer=0.05 if t >= 214 else 0.0,
                           brake=0.0))
    return lay, world


def rollout_frame(tmp: Path, model: str, lay, world) -> Path:
    """Write frame FRAME of a rollout whose poses are the world's pose now, read back from its rollout file
    (as `wave dagger` renders a folder's rollouts); the frame's name."""
    cfg = GEN.GenConfig(towns=(TOWN,), conditions=(CONDITION,), layouts_per_town=K + 1, sensors=True,
                        weather_model=model)
    opt = lay.trajectory_options[0]
    seq = GEN.Sequence(TOWN, K, lay.family, lay.device_type, lay.seed, opt.option_id, opt.command, 0, CONDITION,
                       SEED, GEN.split_of(TOWN, K), FRAME + 1, kind="a")
    for sub in ("annotations", "images", "lidar", "raster", "rollouts"):
        (tmp / sub).mkdir(parents=True, exist_ok=True)
    doc = poses_doc([pose_of(world, 0.0, 0.0)] * (FRAME + 1), motion=True)
    (tmp / "rollouts" / f"{seq.key}.json").write_text(json.dumps(doc))
    worker = RolloutWorker(cfg, tmp, RolloutConfig(agent=STRAIGHT))
    try:
        worker.run(seq)
    finally:
        worker.close()
    return seq.frame_name(FRAME)


def frame_digest(out: Path, name: str) -> str:
    h = hashlib.sha256()
    for sub in ("images", "raster"):
        h.update(np.asarray(Image.open(out / sub / f"{name}.png")).tobytes())
    with np.load(out / "lidar" / f"{name}.npz") as z:
        h.update(z["points"].tobytes())
        h.update(z["tags"].tobytes())
    # a rollout's annotation names its agent's file: hashed with the checkout's own root left out
    h.update((out / "annotations" / f"{name}.json").read_text().replace(str(ROOT), "<root>").encode())
    return h.hexdigest()


def test_a_rollout_file_keeps_the_motion_and_traffic_of_each_pose():
    _, world = driven_world("physical")
    pose = pose_of(world, 1.5, -0.25)
    assert pose.speed > 9.0 and pose.yaw_rate > 0.1 and len(pose.traffic) == 1
    back = poses_from_doc(json.loads(json.dumps(poses_doc([pose], motion=True))))
    assert back == [pose]  # JSON floats read back exactly
    bare = poses_from_doc(json.loads(json.dumps(poses_doc([pose], motion=False))))  # carla folders: as before
    assert bare[0].as_tuple() == pose.as_tuple() and bare[0].yaw_rate == 0.0 and bare[0].traffic == ()


def test_a_physical_wave_frame_is_the_closed_loop_frame_of_its_state(tmp_path):
    lay, world = driven_world("physical")
    e = world.ego
    (car,) = world.traffic
    ahead = (car.x - e.x) * math.cos(e.yaw) + (car.y - e.y) * math.sin(e.yaw)
    assert e.speed > 9.0 and e.steer_angle > 0.0 and 30.0 < ahead < 70.0 and car.speed > 3.0
    name = rollout_frame(tmp_path, "physical", lay, world)
    weather = schema.condition_weather(CONDITION)  # what the dataset frame renders under
    cam = Renderer([SensorSpec(CAMERA, "front", width=192, height=108, fov=90.0)], lay, weather=weather,
                   seed=SEED, model="physical")
    lid = Renderer([SensorSpec(LIDAR, "lidar", params={"preset": "perception", "semantic": True})], lay,
                   weather=weather, seed=SEED, model="physical")
    try:
        closed = cam.render(world, frame=FRAME)["front"][..., [2, 1, 0]]  # BGRA -> RGB
        sweep = lid.render(world, frame=FRAME)["lidar"]
    finally:
        cam.release()
        lid.release()
    wave = np.asarray(Image.open(tmp_path / "images" / f"{name}.png"))
    assert np.array_equal(wave, closed)
    with np.load(tmp_path / "lidar" / f"{name}.npz") as z:
        assert np.array_equal(z["points"], sweep["points"].astype(np.float32))
        assert np.array_equal(z["tags"], sweep["tags"])
    # the effects are in it: the same place at rest on an empty road (the frames before) is another image
    from wzbench.wave.capture import SensorRig

    rig = SensorRig(lay, weather, 192, 108, seed=SEED, model="physical")
    try:
        at_rest = rig.capture((e.x, e.y, e.yaw), FRAME)["rgb"]
    finally:
        rig.close()
    assert np.abs(at_rest.astype(int) - wave.astype(int)).mean() > 2.0


def test_carla_wave_frames_are_byte_identical_to_before(tmp_path):
    cfg = GEN.GenConfig(towns=(TOWN,), conditions=(CONDITION,), layouts_per_town=1, replays=1, sensors=True)
    GEN.generate(cfg, tmp_path / "replay", limit=2, workers=1, progress=False)
    lay, world = driven_world("carla")
    got = {p.stem: frame_digest(tmp_path / "replay", p.stem)
           for p in sorted((tmp_path / "replay" / "annotations").glob("*.json"))}
    name = rollout_frame(tmp_path / "rollout", "carla", lay, world)  # the oncoming car is in the pose, not drawn
    got[name] = frame_digest(tmp_path / "rollout", name)
    assert got == CARLA_BEFORE
