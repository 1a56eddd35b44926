"""The paper's per-frame annotation schema (docs/dataset.md) and its constants.

One JSON per frame::

    {"image_name": "...png",
     "metadata": {"frame_id": 12, "workzone_scenario_number": "...", "Time": "day|dusk|night",
                  "Rain": "no_rain|medium_rain|heavy_rain", "Work_zone_object": "traffic_cone|..."},
     "boundaries": [{"coefficients": [a, b, c, d], "y_range": [x_min, x_max],
                     "boundary_type": "lane_boundary|workzone_boundary|driving_center_line"}, ...],
     "total_boundaries": 5}

y = a x^3 + b x^2 + c x + d in the vehicle frame (x forward, y right, metres), valid for x in `y_range` (the
name is historical: it is the forward range). Extra keys are allowed and ignored by readers of the paper's
data; wzbench adds: per boundary `command` (driving centre lines: the route command the option serves),
`score` (predictions: confidence / objectness), `line_type` (lane boundaries); in metadata `route_command`
(the command the ego's route issues in this frame), `condition`, `town`, `layout_id`, `split`, `ego` (world
pose), `camera` (intrinsics / mount) and `anchors` (the 38-anchor BF++ targets, see wzbench.wave.anchors).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from wzbench.errors import InputError

LANE = "lane_boundary"
WORKZONE = "workzone_boundary"
TRAJECTORY = "driving_center_line"
BOUNDARY_TYPES = (LANE, WORKZONE, TRAJECTORY)
TIMES = ("day", "dusk", "night")
RAINS = ("no_rain", "medium_rain", "heavy_rain")
CONDITIONS = tuple(f"{t}_{r}" for t in TIMES for r in RAINS)  # the dataset's 9 conditions
# annotation ranges (docs/dataset.md): forward range (m) and |y| limit (m) per entity type
RANGES = {LANE: (0.0, 72.0, 15.0), WORKZONE: (0.0, 92.0, 35.0), TRAJECTORY: (0.0, 30.0, 35.0)}

# CARLA WeatherParameters of the data generator (docs/sensors.md, Weather and lighting)
_SUN = {"day": 45.0, "dusk": 10.0, "night": -25.0}
_RAIN = {  # precipitation, deposits, wetness, cloudiness
    "no_rain": (0.0, 0.0, 0.0, 10.0),
    "medium_rain": (50.0, 40.0, 50.0, 70.0),
    "heavy_rain": (90.0, 80.0, 90.0, 90.0),
}


def split_condition(condition: str) -> tuple[str, str]:
    if condition not in CONDITIONS:
        raise InputError("--conditions", "condition", f"unknown {condition!r} (allowed: {', '.join(CONDITIONS)})")
    for t in TIMES:
        if condition.startswith(t + "_"):
            return t, condition[len(t) + 1:]
    raise AssertionError(condition)


def condition_weather(condition: str) -> dict[str, float]:
    """CARLA-style weather parameters for one of the 9 dataset conditions."""
    time, rain = split_condition(condition)
    precip, deposits, wet, cloud = _RAIN[rain]
    return dict(cloudiness=cloud, precipitation=precip, precipitation_deposits=deposits, wetness=wet,
                wind_intensity={"no_rain": 10.0, "medium_rain": 50.0, "heavy_rain": 100.0}[rain], sun_azimuth_angle=-1.0,
                sun_altitude_angle=_SUN[time], fog_density=2.0)


def poly_eval(coefficients, x) -> np.ndarray:
    a, b, c, d = (float(v) for v in coefficients)
    x = np.asarray(x, dtype=float)
    return ((a * x + b) * x + c) * x + d


def fit_cubic(x: np.ndarray, y: np.ndarray) -> list[float]:
    """Least-squares cubic y(x) -> [a, b, c, d]; lower degree (leading zeros) for fewer than 4 points."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    deg = int(min(3, len(x) - 1))
    p = np.polyfit(x, y, deg)  # polyfit scales the Vandermonde columns itself; highest degree first
    coeffs = np.concatenate([np.zeros(3 - deg), p])
    return [float(v) for v in coeffs]


def make_boundary(coefficients, x_min: float, x_max: float, boundary_type: str, **extra) -> dict:
    b = {"coefficients": [float(v) for v in coefficients], "y_range": [float(x_min), float(x_max)],
         "boundary_type": boundary_type}
    b.update({k: v for k, v in extra.items() if v is not None})
    return b


def validate_annotation(doc, source: str = "annotation") -> list[str]:
    """Schema problems of one frame annotation (empty list when it conforms)."""
    problems: list[str] = []
    if not isinstance(doc, dict):
        return [f"{source}: top level must be an object"]
    if not isinstance(doc.get("image_name"), str):
        problems.append(f"{source}: image_name must be a string")
    md = doc.get("metadata")
    if not isinstance(md, dict):
        problems.append(f"{source}: metadata must be an object")
    else:
        for key in ("frame_id", "workzone_scenario_number", "Time", "Rain", "Work_zone_object"):
            if key not in md:
                problems.append(f"{source}: metadata.{key} missing")
        if md.get("Time") not in TIMES:
            problems.append(f"{source}: metadata.Time {md.get('Time')!r} not in {TIMES}")
        if md.get("Rain") not in RAINS:
            problems.append(f"{source}: metadata.Rain {md.get('Rain')!r} not in {RAINS}")
    bs = doc.get("boundaries")
    if not isinstance(bs, list):
        problems.append(f"{source}: boundaries must be a list")
        bs = []
    for i, b in enumerate(bs):
        where = f"{source}: boundaries[{i}]"
        if not isinstance(b, dict):
            problems.append(f"{where} must be an object")
            continue
        co = b.get("coefficients")
        if not (isinstance(co, list) and len(co) == 4 and all(_finite(v) for v in co)):
            problems.append(f"{where}.coefficients must be 4 finite numbers")
        yr = b.get("y_range")
        if not (isinstance(yr, list) and len(yr) == 2 and all(_finite(v) for v in yr) and yr[0] <= yr[1]):
            problems.append(f"{where}.y_range must be [x_min, x_max] with x_min <= x_max")
        if b.get("boundary_type") not in BOUNDARY_TYPES:
            problems.append(f"{where}.boundary_type {b.get('boundary_type')!r} not in {BOUNDARY_TYPES}")
    if doc.get("total_boundaries") != len(bs):
        problems.append(f"{source}: total_boundaries {doc.get('total_boundaries')!r} != {len(bs)} boundaries")
    return problems


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def read_annotation(path: str | Path, strict: bool = True) -> dict:
    """Load one annotation JSON; InputError naming the file for unreadable or (strict) non-conforming ones.

    Non-strict reading (predictions) requires only `boundaries` with coefficients / y_range / boundary_type.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(str(path), "json", f"cannot read annotation ({exc})")
    problems = validate_annotation(doc, str(path))
    if not strict:
        problems = [p for p in problems if "boundaries" in p and "total_boundaries" not in p]
    if problems:
        raise InputError(str(path), "schema", problems[0])
    return doc
