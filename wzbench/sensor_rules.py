"""The CARLA Leaderboard 2.0's sensor rules (leaderboard/autoagents/agent_wrapper.py), for every agent protocol.

Allowed types per track (``sensor.opendrive_map`` on the MAP track only; wzbench's privileged ground truth
likewise), how many of each a suite may hold, how far from the vehicle's origin a sensor may be mounted
(3 m), and the attributes a type cannot do without (a camera's width, height and fov; a radar's horizontal and
vertical fov; the OpenDRIVE reader's reading_frequency). Each check returns the problem as one line, or None.
"""
from __future__ import annotations

import math

CAMERA = "sensor.camera.rgb"
LIDAR = "sensor.lidar.ray_cast"
RADAR = "sensor.other.radar"
GNSS = "sensor.other.gnss"
IMU = "sensor.other.imu"
OPENDRIVE_MAP = "sensor.opendrive_map"
SPEEDOMETER = "sensor.speedometer"
GROUND_TRUTH = "sensor.privileged.ground_truth"

LIMITS = {CAMERA: 8, LIDAR: 2, RADAR: 4, GNSS: 1, IMU: 1, OPENDRIVE_MAP: 1, SPEEDOMETER: 1, GROUND_TRUTH: 1}
SENSORS_TRACK = (CAMERA, LIDAR, RADAR, GNSS, IMU, SPEEDOMETER)
MAP_TRACK = SENSORS_TRACK + (OPENDRIVE_MAP, GROUND_TRUTH)
ALLOWED = {"SENSORS": SENSORS_TRACK, "MAP": MAP_TRACK}
MAX_MOUNT_RADIUS = 3.0  # m, the leaderboard's MAX_ALLOWED_RADIUS_SENSOR
REQUIRED = {CAMERA: ("width", "height", "fov"), RADAR: ("horizontal_fov", "vertical_fov"),
            OPENDRIVE_MAP: ("reading_frequency",)}


def check_type(sensor_id, sensor_type: str, track: str) -> str | None:
    allowed = ALLOWED.get(track, SENSORS_TRACK)
    if sensor_type in allowed:
        return None
    if sensor_type in MAP_TRACK:
        return (f"sensor {sensor_id!r}: {sensor_type} is not allowed on track {track} (it needs track MAP; "
                f"allowed on {track}: {', '.join(allowed)})")
    return f"sensor {sensor_id!r}: unknown type {sensor_type!r} (allowed on track {track}: {', '.join(allowed)})"


def check_attributes(sensor_id, sensor_type: str, attrs: dict) -> str | None:
    """`attrs`: the sensor's attributes, None for those not given."""
    missing = [k for k in REQUIRED.get(sensor_type, ()) if attrs.get(k) is None]
    if missing:
        return (f"sensor {sensor_id!r}: {sensor_type} needs {', '.join(REQUIRED[sensor_type])}; "
                f"missing {', '.join(missing)}")
    for k in ("horizontal_fov", "vertical_fov", "reading_frequency", "range", "points_per_second"):
        v = attrs.get(k)
        if v is None or sensor_type not in (RADAR, OPENDRIVE_MAP):
            continue
        try:
            ok = math.isfinite(float(v)) and float(v) > 0 and (k != "horizontal_fov" or float(v) <= 360) \
                and (k != "vertical_fov" or float(v) <= 180)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            return f"sensor {sensor_id!r}: {k} must be a positive number (fov in degrees), got {v!r}"
    return None


def check_mount(sensor_id, x: float, y: float, z: float) -> str | None:
    r = math.sqrt(x * x + y * y + z * z)
    if r > MAX_MOUNT_RADIUS:
        return (f"sensor {sensor_id!r}: mounted {r:.2f} m from the vehicle's origin; the leaderboard allows at "
                f"most {MAX_MOUNT_RADIUS:g} m")
    return None


def check_counts(types: list[str]) -> str | None:
    for t, limit in LIMITS.items():
        n = types.count(t)
        if n > limit:
            return f"too many {t}: at most {limit} allowed, {n} requested"
    return None
