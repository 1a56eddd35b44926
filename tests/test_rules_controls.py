"""The rules stack obeys one-lane two-way traffic control (agents.stop_perception): it reads a STOP paddle or a
red / yellow lens with its camera where its LiDAR finds a tall roadside object, stops short of it, and goes on
SLOW / green; an agent config `controls: false` drives as before."""
from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from agents import stop_perception as SP
from agents.rules import RulesAgent
from wzbench.api.frames import world_to_ego
from wzbench.errors import InputError
from wzbench.scenarios.spec import build_from_spec, spec_from_dict

FLAGGER_SPEC = {"layout_id": "flagger_closure", "town_style": "town02", "family": "merge_detour_return",
                "seed": 202601300, "work_zone": {"traffic_control": "flagger", "one_lane_taper_m": 20},
                "traffic": {"oncoming": {"rate_veh_h": 300}}}


def _layout(kind: str):
    spec = copy.deepcopy(FLAGGER_SPEC)
    spec["work_zone"]["traffic_control"] = kind
    return build_from_spec(spec_from_dict(spec, "flagger_closure.json"))


def _bgr(*rgb) -> np.ndarray:
    return np.array([[rgb[::-1]]], dtype=np.uint8)


@pytest.mark.parametrize("rgb, red, amber", [
    ((137, 49, 54), True, False),  # STOP paddle, clear_day, 12 m
    ((176, 115, 116), True, False),  # STOP paddle in foggy_dusk's airlight
    ((197, 146, 148), True, False),  # red lens, foggy_dusk, 30 m
    ((149, 113, 54), False, False),  # SLOW paddle
    ((172, 119, 47), False, False),  # SLOW paddle, storm_night
    ((255, 220, 69), False, True),  # yellow lens
    ((145, 127, 40), False, True),  # yellow lens, physical clear_day
    ((255, 205, 99), False, False),  # a work vehicle's amber light bar by day
    ((255, 210, 80), False, False),  # the light bar at night
    ((88, 248, 158), False, False),  # green lens
    ((50, 25, 27), False, False),  # too dark to carry a colour
])
def test_hues_tell_stop_and_yellow_from_slow_green_and_beacons(rgb, red, amber):
    r, a = SP.hues(_bgr(*rgb))
    assert (bool(r[0, 0]), bool(a[0, 0])) == (red, amber)


def test_an_amber_lens_is_one_round_spot_not_a_light_bar_or_an_arrow_boards_lamps():
    spot, bar, lamps = (np.zeros((20, 40), bool) for _ in range(3))
    spot[5:9, 10:14] = True
    bar[5:8, 2:38] = True  # a work vehicle's light bar close up
    lamps[5:7, 4:6] = lamps[5:7, 10:12] = lamps[5:7, 16:18] = True  # an arrow board's lamps
    assert SP.lens_shaped(spot) and not SP.lens_shaped(bar) and not SP.lens_shaped(lamps)
    img = np.zeros((60, 80, 4), np.uint8)
    img[20:24, 30:34, :3] = (69, 220, 255)  # BGR: a lit yellow lens
    assert SP.alone(img, np.ones((4, 4), bool), 20, 30)
    img[30:32, 31:33, :3] = (69, 220, 255)  # an arrow board's next lamp below it
    assert not SP.alone(img, np.ones((4, 4), bool), 20, 30)


def _renderer(lay):
    from wzbench import sim
    from wzbench.sensors.gl import RendererUnavailable, context

    try:
        ctx = context()
    except RendererUnavailable as exc:  # pragma: no cover - machines without EGL
        pytest.skip(str(exc))
    from wzbench.sensors.scene import GPUScene, Scene

    scene = Scene(lay)
    scene.update_from_world(sim.compile(lay, 0, traffic=False))
    return scene, GPUScene(ctx, scene)


@pytest.mark.parametrize("kind", ["flagger", "signal"])
def test_the_camera_reads_the_state_in_every_weather(kind):
    """12 m before the route's stop line, the control's own footprint read in the stack's camera: STOP / red is
    'stop', yellow 'yellow', SLOW / green nothing, under clear_day, foggy_dusk and storm_night."""
    from wzbench.sensors.camera import Camera

    lay = _layout(kind)
    scene, gpu = _renderer(lay)
    control = lay.controls[0]
    line = control.stop_lines[0]
    prop = next(p for p in lay.props if p.prop_id == control.prop_ids[0])
    a = math.radians(line.yaw_deg)
    pose = (line.x - 12 * math.cos(a), line.y - 12 * math.sin(a), a)
    foot = world_to_ego([[prop.x, prop.y]], *pose) + np.array([[0.0, 0.0], [0.3, 0.3]])
    states = {"stop": "stop", "go": None} | ({"yellow": "yellow"} if kind == "signal" else {})
    for weather in ("clear_day", "foggy_dusk", "storm_night"):
        cam = Camera(gpu, SP.CAMERA_W, SP.CAMERA_H, SP.CAMERA_FOV, mount=(*SP.MOUNT, 0, 0, 0), weather=weather)
        for state, read in states.items():
            scene.show_controls([{1: state, -1: "stop"}])
            img = cam.render(*pose, outputs=("rgb",))["rgb"]
            assert SP.read_state(img, foot) == read, (weather, state)


class _Element:
    def __init__(self, x, y, height=2.1):
        self.pts, self.height, self.n = np.array([[x, y], [x + 0.3, y]]), height, 10


def test_a_sighting_slows_the_car_to_its_stop_point_and_ends_when_the_state_changes(monkeypatch):
    reading = {"state": "stop"}
    monkeypatch.setattr(SP, "read_state", lambda img, pts: reading["state"])
    sp = SP.StopPerception()
    img = np.zeros((SP.CAMERA_H, SP.CAMERA_W, 4), np.uint8)
    pose = (0.0, 0.0, 0.0)
    far = sp.update(img, [_Element(30.0, 4.0)], pose, 8.0, 0.0)
    stop_at = SP.StopPerception.stop_distance(30.0, 4.0)
    assert far == pytest.approx(math.sqrt(2 * SP.COMFORT_DECEL * stop_at))
    assert 30.0 - SP.FRONT - stop_at >= SP.STOP_GAP  # stops short enough to keep the control in view
    assert SP.in_view(30.0 - stop_at, 4.0)
    at = (stop_at, 0.0, 0.0)
    assert sp.update(img, [_Element(30.0 - stop_at, 4.0)], at, 0.0, 1.0) == 0.0
    assert sp.update(img, [], at, 0.0, 1.5) == 0.0  # the LiDAR misses the mast: the camera still reads the track
    reading["state"] = None  # the paddle turns SLOW
    got = [sp.update(img, [_Element(30.0 - stop_at, 4.0)], at, 0.0, 2.0 + 0.1 * k) for k in range(SP.CLEAR_FRAMES)]
    assert got[:-1] == [0.0] * (SP.CLEAR_FRAMES - 1) and got[-1] is None


def test_a_yellow_too_close_to_stop_for_is_driven_through(monkeypatch):
    monkeypatch.setattr(SP, "read_state", lambda img, pts: "yellow")
    img = np.zeros((SP.CAMERA_H, SP.CAMERA_W, 4), np.uint8)
    assert SP.StopPerception().update(img, [_Element(12.0, 4.0)], (0.0, 0.0, 0.0), 9.0, 0.0) is None
    far = SP.StopPerception().update(img, [_Element(45.0, 4.0)], (0.0, 0.0, 0.0), 9.0, 0.0)
    assert far == pytest.approx(math.sqrt(2 * SP.COMFORT_DECEL * SP.StopPerception.stop_distance(45.0, 4.0)))


def test_controls_config_is_checked_and_drops_the_camera():
    RulesAgent.check_config({"controls": False})
    with pytest.raises(InputError, match="controls"):
        RulesAgent.check_config({"controls": "no"})
    ids = lambda agent: [s.id for s in agent.sensors()]  # noqa: E731
    assert SP.CAMERA_ID in ids(RulesAgent.from_config({}))
    assert SP.CAMERA_ID not in ids(RulesAgent.from_config({"controls": False}))


def test_end_to_end_the_rules_stack_waits_for_the_flagger(tmp_path):
    from wzbench.cli import main
    from wzbench.runner.run import RunOptions, run_benchmark

    spec = tmp_path / "flagger_closure.json"
    spec.write_text(json.dumps(FLAGGER_SPEC))
    out = tmp_path / "set"
    assert main(["scenarios", "author", str(spec), "--out", str(out), "--weathers", "clear_day", "--no-atlas"]) == 0
    records = {}
    for name, config in (("obeys", {}), ("ignores", {"controls": False})):
        (tmp_path / f"{name}.json").write_text(json.dumps(config))
        run_benchmark(RunOptions(agent="rules", agent_config=str(tmp_path / f"{name}.json"),
                                 routes=str(out / "routes.xml"), out=str(tmp_path / name), workers=0, progress=False))
        records[name] = json.loads((tmp_path / name / "results.json").read_text())["_checkpoint"]["records"][0]
    obeys, ignores = records["obeys"], records["ignores"]
    assert obeys["infractions"]["red_light"] == []
    assert len(ignores["infractions"]["red_light"]) == 1
    assert obeys["scores"]["score_composed"] > ignores["scores"]["score_composed"]
