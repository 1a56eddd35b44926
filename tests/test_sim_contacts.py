"""Contact events: one onset per strike, the right class / type / blueprint, crash stops."""
import math

from tests.sim_fixtures import single_object_layout, traffic_layout
from wzbench.control import Control
from wzbench.sim import compile


def _drive(w, ticks, control):
    events = []
    for _ in range(ticks):
        events += w.step(control)
    return events


def _launch(w, speed, x=20.0, y=9.0):
    w.ego.x, w.ego.y, w.ego.yaw, w.ego.speed = x, y, 0.0, speed


def test_cone_strike_gives_exactly_one_onset_event():
    w = compile(single_object_layout("traffic_cone", x=40.0, y=9.0), seed=0, traffic=False)
    _launch(w, 10.0)
    events = _drive(w, 120, Control(throttle=0.3))
    onsets = [e for e in events if e.onset]
    assert len(onsets) == 1, events
    e = onsets[0]
    assert (e.other_id, e.other_class, e.other_type, e.blueprint) == (7, "static", "traffic_cone",
                                                                       "static.prop.trafficcone")
    assert e.impulse > 0.0 and e.ego_speed > 9.0
    assert 39.0 < e.x < 41.0 and abs(e.y - 9.0) < 1.5 and 0.0 < e.z < 1.0
    assert all(ev.other_id == 7 for ev in events)
    # the cone was knocked over and thrown ahead; the ego drove on (a cone does not stop a car)
    assert bool(w.devices.knocked[0]) and w.devices.xy[0, 0] > 41.0
    assert w.ego.x > 60.0 and w.ego.speed > 9.0


def test_slow_push_is_one_continuous_contact():
    w = compile(single_object_layout("drum", x=30.0, y=9.0), seed=0, traffic=False)
    _launch(w, 1.0, x=25.0)
    events = _drive(w, 100, Control(throttle=0.15))
    assert sum(e.onset for e in events) == 1
    assert len(events) > 5  # the contact continued over several ticks
    assert w.devices.xy[0, 0] > 30.5  # pushed along


def test_barrier_crash_stops_the_ego_once():
    w = compile(single_object_layout("jersey_barrier", x=40.0, y=9.0), seed=0, traffic=False)
    _launch(w, 12.0)
    events = _drive(w, 80, Control(throttle=1.0))  # keeps pushing into it
    onsets = [e for e in events if e.onset]
    assert len(onsets) == 1
    e = onsets[0]
    assert (e.other_class, e.other_type, e.blueprint) == ("static", "jersey_barrier", "static.prop.jerseybarrier")
    assert math.isclose(e.impulse, 1500.0 * e.ego_speed) and e.ego_speed > 11.0
    front = w.ego.x + 0.5 * w.ego.length
    assert 40.0 - 3.81 / 2 - 0.05 < front <= 40.0 - 3.81 / 2 + 1e-6  # stopped at the face, not inside
    assert w.devices.xy[0, 0] == 40.0  # static: never moves


def test_worker_is_a_pedestrian_contact():
    w = compile(single_object_layout("worker", x=40.0, y=9.0, prop=True), seed=0, traffic=False)
    _launch(w, 8.0)
    events = _drive(w, 80, Control(throttle=0.2))
    onsets = [e for e in events if e.onset]
    assert [(e.other_id, e.other_class, e.other_type) for e in onsets] == [(500, "pedestrian", "worker")]
    assert onsets[0].blueprint.startswith("walker.")


def test_rear_ending_traffic_is_a_vehicle_contact():
    w = compile(traffic_layout([("slow", "lane:L1", 60.0, 0.0)]), seed=0)
    _launch(w, 15.0, x=30.0, y=1.8)
    events = _drive(w, 60, Control(throttle=1.0))
    onsets = [e for e in events if e.onset]
    assert len(onsets) == 1
    assert (onsets[0].other_id, onsets[0].other_class, onsets[0].blueprint[:8]) == (1000, "vehicle", "vehicle.")
    assert onsets[0].impulse > 0.0
    tv = w.traffic[0]
    assert w.ego.x + 2.45 <= tv.x - tv.length / 2 + 1e-6  # not driven through


def test_near_miss_gives_no_event():
    w = compile(single_object_layout("traffic_cone", x=40.0, y=9.0 + 1.05 + 0.18 + 0.05), seed=0, traffic=False)
    _launch(w, 10.0)
    assert _drive(w, 60, Control(throttle=0.3)) == []
    assert w.devices.xy[0, 0] == 40.0
