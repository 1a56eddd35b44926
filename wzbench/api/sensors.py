"""The sensor contract: tracks, sensor types, SensorSpec and the checks an agent's sensor list must pass.

A spec's mount frame is x forward, y right, z up (m), angles in degrees; the per-sensor rules are the
Leaderboard 2.0 ones (wzbench.sensor_rules). docs/sensors.md describes each sensor's data.
"""
from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace

from wzbench import sensor_rules

# --------------------------------------------------------------------------------------------------- tracks
SENSORS = "SENSORS"  # sensor-only: cameras, LiDAR, GNSS, IMU, speedometer
MAP = "MAP"  # privileged: may also ask for the ground-truth sensor (like CARLA's map track)
TRACKS = (SENSORS, MAP)

# ------------------------------------------------------------------------------------------------- sensors
CAMERA = "sensor.camera.rgb"
LIDAR = "sensor.lidar.ray_cast"
GNSS = "sensor.other.gnss"
IMU = "sensor.other.imu"
SPEEDOMETER = "sensor.speedometer"
GROUND_TRUTH = "sensor.privileged.ground_truth"
RADAR = "sensor.other.radar"
OPENDRIVE_MAP = "sensor.opendrive_map"  # MAP track: the layout's OpenDRIVE text at reading_frequency
SENSOR_TYPES = (CAMERA, LIDAR, RADAR, GNSS, IMU, SPEEDOMETER, OPENDRIVE_MAP, GROUND_TRUTH)
RENDERED_TYPES = (CAMERA, LIDAR)  # produced by wzbench.sensors; the others come from the ego state
MAX_CAMERA_PX = 4096


class SensorError(ValueError):
    """The agent's sensor list is invalid: scored as `Agent's sensors were invalid`."""


@dataclass(frozen=True)
class SensorSpec:
    """One sensor of the rig. Mount frame: x forward, y right, z up (m); roll, pitch, yaw in degrees."""

    type: str
    id: str
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    width: int | None = None  # cameras
    height: int | None = None
    fov: float | None = None
    params: dict = field(default_factory=dict)  # type-specific extras (LiDAR channels, range, ...)

    @classmethod
    def from_any(cls, spec) -> "SensorSpec":
        """Accept a SensorSpec or a CARLA-style dict (unknown keys go into `params`)."""
        if isinstance(spec, SensorSpec):
            return spec
        if not isinstance(spec, Mapping):
            raise SensorError(f"a sensor must be a SensorSpec or a dict, got {type(spec).__name__}")
        names = {f.name for f in fields(cls)} - {"params"}
        known = {k: v for k, v in spec.items() if k in names}
        extra = {k: v for k, v in spec.items() if k not in names}
        extra.update(spec.get("params", {}) or {})
        if "type" not in known or "id" not in known:
            raise SensorError(f"sensor {dict(spec)!r} needs 'type' and 'id'")
        return cls(**known, params=extra)

    def to_dict(self) -> dict:
        return asdict(self)


def validate_sensors(specs, track: str) -> list[SensorSpec]:
    """Check an agent's sensor list for its track; raises SensorError naming the sensor and the rule."""
    if track not in TRACKS:
        raise SensorError(f"agent track {track!r} is not one of {', '.join(TRACKS)}")
    if specs is None or isinstance(specs, (str, bytes, Mapping)):
        raise SensorError("sensors() must return a list of sensor specs")
    out: list[SensorSpec] = []
    seen: set[str] = set()
    for raw in specs:
        spec = SensorSpec.from_any(raw)
        where = f"sensor {spec.id!r}"
        if not isinstance(spec.id, str) or not spec.id:
            raise SensorError(f"sensor ids must be non-empty strings, got {spec.id!r}")
        if spec.id in seen:
            raise SensorError(f"{where}: duplicate id")
        seen.add(spec.id)
        if spec.type not in SENSOR_TYPES:
            raise SensorError(f"{where}: unknown type {spec.type!r} (allowed: {', '.join(SENSOR_TYPES)})")
        problem = leaderboard_rules(spec, track)  # wzbench.sensor_rules: the leaderboard's own rules
        if problem:
            raise SensorError(problem)
        if spec.type == GROUND_TRUTH and track != MAP:
            raise SensorError(f"{where}: {GROUND_TRUTH} is privileged and needs track {MAP!r}")
        for name in ("x", "y", "z", "roll", "pitch", "yaw"):
            v = getattr(spec, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise SensorError(f"{where}: {name} must be a finite number, got {v!r}")
        if spec.type == CAMERA:
            for name in ("width", "height"):
                v = getattr(spec, name)
                if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_CAMERA_PX:
                    raise SensorError(f"{where}: {name} must be an integer in [1, {MAX_CAMERA_PX}], got {v!r}")
            if not isinstance(spec.fov, (int, float)) or isinstance(spec.fov, bool) or not 1 <= spec.fov <= 179:
                raise SensorError(f"{where}: fov must be in [1, 179] degrees, got {spec.fov!r}")
        if not isinstance(spec.params, Mapping):
            raise SensorError(f"{where}: params must be a mapping, got {type(spec.params).__name__}")
        out.append(replace(spec, params=copy.deepcopy(dict(spec.params))))  # the harness's own copy
    problem = sensor_rules.check_counts([s.type for s in out])
    if problem:
        raise SensorError(problem)
    return out


def leaderboard_rules(spec: SensorSpec, track: str) -> str | None:
    """The leaderboard's per-sensor rules (type per track, attributes, mount radius) for one spec, or None."""
    if spec.type != GROUND_TRUTH:
        problem = sensor_rules.check_type(spec.id, spec.type, track)
        if problem:
            return problem
    attrs = dict(spec.params) if isinstance(spec.params, Mapping) else {}
    attrs.update(width=spec.width, height=spec.height, fov=spec.fov)
    problem = sensor_rules.check_attributes(spec.id, spec.type, attrs)
    if problem:
        return problem
    pose = [spec.x, spec.y, spec.z]
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pose):
        return sensor_rules.check_mount(spec.id, *map(float, pose))
    return None
