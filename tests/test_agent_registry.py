"""wzbench.agent: registry, sensor validation, observation, route plan and frames."""
import math

import numpy as np
import pytest

from wzbench import api as A
from wzbench.errors import InputError
from wzbench.scenarios.model import COMMANDS


def test_registry_names_resolve_lazily():
    spec = A.resolve_agent("expert")
    assert spec.target == "agents.expert:ExpertAgent"
    cls = spec.load_class()
    assert cls.__name__ == "ExpertAgent" and cls.track == A.MAP
    assert A.resolve_agent("map_follower").load_class().__name__ == "MapFollowerAgent"


def test_unknown_agent_names_the_choices():
    with pytest.raises(InputError) as e:
        A.resolve_agent("tfpp_v9")
    assert "tfpp_v9" in str(e.value) and "expert" in str(e.value) and "file.py:ClassName" in str(e.value)


def test_registered_but_unavailable_module_is_input_error(monkeypatch):
    monkeypatch.setitem(A.REGISTRY, "ghost", ("agents.no_such_module:Ghost", {}))
    with pytest.raises(InputError) as e:
        A.resolve_agent("ghost")
    assert "agents.no_such_module" in str(e.value)


def test_external_agent_file(tmp_path):
    f = tmp_path / "my_agent.py"
    f.write_text("from wzbench.agent import BaseAgent\nclass Mine(BaseAgent):\n    pass\n")
    spec = A.resolve_agent(f"{f}:Mine")
    assert spec.load_class().__name__ == "Mine"
    with pytest.raises(InputError):
        A.resolve_agent(f"{f}:Other")
    bad = tmp_path / "broken.py"
    bad.write_text("raise RuntimeError('import-time failure')\n")
    with pytest.raises(InputError) as e:
        A.resolve_agent(f"{bad}:X")
    assert "import-time failure" in str(e.value)


def test_agent_spec_config_merges_defaults():
    spec = A.AgentSpec("bfpp_cam", "agents.bfpp.agent:BFPPAgent", {"variant": "camera"})
    assert spec.config({"seed": 3}) == {"variant": "camera", "seed": 3}
    # the variant is the class (agents are constructed without arguments, before setup() sees a config)
    assert A.REGISTRY["bfpp_lidar"][0].endswith(":BFPPCameraLidarAgent")
    assert A.REGISTRY["bfpp_cam"][0].endswith(":BFPPCameraAgent")


def test_sensor_validation_rules():
    ok = A.validate_sensors([{"type": A.CAMERA, "id": "front", "x": 1.6, "z": 1.7, "pitch": -15, "width": 768,
                              "height": 432, "fov": 90},
                             A.SensorSpec(A.SPEEDOMETER, "speed"),
                             {"type": A.LIDAR, "id": "lidar", "channels": 64, "range": 100}], A.SENSORS)
    assert [s.id for s in ok] == ["front", "speed", "lidar"]
    assert ok[2].params == {"channels": 64, "range": 100}
    cases = [
        ([{"type": "sensor.camera.depth", "id": "d"}], "unknown type"),
        ([{"type": A.CAMERA, "id": "c", "width": 768, "height": 432, "fov": 0}], "fov"),
        ([{"type": A.CAMERA, "id": "c", "width": 9000, "height": 432, "fov": 90}], "width"),
        ([{"type": A.SPEEDOMETER, "id": "s"}, {"type": A.IMU, "id": "s"}], "duplicate"),
        ([{"type": A.GNSS, "id": "g", "x": float("nan")}], "finite"),
        ([{"type": A.GROUND_TRUTH, "id": "gt"}], "needs track"),
        ([{"id": "x"}], "needs 'type'"),
        ("speedometer", "list"),
    ]
    for specs, text in cases:
        with pytest.raises(A.SensorError) as e:
            A.validate_sensors(specs, A.SENSORS)
        assert text in str(e.value)
    assert A.validate_sensors([{"type": A.GROUND_TRUTH, "id": "gt"}], A.MAP)[0].type == A.GROUND_TRUTH
    with pytest.raises(A.SensorError):
        A.validate_sensors([], "TRACK3")


def test_observation_is_a_mapping_of_frame_and_data():
    obs = A.Observation(7, 0.35, {"speed": (7, {"speed": 3.0})})
    assert obs["speed"] == (7, {"speed": 3.0}) and list(obs) == ["speed"] and len(obs) == 1
    assert obs.frame == 7 and obs.timestamp == 0.35


def test_route_plan_keeps_command_changes_and_downsamples():
    pts = np.column_stack([np.arange(301.0), np.zeros(301)])
    plan = A.make_route_plan(pts, [[0, "LANEFOLLOW"], [120, "CHANGELANELEFT"], [161, "LANEFOLLOW"]])
    xs = plan.xy[:, 0].tolist()
    assert xs[0] == 0 and xs[-1] == 300
    assert 120 in xs and 161 in xs and 50 in xs and 100 in xs and 250 in xs
    assert all(b - a <= 50 for a, b in zip(xs, xs[1:]))
    cmd = dict(zip(xs, plan.commands.tolist()))
    assert cmd[120] == COMMANDS["CHANGELANELEFT"] and cmd[150] == COMMANDS["CHANGELANELEFT"]
    assert cmd[161] == COMMANDS["LANEFOLLOW"] and cmd[0] == COMMANDS["LANEFOLLOW"]
    assert plan.command_names()[xs.index(120)] == "CHANGELANELEFT"
    assert plan.length == 300.0
    assert np.allclose(A.gnss_to_xy(plan.gnss), plan.xy, atol=1e-6)


def test_route_tracker_pops_reached_points():
    plan = A.make_route_plan(np.column_stack([np.arange(201.0), np.zeros(201)]), [[0, "LANEFOLLOW"], [100, "RIGHT"]])
    tr = A.RouteTracker(plan)
    target, cmd = tr.step(0.0, 0.0, 0.0)
    assert target[0] == 50 and cmd == COMMANDS["LANEFOLLOW"]
    target, cmd = tr.step(95.0, 0.0, 0.0)
    assert target[0] == 150 and cmd == COMMANDS["RIGHT"]  # 100 is within 7.5 m
    target, _ = tr.step(500.0, 0.0, 0.0)
    assert target[0] == 200  # the last point stays


def test_frames_and_compass():
    pts = np.array([[10.0, 0.0], [0.0, 5.0]])
    ego = A.world_to_ego(pts, 0.0, 0.0, math.pi / 2)  # heading +y
    assert np.allclose(ego, [[0.0, -10.0], [5.0, 0.0]])  # +x world is to the left of a +y heading
    assert np.allclose(A.ego_to_world(ego, 0.0, 0.0, math.pi / 2), pts)
    assert A.compass_from_yaw(-math.pi / 2) == pytest.approx(0.0)  # heading -y = north
    assert A.compass_from_yaw(0.0) == pytest.approx(math.pi / 2)  # east
    assert A.yaw_from_compass(A.compass_from_yaw(1.0)) == pytest.approx(1.0)
    lat, lon, _ = A.xy_to_gnss([[0.0, 1000.0]])[0]
    assert lat < 0 and lon == 0.0  # +y (south) lowers the latitude


def test_route_option_follows_the_route_command():
    from wzbench.scenarios.layout_io import load_layout
    from pathlib import Path

    lay = load_layout(Path(__file__).resolve().parents[1] / "scenarios" / "layouts" / "town01_fork_01.json")
    turn = [c for _, c in lay.route.commands if c in ("LEFT", "RIGHT")][-1]
    assert A.route_option(lay).command == turn


def test_route_plan_follows_the_map_not_the_detour():
    """Sensor agents get a map-style plan: detour points are snapped back onto the (closed) map lane."""
    from wzbench.scenarios import load_layout

    lay = load_layout("scenarios/layouts/town01_merge_detour_return_01.json")
    raw = A.make_route_plan(lay.route.waypoints, lay.route.commands)
    snapped = A.make_route_plan(lay.route.waypoints, lay.route.commands, map_lanes=lay.road.lanes)
    shift = np.hypot(*(raw.xy - snapped.xy).T)
    assert shift.max() > 3.0  # inside the zone the route detours by a lane width; the plan does not
    assert shift[0] < 0.05 and shift[-1] < 0.05  # outside it they agree (to the 2 m lane polyline chords)
    assert list(snapped.commands) == list(raw.commands)
