"""Ego vehicle: kinematic bicycle with a documented throttle / brake powertrain (docs/sim.md).

Reference point: the footprint centre, which sits at mid-wheelbase (rear axle 1.425 m behind, front axle
1.425 m ahead). Steering: road-wheel angle delta = steer * 70 deg, applied at once (no steering lag);
steer > 0 turns towards +y (right). Slip angle beta = atan(l_r / L * tan(delta)); the centre moves along a
circle of radius l_r / sin(beta) = sqrt(l_r^2 + (L / tan(delta))^2) (the rear axle along L / tan(delta)).
Each tick is integrated exactly along that arc (constant steer over the tick), so the turning radius does not
depend on dt.

Powertrain (per tick, accelerations in m/s^2, v = |speed|):
  drive     = throttle * min(A_MAX, P_OVER_M / max(v, 1))        A_MAX = 3.0, P_OVER_M = 75 W/kg
  resist    = ROLL + AERO * v^2 (only while moving)              ROLL = 0.12, AERO = 3.0e-4 1/m
  engine    = ENGINE_BRAKE * (1 - throttle) (only while moving)  ENGINE_BRAKE = 0.3
  brake     = B_MAX * brake  (B_MAX = 8.0), hand brake adds HAND_BRAKE = 5.0
Brakes and resistances act against the motion and never reverse it (speed stops at 0). Forward gear never
goes backwards; with `Control.reverse` the throttle drives backwards with at most REVERSE_A_MAX = 1.5 up to
REVERSE_V_MAX = 6 m/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wzbench import geometry as G

WHEELBASE = 2.85
LENGTH = 4.9
WIDTH = 2.1
L_REAR = WHEELBASE / 2
MAX_STEER = math.radians(70.0)
A_MAX = 3.0
P_OVER_M = 75.0
ROLL = 0.12
AERO = 3.0e-4
ENGINE_BRAKE = 0.3
B_MAX = 8.0
HAND_BRAKE = 5.0
REVERSE_A_MAX = 1.5
REVERSE_V_MAX = 6.0
MASS = 1500.0


@dataclass
class EgoState:
    x: float
    y: float
    yaw: float  # rad, from +x towards +y
    speed: float = 0.0  # m/s along the heading; < 0 only in reverse
    steer_angle: float = 0.0  # road-wheel angle, rad (+ = right)
    accel: float = 0.0  # longitudinal acceleration of the last tick, m/s^2
    length: float = LENGTH
    width: float = WIDTH
    wheelbase: float = WHEELBASE

    def corners(self) -> np.ndarray:
        return G.rect_corners(self.x, self.y, self.yaw, self.length, self.width)

    def as_tuple(self) -> tuple[float, ...]:
        return (self.x, self.y, self.yaw, self.speed, self.steer_angle, self.accel)


def longitudinal(speed: float, throttle: float, brake: float, hand_brake: bool, reverse: bool,
                 dt: float) -> tuple[float, float]:
    """New speed and distance travelled (signed, along the heading) over one tick."""
    v = abs(speed)
    moving = v > 1e-9
    resist = (ROLL + AERO * v * v + ENGINE_BRAKE * (1.0 - throttle)) if moving else 0.0
    stop = resist + B_MAX * brake + (HAND_BRAKE if hand_brake else 0.0)
    drive = _drive(speed, v, throttle, reverse)
    if not _backwards(speed, drive):
        return _advance(speed, drive - stop, False, dt)
    return _advance(speed, drive + stop, True, dt)  # moving backwards (or starting to, in reverse gear)


def _drive(speed: float, v: float, throttle: float, reverse: bool) -> float:
    """The powertrain's acceleration (signed: negative in reverse gear)."""
    if reverse:
        return -throttle * REVERSE_A_MAX if speed > -REVERSE_V_MAX else 0.0
    return throttle * min(A_MAX, P_OVER_M / max(v, 1.0))


def _backwards(speed: float, drive: float) -> bool:
    """Whether the car moves (or starts to move) backwards this tick."""
    return not (speed > 1e-9 or (speed >= -1e-9 and drive >= 0.0))


def _advance(speed: float, a: float, backwards: bool, dt: float) -> tuple[float, float]:
    """New speed and signed distance after a tick at acceleration `a`: brakes and resistances stop the car and
    never reverse it (forward gear never goes backwards, reverse never forwards); reverse is capped."""
    v_new = speed + a * dt
    if not backwards:
        if v_new < 0.0:
            t_stop = speed / -a if a < 0 else 0.0
            return 0.0, 0.5 * speed * t_stop
        return v_new, 0.5 * (speed + v_new) * dt
    if v_new > 0.0:
        t_stop = -speed / a if a > 0 else 0.0
        return 0.0, 0.5 * speed * t_stop
    if v_new < -REVERSE_V_MAX:
        v_new = -REVERSE_V_MAX
    return v_new, 0.5 * (speed + v_new) * dt


def gripped_step(speed: float, throttle: float, brake: float, hand_brake: bool, reverse: bool, delta: float,
                 limit: float, dt: float) -> tuple[float, float, float]:
    """One tick on a road whose tyres transmit at most `limit` m/s^2 (wzbench.sim.tyres): (new speed, distance
    travelled, slip angle). The tyres' longitudinal demand (drive minus brakes and engine braking) and the
    lateral demand of the steered arc at this speed (v^2 sin(beta) / l_r) are scaled together back onto the
    friction circle; rolling and air resistance act as they do on any road."""
    v = abs(speed)
    moving = v > 1e-9
    resist = (ROLL + AERO * v * v) if moving else 0.0
    braking = (ENGINE_BRAKE * (1.0 - throttle) if moving else 0.0) + B_MAX * brake + (HAND_BRAKE if hand_brake else 0.0)
    drive = _drive(speed, v, throttle, reverse)
    beta = slip_angle(delta)
    lateral = v * v * abs(math.sin(beta)) / L_REAR
    backwards = _backwards(speed, drive)
    tyre = drive + braking if backwards else drive - braking  # signed along the motion's axis
    demand = math.hypot(tyre, lateral)
    if demand > limit:
        scale = limit / demand
        tyre *= scale
        if lateral > 0.0:
            beta = math.copysign(math.asin(min(1.0, lateral * scale * L_REAR / (v * v))), beta)
    return (*_advance(speed, tyre + resist if backwards else tyre - resist, backwards, dt), beta)


def slip_angle(steer_angle: float) -> float:
    return math.atan(L_REAR / WHEELBASE * math.tan(steer_angle))


def yaw_rate(speed: float, steer_angle: float) -> float:
    """The bicycle model's yaw rate v sin(beta) / l_r (rad/s) at road-wheel angle `steer_angle`."""
    return speed * math.sin(slip_angle(steer_angle)) / L_REAR


def arc_pose(x: float, y: float, yaw: float, beta: float, ds: float, frac: float = 1.0):
    """Pose after travelling frac * ds along the bicycle arc with slip angle beta (exact for constant steer)."""
    d = ds * frac
    dyaw = d * math.sin(beta) / L_REAR
    theta = yaw + beta
    if abs(dyaw) < 1e-9:
        return x + d * math.cos(theta), y + d * math.sin(theta), yaw + dyaw
    r = d / dyaw
    return (x + r * (math.sin(theta + dyaw) - math.sin(theta)),
            y + r * (math.cos(theta) - math.cos(theta + dyaw)), yaw + dyaw)


def turning_radius(steer: float) -> float:
    """Radius of the circle the footprint centre follows at constant normalised steer (inf when straight)."""
    beta = slip_angle(steer * MAX_STEER)
    return math.inf if beta == 0 else L_REAR / abs(math.sin(beta))
