"""Ego dynamics: bicycle turning radius, steering sign, powertrain limits, no reverse unless asked."""
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.sim_fixtures import single_object_layout
from wzbench.control import Control
from wzbench.sim import compile, vehicle as V


def _fit_circle(pts):
    x, y = pts[:, 0], pts[:, 1]
    a = np.column_stack([2 * x, 2 * y, np.ones_like(x)])
    (cx, cy, c), *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
    return cx, cy, math.sqrt(c + cx * cx + cy * cy)


def _world():
    w = compile(single_object_layout(x=5000.0), seed=0, traffic=False)
    w.ego.x, w.ego.y, w.ego.yaw = 0.0, 50.0, 0.0
    return w


def test_turning_radius_matches_bicycle_model():
    for steer in (0.05, 0.2, -0.5):
        w = _world()
        w.ego.speed = 4.0
        pts = []
        for _ in range(200):
            w.step(Control(throttle=0.1, steer=steer))
            pts.append((w.ego.x, w.ego.y))
        cx, cy, r = _fit_circle(np.array(pts))
        delta = steer * math.radians(70.0)
        lr = 2.85 / 2
        expected = math.hypot(lr, 2.85 / math.tan(abs(delta)))  # centre of a bicycle with mid-wheelbase ref
        assert abs(r - expected) / expected < 1e-6, (steer, r, expected)
        assert abs(r - V.turning_radius(steer)) / expected < 1e-9
        # steer > 0 turns towards +y: the circle centre lies on the +y side of the start heading (+x)
        assert (cy > 50.0) == (steer > 0)


def test_steer_sign_and_yaw_convention():
    w = _world()
    w.ego.speed = 5.0
    for _ in range(10):
        w.step(Control(steer=0.3))
    assert w.ego.yaw > 0.0 and w.ego.y > 50.0  # yaw from +x towards +y, i.e. to the right
    assert math.isclose(w.ego.steer_angle, 0.3 * math.radians(70.0))


def test_powertrain_limits():
    w = _world()
    w.step(Control(throttle=1.0))
    assert math.isclose(w.ego.accel, 3.0, rel_tol=1e-9)  # from rest: A_MAX, no resistances yet
    w.ego.speed = 20.0
    w.step(Control(brake=1.0))
    assert -8.0 - 0.12 - 3e-4 * 400 - 0.3 - 1e-9 <= w.ego.accel <= -8.0
    w.ego.speed = 30.0
    w.step(Control(throttle=1.0))
    assert w.ego.accel < 75.0 / 30.0  # power limited and dragged at speed


def test_braking_stops_and_never_reverses():
    w = _world()
    w.ego.speed = 10.0
    x0 = w.ego.x
    for _ in range(60):
        w.step(Control(brake=1.0))
    assert w.ego.speed == 0.0
    stop = w.ego.x - x0
    assert 10.0 ** 2 / (2 * 8.9) < stop < 10.0 ** 2 / (2 * 8.0) + 0.01
    for _ in range(20):
        w.step(Control())
    assert w.ego.x - x0 == stop  # nothing creeps


def test_reverse_only_when_asked():
    w = _world()
    for _ in range(40):
        w.step(Control(throttle=1.0, reverse=True))
    assert -V.REVERSE_V_MAX <= w.ego.speed < -1.0
    assert w.ego.x < 0.0
    for _ in range(40):
        w.step(Control(brake=1.0))
    assert w.ego.speed == 0.0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1), st.floats(-1, 1), st.floats(0, 1)), min_size=1, max_size=30))
def test_forward_gear_speed_never_negative(controls):
    w = _world()
    for th, sr, br in controls:
        w.step(Control(throttle=th, steer=sr, brake=br))
        assert w.ego.speed >= 0.0
        assert math.isfinite(w.ego.x) and math.isfinite(w.ego.yaw)
