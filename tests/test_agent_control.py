"""agents.control: pure pursuit, speed profile, gap keeping, actuation, and the BF++ controller equations."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.control import (BFPPController, PathFollower, actuate, follow_speed, lead_on_path, speed_control,
                            speed_profile)
from wzbench.sim import vehicle as V


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 30.0), st.floats(-6.0, 2.5))
def test_actuate_inverts_the_simulator_powertrain(v, a_des):
    throttle, brake = actuate(v, a_des)
    assert 0.0 <= throttle <= 1.0 and 0.0 <= brake <= 1.0 and not (throttle > 0 and brake > 0)
    v1, _ = V.longitudinal(v, throttle, brake, False, False, 0.05)
    a = (v1 - v) / 0.05
    reachable_max = min(V.A_MAX, V.P_OVER_M / max(v, 1.0)) - V.ROLL - V.AERO * v * v
    if v > 0.5 and a_des <= reachable_max and v1 > 0:
        assert a == pytest.approx(a_des, abs=1e-6)


def test_pure_pursuit_recovers_a_lateral_offset_on_a_straight():
    pts = np.column_stack([np.arange(0, 300.0), np.zeros(300)])
    f = PathFollower(pts)
    x, y, yaw, v = 0.0, 2.0, 0.0, 10.0
    for _ in range(200):
        steer = f.steer(x, y, yaw, v)
        beta = V.slip_angle(steer * V.MAX_STEER)
        x, y, yaw = V.arc_pose(x, y, yaw, beta, v * 0.05)
    assert abs(y) < 0.05 and abs(yaw) < 0.01
    assert f.steer(50.0, 1.0, 0.0, 10.0) < 0  # path to the left (-y): steer left


def test_pure_pursuit_tracks_a_circle_closely():
    r = 60.0
    th = np.arange(0, math.pi, 1.0 / r)
    pts = np.column_stack([r * np.sin(th), r - r * np.cos(th)])  # turning right (+y) from the origin
    f = PathFollower(pts)
    x, y, yaw, v, worst = 0.0, 0.0, 0.0, 8.0, 0.0
    for _ in range(300):
        steer = f.steer(x, y, yaw, v)
        beta = V.slip_angle(steer * V.MAX_STEER)
        x, y, yaw = V.arc_pose(x, y, yaw, beta, v * 0.05)
        worst = max(worst, abs(math.hypot(x, y - r) - r))
    assert worst < 0.3


def test_speed_profile_limits_curvature_and_brakes_ahead():
    pts = np.column_stack([np.arange(0, 200.0), np.zeros(200)])
    limits = np.where(np.arange(200) < 120, 20.0, 10.0)
    v = speed_profile(pts, limits, a_dec=1.5, fraction=1.0)
    assert v[0] == 20.0 and v[150] == 10.0
    assert v[119] == pytest.approx(math.sqrt(10.0 ** 2 + 2 * 1.5 * 1.0))
    assert np.all(np.diff(v)[:119] <= 1e-9)  # monotone approach to the reduction
    r = 25.0
    th = np.arange(0, 1.0, 1.0 / r)
    arc = np.column_stack([r * np.sin(th), r - r * np.cos(th)])
    assert speed_profile(arc, np.full(len(arc), 30.0), a_lat=2.0, fraction=1.0)[len(arc) // 2] == \
        pytest.approx(math.sqrt(2.0 * r), rel=0.05)


def test_follow_speed_and_lead_detection():
    assert follow_speed(4.0, 10.0) == 0.0
    far = follow_speed(100.0, 0.0)
    assert far > follow_speed(30.0, 0.0) > 0.0
    v = follow_speed(30.0, 10.0)  # the kept distance holds: v^2/2b + h v <= room + vl^2/2b
    assert v ** 2 / 5.0 + 1.2 * v == pytest.approx(25.0 + 100.0 / 5.0)
    pts = np.column_stack([np.arange(0, 200.0), np.zeros(200)])
    f = PathFollower(pts)
    f.locate(10.0, 0.0)
    car = SimpleNamespace(x=40.0, y=0.5, yaw=0.0, speed=7.0, length=4.6, width=1.9)
    beside = SimpleNamespace(x=40.0, y=3.6, yaw=0.0, speed=7.0, length=4.6, width=1.9)
    behind = SimpleNamespace(x=2.0, y=0.0, yaw=0.0, speed=7.0, length=4.6, width=1.9)
    gap, v_lead = lead_on_path(f, [beside, behind, car])
    assert gap == pytest.approx(30.0 - 2.45 - 2.3) and v_lead == pytest.approx(7.0)
    assert lead_on_path(f, [beside, behind]) is None


def test_speed_control_holds_the_brake_at_a_stop():
    c = speed_control(0.1, 0.0)
    assert c.brake == 1.0 and c.throttle == 0.0
    assert speed_control(5.0, 10.0).throttle > 0.0 and speed_control(10.0, 5.0).brake > 0.0


# ------------------------------------------------------------------------------------------------ BF++
def test_bfpp_steering_law():
    c = BFPPController()
    y = 1.0
    delta = math.atan2(2 * 2.85 * y, 36 + y * y)
    raw = delta / math.radians(70)
    assert c.steer(y) == pytest.approx(0.4 * raw)  # smoothing from 0
    assert c.steer(y) == pytest.approx(0.6 * 0.4 * raw + 0.4 * raw)
    # the law peaks at y_aim = l: delta = atan(L / l), i.e. about 0.36 (the 0.7 clip is a safety bound)
    peak = BFPPController()
    for _ in range(60):
        s = peak.steer(6.0)
    assert s == pytest.approx(math.atan(2.85 / 6.0) / math.radians(70), rel=1e-6)
    assert abs(BFPPController().steer(-100.0)) < abs(BFPPController().steer(-6.0))
    line = np.array([[0.0, 0.0], [5.0, 1.0], [7.0, 3.0]])
    assert BFPPController.aim_point(line) == pytest.approx(2.0)


def test_bfpp_speed_governor():
    gov = BFPPController.governor
    assert gov(np.zeros((0, 3))) == 8.9
    wall = np.array([[13.0, y, 0.0] for y in np.linspace(-1.2, 1.2, 10)])
    assert gov(wall) == pytest.approx(math.sqrt(2 * 2.0 * (13.0 - 3.0)))
    high = wall + [0, 0, 1.0]  # above z < 0.4: ignored
    assert gov(high) == 8.9
    close = np.array([[2.2, y, 0.0] for y in (-0.5, 0.0, 0.5)])
    assert gov(close) == 0.0
    side = np.array([[10.0, 2.0, 0.0]] * 10)  # outside |y| <= 1.4
    assert gov(side) == 8.9


def test_bfpp_actuation_dead_band():
    act = BFPPController.actuation
    assert act(8.9, 0.0) == (0.75, 0.0)
    assert act(5.0, 4.0) == (pytest.approx(0.55), 0.0)
    assert act(0.1, 5.0) == (0.0, 1.0)  # stop command while moving
    assert act(4.8, 5.0) == (0.0, 0.0)  # coast in the dead band
    assert act(3.0, 5.0) == (0.0, 1.0)  # clip(-0.6 e) = clip(1.2)
    assert act(4.0, 5.0) == (0.0, pytest.approx(0.6))
