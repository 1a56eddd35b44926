"""pymunk space for device contacts: pushable point devices, static barriers, kinematic vehicles.

Only dynamic bodies near a vehicle (or near a moving device) are in the space; the others rest outside it with
their pose kept in the world arrays. Which bodies are in the space is decided by an exact geometric test (see
World._activate), so culled and all-pairs runs perform the same pymunk operations in the same order and give
bit-identical results. The space is stepped only while it holds a dynamic body, in substeps short enough that
no vehicle moves more than SUBSTEP_MAX_DISP per substep (no tunnelling through a 0.36 m cone).

Ground contact is not modelled by pymunk (top-down 2-D): after each tick a Coulomb friction decelerates
every moving device by MU_GROUND * g * dt (and its spin correspondingly); a device at rest below REST_V /
REST_W is snapped to rest. A point device is knocked over once its speed exceeds V_KNOCK; it then lies on its
side (height = its base width), slides with MU_KNOCKED and is run over by vehicles (it keeps colliding with
other devices), so a struck cone gives one contact instead of being shoved along like a snowplough.
"""
from __future__ import annotations

import math

import numpy as np
import pymunk

SUBSTEP_MAX_DISP = 0.1
MAX_SUBSTEPS = 24
MU_GROUND = 0.5
MU_KNOCKED = 0.7
G = 9.81
REST_V = 0.02
REST_W = 0.05
V_KNOCK = 1.5
ELASTICITY = 0.3
VEHICLE_ELASTICITY = 0.8
FRICTION = 0.6
# collision categories: a knocked-over device is run over (no longer collides with vehicles)
CAT_VEHICLE, CAT_DEVICE = 0b01, 0b10
FILTER_VEHICLE = pymunk.ShapeFilter(categories=CAT_VEHICLE, mask=CAT_DEVICE)
FILTER_DEVICE = pymunk.ShapeFilter(categories=CAT_DEVICE, mask=CAT_VEHICLE | CAT_DEVICE)
FILTER_KNOCKED = pymunk.ShapeFilter(categories=CAT_DEVICE, mask=CAT_DEVICE)
ITERATIONS = 10
# masses of movable objects (kg): ballasted traffic-control devices and a sign on a stand
MASS = {"traffic_cone": 4.0, "drum": 25.0, "type3_barricade": 30.0, "vertical_panel": 14.0, "sign": 20.0}


class Physics:
    def __init__(self, xy: np.ndarray, yaw: np.ndarray, length: np.ndarray, width: np.ndarray, types: list[str],
                 mobility: np.ndarray):
        """mobility per object: 0 dynamic, 1 static blocking, 2 not in the space (workers)."""
        self.space = space = pymunk.Space()
        space.iterations = ITERATIONS
        space.gravity = (0.0, 0.0)
        space.damping = 1.0
        self.bodies: dict[int, pymunk.Body] = {}
        self.shape_obj: dict[pymunk.Shape, int] = {}
        self.mass = np.zeros(len(xy))
        statics = []
        for i in range(len(xy)):
            if mobility[i] == 1:
                c, s = math.cos(yaw[i]), math.sin(yaw[i])
                hl, hw = length[i] / 2, width[i] / 2
                verts = [(xy[i, 0] + a * hl * c - b * hw * s, xy[i, 1] + a * hl * s + b * hw * c)
                         for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
                sh = pymunk.Poly(space.static_body, verts)
                sh.friction, sh.elasticity = FRICTION, ELASTICITY
                statics.append(sh)
                self.shape_obj[sh] = i
            elif mobility[i] == 0:
                m = MASS.get(types[i], 10.0)
                self.mass[i] = m
                body = pymunk.Body(m, pymunk.moment_for_box(m, (length[i], width[i])))
                body.position = (float(xy[i, 0]), float(xy[i, 1]))
                body.angle = float(yaw[i])
                sh = pymunk.Poly.create_box(body, (float(length[i]), float(width[i])))
                sh.friction, sh.elasticity = FRICTION, ELASTICITY
                sh.filter = FILTER_DEVICE
                self.bodies[i] = body
                self.shape_obj[sh] = i
        if statics:
            space.add(*statics)
        self.active: list[int] = []  # sorted object indices currently in the space
        self.kinematic: dict[int, pymunk.Body] = {}  # vehicle key -> body
        self.kin_shape: dict[pymunk.Shape, int] = {}

    def add_vehicle(self, key: int, x: float, y: float, yaw: float, length: float, width: float) -> None:
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        body.position, body.angle = (x, y), yaw
        sh = pymunk.Poly.create_box(body, (length, width))
        sh.friction, sh.elasticity = FRICTION, VEHICLE_ELASTICITY
        sh.filter = FILTER_VEHICLE
        self.space.add(body, sh)
        self.kinematic[key] = body
        self.kin_shape[sh] = key

    def remove_vehicle(self, key: int) -> None:
        body = self.kinematic.pop(key)
        for sh in list(body.shapes):
            self.kin_shape.pop(sh, None)
            self.space.remove(sh)
        self.space.remove(body)

    def set_active(self, want: list[int], xy: np.ndarray, yaw: np.ndarray) -> None:
        """Make the set of dynamic bodies in the space exactly `want` (sorted); bodies enter at rest."""
        cur = set(self.active)
        new = set(want)
        for i in sorted(cur - new):
            b = self.bodies[i]
            self.space.remove(b, *b.shapes)
        for i in sorted(new - cur):
            b = self.bodies[i]
            b.position = (float(xy[i, 0]), float(xy[i, 1]))
            b.angle = float(yaw[i])
            b.velocity = (0.0, 0.0)
            b.angular_velocity = 0.0
            self.space.add(b, *b.shapes)
        self.active = sorted(new)

    def step(self, dt: float, n_sub: int, vehicles: list[tuple], ego_key: int):
        """Advance the space by dt in n_sub substeps.

        vehicles: [(key, x0, y0, yaw0, x1, y1, yaw1)] start and end poses of the kinematic bodies over the tick
        (moved along the chord). Returns {object index: [impulse_sum, x, y]} of ego contacts.
        """
        h = dt / n_sub
        for key, x0, y0, a0, x1, y1, a1 in vehicles:
            b = self.kinematic[key]
            b.position, b.angle = (x0, y0), a0
            b.velocity = ((x1 - x0) / dt, (y1 - y0) / dt)
            b.angular_velocity = (a1 - a0) / dt
        ego = self.kinematic.get(ego_key)
        hits: dict[int, list] = {}
        shape_obj = self.shape_obj

        def collect(arb: pymunk.Arbiter) -> None:
            a, b = arb.shapes
            i = shape_obj.get(a if b.body is ego else b)  # the shape that is not the ego's
            if i is None:
                return
            imp = arb.total_impulse
            rec = hits.get(i)
            if rec is None:
                pts = arb.contact_point_set.points
                p = pts[0].point_a if pts else ego.position
                hits[i] = [math.hypot(imp.x, imp.y), p[0], p[1]]
            else:
                rec[0] += math.hypot(imp.x, imp.y)

        for _ in range(n_sub):
            self.space.step(h)
            if ego is not None:
                ego.each_arbiter(collect)
        for key, _x0, _y0, _a0, x1, y1, a1 in vehicles:
            b = self.kinematic[key]
            b.position, b.angle = (x1, y1), a1
            b.velocity, b.angular_velocity = (0.0, 0.0), 0.0
        return hits

    def sync(self, dt: float, xy: np.ndarray, yaw: np.ndarray, vel: np.ndarray, angvel: np.ndarray,
             knocked: np.ndarray, radius: np.ndarray) -> None:
        """Ground friction and rest snapping for active bodies; copy their state into the world arrays."""
        for i in self.active:
            b = self.bodies[i]
            vx, vy = b.velocity
            w = b.angular_velocity
            sp = math.hypot(vx, vy)
            if sp > V_KNOCK and not knocked[i]:
                knocked[i] = True
                for sh in b.shapes:
                    sh.filter = FILTER_KNOCKED
            dec = (MU_KNOCKED if knocked[i] else MU_GROUND) * G * dt
            if sp <= max(dec, REST_V):
                vx = vy = 0.0
            else:
                f = 1.0 - dec / sp
                vx, vy = vx * f, vy * f
            wdec = dec / max(radius[i], 0.05)
            if abs(w) <= max(wdec, REST_W):
                w = 0.0
            else:
                w = w - math.copysign(wdec, w)
            b.velocity = (vx, vy)
            b.angular_velocity = w
            px, py = b.position
            xy[i, 0], xy[i, 1] = px, py
            yaw[i] = b.angle
            vel[i, 0], vel[i, 1] = vx, vy
            angvel[i] = w
