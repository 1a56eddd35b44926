"""Observations built from the world: speedometer, IMU, GNSS, ground truth; decision rate; camera hook."""
import math
import sys
from pathlib import Path

import pytest

from wzbench import sim
from wzbench.api import (CAMERA, GNSS, GROUND_TRUTH, IMU, SPEEDOMETER, SensorError, SensorSpec, compass_from_yaw,
                         gnss_to_xy, validate_sensors)
from wzbench.control import Control
from wzbench.runner.observe import Observer
from wzbench.scenarios.layout_io import load_layout

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "scenarios" / "layouts" / "town01_fork_01.json"


@pytest.fixture(scope="module")
def world():
    lay = load_layout(LAYOUT)
    w = sim.compile(lay, 0)
    return lay, w


def test_state_sensors_match_the_ego(world):
    lay, w = world
    specs = validate_sensors([SensorSpec(SPEEDOMETER, "speed"), SensorSpec(IMU, "imu"),
                              SensorSpec(GNSS, "gnss", x=1.0), SensorSpec(GROUND_TRUTH, "gt")], "MAP")
    ob = Observer(specs, w, lay, "clear_day", 0)
    ob.observe(0, 0.0)
    for _ in range(10):
        w.step(Control(throttle=0.6, steer=0.1))
    obs = ob.observe(10, 0.5)
    e = w.ego
    assert obs.frame == 10 and obs["speed"] == (10, {"speed": e.speed})
    imu = obs["imu"][1]
    assert imu.shape == (7,) and imu[6] == pytest.approx(compass_from_yaw(e.yaw)) and imu[0] == e.accel
    assert imu[5] > 0  # turning right (+y) with steer > 0
    xy = gnss_to_xy(obs["gnss"][1][None])[0]
    assert xy == pytest.approx([e.x + math.cos(e.yaw), e.y + math.sin(e.yaw)], abs=1e-4)  # mounted 1 m ahead
    gt = obs["gt"][1]
    assert gt.time == w.time and (gt.ego.x, gt.ego.y, gt.ego.yaw, gt.ego.speed) == (e.x, e.y, e.yaw, e.speed)
    assert gt.layout is not lay and gt.layout.layout_id == lay.layout_id  # the route's own copy, not the world's
    assert gt.ego is not e and len(gt.devices) == len(w.devices)


def test_camera_without_a_renderer_is_invalid_sensors(world, monkeypatch):
    lay, w = world
    monkeypatch.setitem(sys.modules, "wzbench.sensors", None)
    specs = validate_sensors([SensorSpec(CAMERA, "cam", width=64, height=48, fov=90)], "SENSORS")
    with pytest.raises(SensorError):
        Observer(specs, w, lay, "clear_day", 0)


class HalfRate:
    track = "SENSORS"
    decision_hz = 10.0
    calls: list = []

    def sensors(self):
        return [SensorSpec(SPEEDOMETER, "speed")]

    def setup(self, plan, config):
        HalfRate.calls = []
        self.plan = plan

    def run_step(self, obs, timestamp):
        HalfRate.calls.append((obs.frame, timestamp))
        return Control(throttle=0.5)

    def destroy(self):
        pass


def test_lower_decision_rate_holds_the_control_between_calls():
    from wzbench.api import AgentSpec
    from wzbench.runner.episode import RouteTask, run_route

    task = RouteTask(route_id=1, repetition=0, seed=0, layout_path=str(LAYOUT), scenario_name="WorkZone_0",
                     town="town01", weather_id="clear_day", weather={}, agent=AgentSpec("half", f"{__name__}:HalfRate"),
                     tick_cap=20)
    rec, info = run_route(task)
    assert rec["status"] == "Failed - TickRuntime" and rec["ticks"] == 20
    assert [f for f, _ in HalfRate.calls] == list(range(0, 20, 2))
    assert [t for _, t in HalfRate.calls] == pytest.approx([0.1 * k for k in range(10)])
    assert info == {"sensors": [SPEEDOMETER], "track": "SENSORS", "provenance": None}
    assert rec["track"] == "SENSORS" and rec["meta"]["duration_game"] == 1.0


class CameraLidar:
    track = "SENSORS"
    decision_hz = 10.0
    shapes: list = []

    def sensors(self):
        return [SensorSpec(CAMERA, "front", 1.6, 0.0, 1.7, pitch=-15.0, width=96, height=54, fov=90.0),
                {"type": "sensor.lidar.ray_cast", "id": "util", "preset": "utility"}]

    def setup(self, plan, config):
        CameraLidar.shapes = []

    def run_step(self, obs, timestamp):
        img, pts = obs["front"][1], obs["util"][1]
        CameraLidar.shapes.append((img.shape, img.dtype.name, pts.shape[1], obs["front"][0]))
        return Control(throttle=0.4)

    def destroy(self):
        pass


def test_camera_and_lidar_reach_the_agent_through_the_renderer():
    from wzbench.api import AgentSpec
    from wzbench.runner.episode import RouteTask, run_route

    task = RouteTask(route_id=1, repetition=0, seed=0, layout_path=str(LAYOUT), scenario_name="WorkZone_0",
                     town="town01", weather_id="storm_night", weather={},
                     agent=AgentSpec("cam", f"{__name__}:CameraLidar"), tick_cap=8)
    rec, info = run_route(task)
    assert rec["status"] == "Failed - TickRuntime", rec["fault"]
    assert CameraLidar.shapes == [((54, 96, 4), "uint8", 4, f) for f in (0, 2, 4, 6)]
    assert info["sensors"] == [CAMERA, "sensor.lidar.ray_cast"]
