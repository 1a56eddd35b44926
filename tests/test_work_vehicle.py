"""A work vehicle leaves the work space (Scenarios v4, MUTCD 6C.06's work space; wzbench.sim.traffic.pulls_out): it
waits parked beside the open lane until the vehicle approaching in that lane is its accepted gap away (HCM's
critical headway for a heavy vehicle turning right onto a four-lane road), then pulls out and drives on."""
from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from wzbench.errors import InputError
from wzbench.scenarios import work_vehicle as WV
from wzbench.scenarios.spec import build_from_spec, spec_from_dict
from wzbench.scenarios.validate import validate_layout
from wzbench.sim import traffic as T
from wzbench.sim.road import Path

LANE = Path.from_points("corridor:f0", np.array([[0.0, 0.0], [2000.0, 0.0]]), 3.6)


def _truck(s0=500.0, offset=3.6, pull_out=25.0) -> T.TrafficVehicle:
    v = T.TrafficVehicle(1000, T.WORK_VEHICLE, 0.0, 0.0, 0.0, 0.0, 8.0, 2.5, LANE, s=s0, v0=20.0)
    v.parked, v.gap_s = True, T.PULL_OUT_GAP_S
    v.offset0, v.lc_s0, v.lc_len = offset, s0, pull_out
    v.place()
    return v


def _ego(x: float, speed: float) -> tuple:
    return ("ego", x, 0.0, speed, 0.0, 4.8, 2.0)


def test_the_gap_it_accepts_is_hcms_heavy_vehicle_critical_headway():
    assert T.PULL_OUT_GAP_S == 8.9  # 6.9 s base (right turn onto four lanes) + 2.0 s heavy vehicle


def test_it_waits_beside_the_lane_then_takes_the_last_gap_it_accepts_before_the_approaching_car():
    truck = _truck()
    assert truck.y == 3.6 and truck.x == 500.0  # parked beside the lane, in the work space
    speed, x, t = 20.0, 0.0, 0.0
    while truck.parked and x < 500.0:
        T.step_traffic([truck], _ego(x, speed), 0.05)
        x, t = x + speed * 0.05, t + 0.05
        assert truck.speed == 0.0 or not truck.parked
    assert not truck.parked
    gap = (500.0 - x - 0.5 * (8.0 + 4.8)) / speed
    assert T.PULL_OUT_GAP_S - 0.1 <= gap <= T.PULL_OUT_GAP_S + 1.0  # it took an 8.9-9.9 s gap
    for _ in range(200):  # then it drives on and into the lane
        T.step_traffic([truck], _ego(x, 0.0), 0.05)
    assert truck.speed > 5.0 and abs(truck.y) < 1e-6 and truck.x > 520.0


def test_it_never_pulls_out_in_front_of_a_closer_car_or_with_nobody_coming():
    truck = _truck()
    T.step_traffic([truck], _ego(400.0, 20.0), 0.05)  # 5 s away: too close
    assert truck.parked
    T.step_traffic([truck], _ego(-2000.0, 20.0), 0.05)  # the ego far away
    assert truck.parked
    T.step_traffic([truck], _ego(600.0, 20.0), 0.05)  # the car is past it
    assert truck.parked
    assert math.isclose(truck.x, 500.0) and truck.speed == 0.0


def test_other_traffic_in_the_lane_passes_a_parked_work_vehicle():
    truck = _truck()
    car = T.TrafficVehicle(1001, "lead", 0.0, 0.0, 0.0, 0.0, 4.6, 1.9, LANE, s=450.0, v0=20.0)
    car.speed = 20.0
    car.place()
    for _ in range(60):
        T.step_traffic([truck, car], _ego(-3000.0, 0.0), 0.05)
    assert car.x > 500.0 and car.speed > 19.0  # the parked truck beside the lane is no leader


# ---------------------------------------------------------------------------------------- layouts and the world
SPEC = {"layout_id": "truck_leaves", "town_style": "town10", "family": "lane_closure_merge", "seed": 202606100,
        "work_zone": {"device_type": "drum"}}


def _build(**props):
    spec = copy.deepcopy(SPEC)
    if props:
        spec["props"] = props
    return build_from_spec(spec_from_dict(spec, "truck_leaves.json"))


def _trucks(lay):
    return [t for t in lay.traffic if t.kind == WV.KIND]


def test_a_v4_lane_closure_gets_a_work_vehicle_that_waits_in_the_work_space_and_pulls_out_clear():
    lay = _build()
    (t,) = _trucks(lay)
    assert t.path == "corridor:f0" and t.pull_out in WV.PULL_OUT_M and t.offset > 3.0  # beside the open lane
    assert validate_layout(lay) == []
    centre = next(c.centre for c in lay.corridor if f"corridor:{c.corridor_id}" == t.path)
    poses = WV.pull_out_poses(centre, t.s0, t.offset, t.pull_out)
    rects = WV._rects(lay.devices, lay.props)
    assert WV.clearance(poses, t.length, t.width, rects, WV.walk_points(lay.walks)) >= WV.CLEARANCE
    assert WV.in_lane(poses[-1:, :2], lay.corridor) == "f0"  # it ends in the open lane
    assert _trucks(_build(work_vehicle_exit=False)) == []
    assert [d.__dict__ for d in _build(work_vehicle_exit=False).devices] == [d.__dict__ for d in lay.devices]


def test_the_key_is_checked_and_refused_where_no_truck_can_leave():
    with pytest.raises(InputError, match="props.work_vehicle_exit.*allowed: auto, true, false"):
        _build(work_vehicle_exit="sometimes")
    with pytest.raises(InputError, match="no work space beside an open lane"):
        build_from_spec(spec_from_dict({**SPEC, "family": "lane_shift_return", "work_zone": {},
                                        "props": {"work_vehicle_exit": True}}, "x.json"))
    barrier = {**SPEC, "work_zone": {"device_type": "jersey_barrier"}, "props": {"work_vehicle_exit": True}}
    with pytest.raises(InputError, match="no place at the work space's end"):  # barriers stand end to end
        build_from_spec(spec_from_dict(barrier, "x.json"))


def test_the_validator_refuses_a_truck_whose_pull_out_hits_a_device_or_that_waits_in_the_lane():
    lay = _build()
    (t,) = _trucks(lay)
    centre = next(c.centre for c in lay.corridor if f"corridor:{c.corridor_id}" == t.path)
    x, y, _yaw = WV.pull_out_poses(centre, t.s0, t.offset, t.pull_out)[int(t.pull_out / 2 / WV.SAMPLE_M)]
    broken = copy.deepcopy(lay)
    drum = next(d for d in broken.devices if d.type == "drum")
    drum.x, drum.y = float(x), float(y)  # a drum in its way
    assert any("pull-out passes" in p for p in validate_layout(broken))
    broken = copy.deepcopy(lay)
    next(s for s in broken.traffic if s.kind == WV.KIND).offset = 0.5  # parked in the open lane
    assert any("waits in the open lane f0" in p for p in validate_layout(broken))


def test_the_world_parks_the_truck_where_the_layout_says_and_a_standing_ego_keeps_it_waiting():
    from wzbench import sim
    from wzbench.control import Control

    lay = _build()
    (t,) = _trucks(lay)
    world = sim.compile(lay, 0)
    (tv,) = [v for v in world.traffic if v.kind == WV.KIND]
    centre = next(c.centre for c in lay.corridor if f"corridor:{c.corridor_id}" == t.path)
    poses = WV.pull_out_poses(centre, t.s0, t.offset, t.pull_out, step=0.01)
    assert np.hypot(tv.x - poses[0, 0], tv.y - poses[0, 1]) < 1e-6
    seen = []
    for _ in range(1200):  # the ego creeps, so the truck waits; then drives at its approach speed
        world.step(Control(throttle=0.0, brake=1.0))
        seen.append((tv.x, tv.y, tv.yaw, tv.parked))
    assert all(p for *_, p in seen)  # an ego standing far upstream keeps it waiting


def test_end_to_end_the_expert_follows_the_truck_that_pulls_out_ahead(tmp_path):
    from wzbench.cli import main
    from wzbench.runner.run import RunOptions, run_benchmark

    spec = tmp_path / "truck_leaves.json"
    spec.write_text(json.dumps({**SPEC, "props": {"work_vehicle_exit": True}}))
    out = tmp_path / "set"
    assert main(["scenarios", "author", str(spec), "--out", str(out), "--weathers", "clear_day", "--no-atlas"]) == 0
    run_benchmark(RunOptions(agent="expert", routes=str(out / "routes.xml"), out=str(tmp_path / "run"), workers=0,
                             progress=False, videos="all"))
    rec = json.loads((tmp_path / "run" / "results.json").read_text())["_checkpoint"]["records"][0]
    assert rec["status"] == "Perfect"
    replay = np.load(next((tmp_path / "run" / "videos").glob("*/replay.npz")))
    truck, ego = replay["traffic"][:, 0, :2], replay["ego"][:, :2]
    k = int(np.flatnonzero(np.hypot(*(truck - truck[0]).T) > 0.05)[0])  # it pulled out at tick k ...
    gap = (np.hypot(*(ego[k] - truck[k])) - 0.5 * (6.5 + 4.8)) / replay["ego"][k, 3]
    assert T.PULL_OUT_GAP_S - 0.2 <= gap <= T.PULL_OUT_GAP_S + 1.2  # ... the ego its accepted gap away
    lay = json.loads((out / "layouts" / "truck_leaves.json").read_text())
    t = next(s for s in lay["traffic"] if s["kind"] == WV.KIND)
    centre = next(c["centre"] for c in lay["corridor"] if f"corridor:{c['corridor_id']}" == t["path"])
    path = WV.pull_out_poses(centre, t["s0"], t["offset"], t["pull_out"], step=0.01)[:, :2]
    moving = truck[k:][np.isfinite(truck[k:, 0])]
    on_path = moving[np.hypot(*(moving - path[0]).T) < np.hypot(*(path[-1] - path[0]))]
    assert len(on_path) > 20
    assert max(np.hypot(*(path - q).T).min() for q in on_path) < 0.05  # it drove the layout's pull-out path
