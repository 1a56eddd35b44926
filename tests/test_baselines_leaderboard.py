"""Leaderboard adapter: sensor dicts under the leaderboard rules, plans with RoadOption commands, control
conversion, the leaderboard module paths, and the example agent end to end through the runner."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from agents.leaderboard import (EXAMPLE, LeaderboardAdapter, global_plans, install_shims, load_leaderboard_agent,
                                make_adapter, to_control, translate_sensors)
from agents.navigation.local_planner import RoadOption
from wzbench.api import SensorError, make_route_plan, validate_sensors

ROOT = Path(__file__).resolve().parents[1]


def test_road_option_has_carlas_values():
    assert [int(o) for o in RoadOption] == [-1, 1, 2, 3, 4, 5, 6]
    from wzbench.scenarios.model import COMMANDS

    assert {o.name: int(o) for o in RoadOption} == COMMANDS


def test_leaderboard_sensor_dicts_are_validated_by_the_leaderboard_rules():
    raw = [
        {"type": "sensor.camera.rgb", "id": "rgb", "x": 1.3, "z": 2.3, "width": 64, "height": 32, "fov": 100},
        {"type": "sensor.lidar.ray_cast", "id": "lidar", "x": 0, "y": 0, "z": 2.5, "channels": 32, "range": 50},
        {"type": "sensor.speedometer", "id": "speed", "reading_frequency": 20},
        {"type": "sensor.other.radar", "id": "radar", "horizontal_fov": 30, "vertical_fov": 10},
    ]
    lb = translate_sensors(raw)
    assert lb == raw and lb[0] is not raw[0]  # copies, handed to wzbench unchanged
    specs = validate_sensors(lb, "SENSORS")
    assert [s.id for s in specs] == ["rgb", "lidar", "speed", "radar"]
    assert specs[0].width == 64 and specs[0].fov == 100.0 and specs[1].params["channels"] == 32
    assert specs[2].params == {"reading_frequency": 20}
    with pytest.raises(SensorError, match="needs track MAP"):
        validate_sensors([{"type": "sensor.opendrive_map", "id": "map", "reading_frequency": 1}], "SENSORS")
    with pytest.raises(SensorError, match="missing width, height"):
        validate_sensors([{"type": "sensor.camera.rgb", "id": "rgb", "fov": 100}], "SENSORS")


def test_global_plans_carry_gps_world_points_and_road_options():
    wps = np.column_stack([np.arange(0, 200.0), np.zeros(200)])
    plan = make_route_plan(wps, [[0, "LANEFOLLOW"], [120, "LEFT"]])
    gps, world = global_plans(plan)
    assert len(gps) == len(world) == len(plan.xy)
    assert set(gps[0][0]) == {"lat", "lon", "z"}
    assert [c for _, c in world] == [RoadOption(int(c)) for c in plan.commands]
    assert RoadOption.LEFT in [c for _, c in gps]
    assert world[3][0].location.x == pytest.approx(plan.xy[3, 0]) and world[3][0].rotation.yaw == pytest.approx(0.0)


def test_any_object_with_the_control_attributes_is_accepted():
    c = to_control(SimpleNamespace(throttle=0.4, steer=-0.2, brake=0.0))
    assert (c.throttle, c.steer, c.brake, c.hand_brake, c.reverse) == (0.4, -0.2, 0.0, False, False)
    assert to_control(SimpleNamespace(throttle=1.5, steer=-3, brake=0, hand_brake=1)).steer == -1.0
    with pytest.raises(TypeError, match="brake"):
        to_control(SimpleNamespace(throttle=0.1, steer=0.0))
    with pytest.raises(ValueError):
        to_control(SimpleNamespace(throttle=math.nan, steer=0.0, brake=0.0))


def test_shims_provide_the_leaderboard_imports(tmp_path):
    install_shims()
    import carla
    from leaderboard.autoagents.autonomous_agent import AutonomousAgent, Track
    from leaderboard.autonomous_agents.autonomous_agent import AutonomousAgent as Old  # the old path: an alias

    assert Old is AutonomousAgent

    assert carla.VehicleControl(throttle=0.5).throttle == 0.5
    assert Track.SENSORS.value == "SENSORS" and issubclass(AutonomousAgent, object)
    # a leaderboard-1.0 style agent (__init__(path_to_conf_file) calls setup)
    f = tmp_path / "lb1.py"
    f.write_text("from leaderboard.autoagents.autonomous_agent import AutonomousAgent\n"
                 "def get_entry_point():\n    return 'Old'\n"
                 "class Old(AutonomousAgent):\n"
                 "    def __init__(self, path_to_conf_file):\n        super().__init__('localhost', 2000)\n"
                 "        self.setup(path_to_conf_file)\n"
                 "    def setup(self, path_to_conf_file):\n        self.conf = path_to_conf_file\n")
    assert load_leaderboard_agent(f, "conf.txt").conf == "conf.txt"


def test_example_agent_through_the_adapter_without_the_runner():
    adapter = LeaderboardAdapter()
    assert adapter.track == "SENSORS" and Path(adapter.agent_path) == EXAMPLE
    specs = validate_sensors(adapter.sensors(), adapter.track)
    assert {s.type for s in specs} == {"sensor.camera.rgb", "sensor.lidar.ray_cast", "sensor.other.imu",
                                       "sensor.other.gnss", "sensor.speedometer"}
    wps = np.column_stack([np.arange(0, 120.0), np.zeros(120)])
    adapter.setup(make_route_plan(wps, [[0, "LANEFOLLOW"]]), {})
    from wzbench.api import Observation, compass_from_yaw, xy_to_gnss

    obs = Observation(0, 0.0, {
        "rgb": (0, np.zeros((144, 256, 4), np.uint8)), "lidar": (0, np.zeros((10, 4), np.float32)),
        "imu": (0, np.array([0, 0, 9.81, 0, 0, 0, compass_from_yaw(0.0)])), "gps": (0, xy_to_gnss([[0.0, 0.0]])[0]),
        "speed": (0, {"speed": 0.0})})
    c = adapter.run_step(obs, 0.0)
    assert c.throttle > 0 and c.brake == 0 and abs(c.steer) < 0.05
    assert adapter.agent.seen == {"rgb": (144, 256, 4), "lidar": (10, 4), "imu": 7}
    adapter.destroy()
    bound = make_adapter(str(EXAMPLE))
    assert issubclass(bound, LeaderboardAdapter) and bound.agent_path == str(EXAMPLE) and bound.agent_class is None


def test_example_agent_end_to_end_on_a_route(tmp_path):
    from wzbench.runner.run import RunOptions, run_benchmark

    summary, code = run_benchmark(RunOptions(agent="leaderboard", routes=str(ROOT / "scenarios" / "workzoneplan228.xml"),
                                             route_ids="0", out=str(tmp_path), workers=0, progress=False,
                                             tick_cap=600))
    assert code == 0
    doc = json.loads((tmp_path / "results.json").read_text())
    rec = doc["_checkpoint"]["records"][0]
    assert rec["status"] not in ("Failed - Agent crashed", "Failed - Agent couldn't be set up",
                                 "Failed - Agent's sensors were invalid"), rec
    assert rec["scores"]["score_route"] > 0
    assert "sensor.lidar.ray_cast" in doc["sensors"]
