"""A stand-in `carla` module for machines without the real package: the value types agents build.

VehicleControl, Vector3D, Location, Rotation, Transform, GeoLocation, BoundingBox, WeatherParameters with
CARLA's fields and the methods agents use (distance, dot, forward / right vectors). No Map: OpenDRIVE needs
the real package (``pip install wzbench[carla]``).
"""
from __future__ import annotations

import math
import types


class Vector3D:
    def __init__(self, x=0.0, y=0.0, z=0.0):
        self.x, self.y, self.z = float(x), float(y), float(z)

    def __add__(self, o):
        return type(self)(self.x + o.x, self.y + o.y, self.z + o.z)

    def __sub__(self, o):
        return type(self)(self.x - o.x, self.y - o.y, self.z - o.z)

    def __mul__(self, k):
        return type(self)(self.x * k, self.y * k, self.z * k)

    def dot(self, o) -> float:
        return self.x * o.x + self.y * o.y + self.z * o.z

    def length(self) -> float:
        return math.sqrt(self.dot(self))

    def distance(self, o) -> float:
        return (self - o).length()

    def __repr__(self):
        return f"{type(self).__name__}(x={self.x:.6f}, y={self.y:.6f}, z={self.z:.6f})"


class Location(Vector3D):
    pass


class Rotation:
    def __init__(self, pitch=0.0, yaw=0.0, roll=0.0):
        self.pitch, self.yaw, self.roll = float(pitch), float(yaw), float(roll)

    def get_forward_vector(self) -> Vector3D:
        p, y = math.radians(self.pitch), math.radians(self.yaw)
        return Vector3D(math.cos(p) * math.cos(y), math.cos(p) * math.sin(y), math.sin(p))

    def get_right_vector(self) -> Vector3D:
        y = math.radians(self.yaw)
        return Vector3D(-math.sin(y), math.cos(y), 0.0)

    def __repr__(self):
        return f"Rotation(pitch={self.pitch:.6f}, yaw={self.yaw:.6f}, roll={self.roll:.6f})"


class Transform:
    def __init__(self, location=None, rotation=None):
        self.location = location if location is not None else Location()
        self.rotation = rotation if rotation is not None else Rotation()

    def get_forward_vector(self) -> Vector3D:
        return self.rotation.get_forward_vector()

    def get_right_vector(self) -> Vector3D:
        return self.rotation.get_right_vector()


class VehicleControl:
    def __init__(self, throttle=0.0, steer=0.0, brake=0.0, hand_brake=False, reverse=False,
                 manual_gear_shift=False, gear=0):
        self.throttle, self.steer, self.brake = float(throttle), float(steer), float(brake)
        self.hand_brake, self.reverse = bool(hand_brake), bool(reverse)
        self.manual_gear_shift, self.gear = bool(manual_gear_shift), int(gear)

    def __repr__(self):
        return f"VehicleControl(throttle={self.throttle}, steer={self.steer}, brake={self.brake})"


class GeoLocation:
    def __init__(self, latitude=0.0, longitude=0.0, altitude=0.0):
        self.latitude, self.longitude, self.altitude = float(latitude), float(longitude), float(altitude)


class BoundingBox:
    def __init__(self, location=None, extent=None):
        self.location = location if location is not None else Location()
        self.extent = extent if extent is not None else Vector3D()


class WeatherParameters:
    def __init__(self, **kwargs):
        for k, v in kwargs.items():
            setattr(self, k, float(v))


_MODULE: types.ModuleType | None = None


def module() -> types.ModuleType:
    """The stand-in as a module object (one per process)."""
    global _MODULE
    if _MODULE is None:
        m = types.ModuleType("carla", "wzbench stand-in for the carla package (value types only)")
        for cls in (Vector3D, Location, Rotation, Transform, VehicleControl, GeoLocation, BoundingBox,
                    WeatherParameters):
            setattr(m, cls.__name__, cls)
        m.__wzbench_shim__ = True
        _MODULE = m
    return _MODULE
