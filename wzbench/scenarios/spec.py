"""Layout specs: the small JSON (or YAML) file a person writes to describe one work-zone layout.

:func:`load_spec` reads and checks a spec (every key, unit and range; docs/authoring.md) and returns a
:class:`LayoutSpec`; :func:`build_from_spec` compiles it with the family's recipe. Anything a spec leaves out comes
from the town style and the seed. A value that cannot be honoured is an :class:`InputError` naming the spec file,
the key, the value and the allowed range; nothing is clamped.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from wzbench.errors import InputError
from wzbench.scenarios import model as M
from wzbench.scenarios.layout_io import check_layout_id

TOP_KEYS = ("layout_id", "index", "town_style", "family", "seed", "road", "work_zone", "props", "traffic", "command",
            "route")
ROUTE_KEYS = ("lead_in_s",)
# key: (internal name, low, high) for numbers; units in the key's suffix
ROAD_NUMBERS = {
    "speed_mph": ("speed_mph", 20.0, 75.0),
    "lanes_per_direction": ("lanes_per_direction", 1, 5),
    "lane_width_m": ("lane_width", 3.0, 4.5),
    "shoulder_left_m": ("shoulder_left", 0.0, 4.0),
    "shoulder_right_m": ("shoulder_right", 0.0, 4.0),
    "median_m": ("median", 0.0, 10.0),
}
ROAD_KEYS = (*ROAD_NUMBERS, "two_way", "curve_radius_m", "curves")
CURVE_LENGTH = (10.0, 5000.0)
ZONE_NUMBERS = {  # spec key -> (recipe override or zone name, low, high, where it goes)
    "shift_offset_m": ("shift_offset", 1.0, 3.6, "override"),
    "workspace_length_m": ("workspace_length", 20.0, 400.0, "override"),
    "taper_factor": ("taper_factor", 1.0, 1.5, "override"),
    "lateral_buffer_m": ("face_gap", 0.2, 1.0, "override"),
    "buffer_length_m": ("buffer_length", 0.0, 400.0, "zone"),
    "exit_gap_m": ("exit_gap", 30.0, 400.0, "zone"),
    "speed_limit_mph": ("speed_limit", 10.0, 75.0, "zone"),  # and <= road.speed_mph (recipes.apply_zone_speed)
    "one_lane_taper_m": ("one_lane_taper", 15.24, 30.48, "zone"),  # 50-100 ft, MUTCD Table 6C-3
    "crossover_length_m": ("crossover_length", 10.0, 600.0, "zone"),  # and >= L / 2 of its shift (recipes)
    "downstream_taper_m": ("downstream_taper", 15.24, 152.4, "zone"),  # and <= 100 ft a lane it returns (recipes)
    "junction_distance_m": ("junction_distance", 10.0, 220.0, "zone"),  # and the family's own range (recipes)
}
# work_zone.device_spacing_m: the longest gap between devices' centres, m: at least 10 ft, at most MUTCD 6F.63's
# maximum (1.0 x the speed in mph, in ft, on tapers; 2.0 x along tangents) at the road's speed (recipes; here: 75 mph)
SPACING_KEYS = {"taper_m": ("taper", 3.0, 22.8), "tangent_m": ("tangent", 3.0, 45.6)}
WORKER_KEYS = ("s_m", "d_m", "walk_m")
MAX_WORKERS = 10
TRAFFIC_CONTROLS = ("auto", "flagger", "signal", "none")
ONCOMING_NUMBERS = {"rate_veh_h": ("rate", 30.0, 1500.0), "speed_mph": ("speed", 10.0, 75.0)}
ZONE_KEYS = (*ZONE_NUMBERS, "side", "closed_lanes", "device_type", "arrow_board", "start_in_closed_lane",
             "draw_device_type", "traffic_control", "remark", "device_spacing_m")
# keys only some families can honour (a key set for another family is refused, never ignored)
FAMILY_ONLY = {
    "work_zone.side": ("lane_closure_merge",),
    "work_zone.closed_lanes": ("lane_closure_merge",),
    "work_zone.start_in_closed_lane": ("lane_closure_merge",),
    "work_zone.shift_offset_m": ("lane_shift_return",),
    "work_zone.exit_gap_m": ("exit_ramp",),
    "work_zone.buffer_length_m": tuple(f for f in M.FAMILIES if f != "fork"),
    "work_zone.taper_factor": tuple(f for f in M.FAMILIES if f != "fork"),  # the fork has no taper
    "command": ("fork", "exit_ramp"),
    "work_zone.traffic_control": ("merge_detour_return",),
    "work_zone.remark": ("lane_shift_return",),  # wzbench.scenarios.remarking.FAMILIES
    "work_zone.one_lane_taper_m": ("merge_detour_return",),
    "work_zone.crossover_length_m": ("merge_detour_return",),
    "traffic.oncoming": ("merge_detour_return",),
    "work_zone.device_spacing_m.taper_m": tuple(f for f in M.FAMILIES if f != "fork"),  # the fork has no taper
    "work_zone.downstream_taper_m": tuple(f for f in M.FAMILIES if f not in ("lane_shift_return", "fork")),
    "work_zone.junction_distance_m": ("exit_ramp", "fork"),  # the families whose road splits (model.Junction)
}
FAMILY_ONLY_WHY = {  # why a family cannot use a key, where the family list alone does not say it
    "work_zone.downstream_taper_m": {"lane_shift_return": "its lanes come back through a return taper",
                                     "fork": "its gore has no downstream taper"},
    "work_zone.junction_distance_m": "its road has no junction",
}
COMMANDS = {"fork": ("LEFT", "RIGHT"), "exit_ramp": ("RIGHT", "STRAIGHT")}
# the committed (v2) catalogue's specs: they compile as v2 did, a sign that would stand before the map start left
# out (recipes._signs); every other spec lengthens its approach so that all advance signs stand on the map
CATALOGUE_SPECS = Path(__file__).resolve().parents[2] / "scenarios" / "specs"


RULES = ("v2", "v4")  # how a spec compiles: the v2 catalogue's way, or Scenarios v4's (build_from_spec)


def in_committed_catalogue(source: str) -> bool:
    """Whether a spec file is one of the committed catalogue's (scenarios/specs/*.json)."""
    try:
        return Path(source).resolve().parent == CATALOGUE_SPECS
    except (OSError, ValueError):
        return False


@dataclass
class LayoutSpec:
    """A checked spec: what build_layout needs (road / zone dictionaries use the recipe's names)."""

    source: str
    layout_id: str
    town: str
    family: str
    seed: int
    index: int | None = None
    device_type: str | None = None  # the channelising device the layout must place (its label)
    draw_device_type: str | None = None  # catalogue reproduction: the device type the seed's draws were made with
    overrides: dict = field(default_factory=dict)
    road: dict = field(default_factory=dict)
    zone: dict = field(default_factory=dict)
    lead_in_s: float | None = None  # route.lead_in_s; None: the default (recipes.LEAD_IN_DEFAULT_S, v2: none)


def read_spec_file(path: str | os.PathLike) -> dict:
    """The parsed spec file (JSON, or YAML when the file ends in .yaml/.yml and PyYAML is installed)."""
    source = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise InputError(source, "<file>", f"cannot read spec ({exc.strerror})") from None
    if Path(path).suffix.lower() in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise InputError(source, "<file>", "YAML specs need PyYAML (pip install pyyaml); or write the spec as "
                                               "JSON") from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f"<yaml line {mark.line + 1}>" if mark is not None else "<yaml>"
            raise InputError(source, where, f"not valid YAML ({getattr(exc, 'problem', None) or exc})") from None
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(source, f"<json line {exc.lineno}>", f"not valid JSON ({exc.msg})") from None
    if not isinstance(data, dict):
        raise InputError(source, "<root>", "a spec is an object (mapping) of keys")
    return data


def _unknown(source: str, where: str, got: dict, allowed: tuple) -> None:
    extra = sorted(set(got) - set(allowed))
    if extra:
        raise InputError(source, f"{where}{extra[0]}", f"unknown key (allowed: {', '.join(allowed)})")


def _section(data: dict, key: str, source: str, allowed: tuple) -> dict:
    sec = data.get(key, {})
    if sec is None:
        sec = {}
    if not isinstance(sec, dict):
        raise InputError(source, key, f"expected an object of keys, got {sec!r}")
    _unknown(source, f"{key}.", sec, allowed)
    return sec


def _number(value, source: str, key: str, lo: float, hi: float, integer: bool = False) -> float | int:
    kind = "an integer" if integer else "a number"
    bad = isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not isinstance(value, int))
    if bad or not math.isfinite(value):
        raise InputError(source, key, f"expected {kind} in [{lo}, {hi}], got {value!r}")
    if not lo <= value <= hi:
        raise InputError(source, key, f"{value} is out of range (allowed: {lo}-{hi})")
    return int(value) if integer else float(value)


def _choice(value, source: str, key: str, allowed) -> str:
    if value not in allowed:
        raise InputError(source, key, f"unknown value {value!r} (allowed: {', '.join(map(str, allowed))})")
    return value


def _bool(value, source: str, key: str) -> bool:
    if not isinstance(value, bool):
        raise InputError(source, key, f"expected true or false, got {value!r}")
    return value


def _curves(road: dict, source: str) -> list[tuple[float, float]] | None:
    if "curve_radius_m" in road and "curves" in road:
        raise InputError(source, "road.curves", "give either curve_radius_m or curves, not both")
    if "curve_radius_m" in road:
        r = road["curve_radius_m"]
        r = 0.0 if r is None else _number(r, source, "road.curve_radius_m", -100000.0, 100000.0)
        return [(None, r)]  # the whole road: one arc (+ curves right, - left, 0 straight)
    if "curves" not in road:
        return None
    secs = road["curves"]
    if not isinstance(secs, list) or not secs:
        raise InputError(source, "road.curves", f"expected a list of {{length_m, radius_m}}, got {secs!r}")
    out = []
    for i, sec in enumerate(secs):
        where = f"road.curves[{i}]"
        if not isinstance(sec, dict):
            raise InputError(source, where, f"expected {{length_m, radius_m}}, got {sec!r}")
        _unknown(source, f"{where}.", sec, ("length_m", "radius_m"))
        if "length_m" not in sec:
            raise InputError(source, f"{where}.length_m", "missing required key")
        length = _number(sec["length_m"], source, f"{where}.length_m", *CURVE_LENGTH)
        radius = sec.get("radius_m") or 0.0
        radius = _number(radius, source, f"{where}.radius_m", -100000.0, 100000.0)
        out.append((length, radius))
    return out


def _spacing(value, source: str) -> dict[str, float]:
    """work_zone.device_spacing_m {taper_m, tangent_m} -> {"taper": m, "tangent": m} (the recipe checks each
    against MUTCD 6F.63's maximum at the road's speed)."""
    key = "work_zone.device_spacing_m"
    if not isinstance(value, dict) or not value:
        raise InputError(source, key, f"expected an object {{taper_m, tangent_m}} (either or both), got {value!r}")
    _unknown(source, f"{key}.", value, tuple(SPACING_KEYS))
    return {name: _number(value[k], source, f"{key}.{k}", lo, hi) for k, (name, lo, hi) in SPACING_KEYS.items()
            if k in value}


def _workers(value, source: str, moving: bool) -> list[tuple[float, float, float]]:
    """props.workers: a list of {s_m, d_m, walk_m} -> [(s, d, walk)]; the recipe checks that each lies inside its
    work space. `moving`: props.moving_workers (a walk needs it)."""
    key = "props.workers"
    if not isinstance(value, list) or len(value) > MAX_WORKERS:
        raise InputError(source, key, f"expected a list of at most {MAX_WORKERS} {{s_m, d_m, walk_m}}, got {value!r}")
    out = []
    for i, w in enumerate(value):
        where = f"{key}[{i}]"
        if not isinstance(w, dict):
            raise InputError(source, where, f"expected {{s_m, d_m, walk_m}}, got {w!r}")
        _unknown(source, f"{where}.", w, WORKER_KEYS)
        for k in ("s_m", "d_m"):
            if k not in w:
                raise InputError(source, f"{where}.{k}", "missing required key")
        s = _number(w["s_m"], source, f"{where}.s_m", 0.0, 400.0)
        d = _number(w["d_m"], source, f"{where}.d_m", 0.0, 10.0)
        walk = _number(w.get("walk_m", 0.0), source, f"{where}.walk_m", 0.0, 400.0)
        if walk > 0 and not moving:
            raise InputError(source, f"{where}.walk_m", f"{walk:g} m, but props.moving_workers is false (allowed: 0)")
        out.append((s, d, walk))
    return out


def spec_from_dict(data: dict, source: str = "<spec>") -> LayoutSpec:
    """Check every key of a parsed spec; InputError on the first problem."""
    _unknown(source, "", data, TOP_KEYS)
    for key in ("layout_id", "town_style", "family", "seed"):
        if key not in data:
            raise InputError(source, key, "missing required key")
    layout_id = check_layout_id(data["layout_id"], source, "layout_id")
    town = _choice(data["town_style"], source, "town_style", M.TOWNS)
    family = _choice(data["family"], source, "family", M.FAMILIES)
    seed = _number(data["seed"], source, "seed", 0, 2**63 - 1, integer=True)
    index = None if data.get("index") is None else _number(data["index"], source, "index", 0, 10**6, integer=True)
    road = _section(data, "road", source, ROAD_KEYS)
    zone = _section(data, "work_zone", source, ZONE_KEYS)
    props = _section(data, "props", source, ("parked_cars", "moving_workers", "workers", "work_vehicle_exit"))
    traffic = _section(data, "traffic", source, ("lead_vehicle", "oncoming"))
    route = _section(data, "route", source, ROUTE_KEYS)
    spec = LayoutSpec(source, layout_id, town, family, seed, index)
    if "lead_in_s" in route:
        from wzbench.scenarios.recipes import LEAD_IN_RANGE_S

        spec.lead_in_s = _number(route["lead_in_s"], source, "route.lead_in_s", *LEAD_IN_RANGE_S)
    present = {f"road.{k}" for k in road} | {f"work_zone.{k}" for k in zone} | ({"command"} if "command" in data
                                                                                 else set()) \
        | {f"traffic.{k}" for k in traffic}
    if isinstance(zone.get("device_spacing_m"), dict):
        present |= {f"work_zone.device_spacing_m.{k}" for k in zone["device_spacing_m"]}
    for key, families in FAMILY_ONLY.items():
        if key in present and family not in families:
            why = FAMILY_ONLY_WHY.get(key, "")
            why = why.get(family, "") if isinstance(why, dict) else why
            raise InputError(source, key, f"not used by family {family}{': ' + why if why else ''} (used by: "
                                          f"{', '.join(families)})")
    for key, (name, lo, hi) in ROAD_NUMBERS.items():
        if key in road:
            spec.road[name] = _number(road[key], source, f"road.{key}", lo, hi, integer=isinstance(lo, int))
    if "two_way" in road:
        spec.road["two_way"] = _bool(road["two_way"], source, "road.two_way")
    curves = _curves(road, source)
    if curves is not None:
        spec.road["curves"] = curves
        spec.road["curve_key"] = "road.curve_radius_m" if "curve_radius_m" in road else "road.curves"
    for key, (name, lo, hi, where) in ZONE_NUMBERS.items():
        if key in zone:
            v = _number(zone[key], source, f"work_zone.{key}", lo, hi)
            (spec.overrides if where == "override" else spec.zone)[name] = v
    if "side" in zone:
        spec.overrides["side"] = spec.zone["side"] = _choice(zone["side"], source, "work_zone.side", ("left", "right"))
    if "closed_lanes" in zone:
        lanes = zone["closed_lanes"]
        if not isinstance(lanes, list) or not lanes or not all(isinstance(x, str) for x in lanes):
            raise InputError(source, "work_zone.closed_lanes", f"expected a list of lane names like [\"right\"], "
                                                               f"got {lanes!r}")
        spec.zone["closed_lanes"] = list(lanes)
    if "start_in_closed_lane" in zone:
        spec.overrides["start_in_closed_lane"] = _bool(zone["start_in_closed_lane"], source,
                                                       "work_zone.start_in_closed_lane")
    if "device_type" in zone:
        spec.device_type = _choice(zone["device_type"], source, "work_zone.device_type", M.CHANNELISING_TYPES)
    if "draw_device_type" in zone:
        spec.draw_device_type = _choice(zone["draw_device_type"], source, "work_zone.draw_device_type",
                                        M.CHANNELISING_TYPES)
    if "arrow_board" in zone:
        ab = zone["arrow_board"]
        if ab not in (True, False, "auto"):
            raise InputError(source, "work_zone.arrow_board", f"unknown value {ab!r} (allowed: auto, true, false)")
        spec.zone["arrow_board"] = ab
    if "moving_workers" in props:
        spec.zone["moving_workers"] = _bool(props["moving_workers"], source, "props.moving_workers")
    if "parked_cars" in props:
        spec.zone["parked_cars"] = _bool(props["parked_cars"], source, "props.parked_cars")
    if "work_vehicle_exit" in props:  # v4: a work vehicle pulls out of the work space (scenarios.work_vehicle)
        value = props["work_vehicle_exit"]
        if value not in ("auto", True, False) or isinstance(value, (int, float)) and not isinstance(value, bool):
            raise InputError(source, "props.work_vehicle_exit", f"unknown value {value!r} (allowed: auto, true, false)")
        spec.zone["work_vehicle_exit"] = value
    if "workers" in props:
        spec.zone["workers"] = _workers(props["workers"], source, spec.zone.get("moving_workers", True))
    if "device_spacing_m" in zone:
        spec.zone["device_spacing"] = _spacing(zone["device_spacing_m"], source)
    if "remark" in zone:  # v4 lane shifts re-marked (wzbench.scenarios.remarking): true = "scar"
        rm = zone["remark"]
        if rm not in (True, False, *M.REMOVALS) or isinstance(rm, (int, float)) and not isinstance(rm, bool):
            raise InputError(source, "work_zone.remark", f"unknown value {rm!r} (allowed: true, false, "
                                                         f"{', '.join(M.REMOVALS)})")
        spec.zone["remark"] = "scar" if rm is True else rm
    if "traffic_control" in zone:
        spec.zone["traffic_control"] = _choice(zone["traffic_control"], source, "work_zone.traffic_control",
                                               TRAFFIC_CONTROLS)
    if "oncoming" in traffic:
        onc = traffic["oncoming"]
        if not isinstance(onc, dict):
            raise InputError(source, "traffic.oncoming", f"expected an object of keys, got {onc!r}")
        _unknown(source, "traffic.oncoming.", onc, tuple(ONCOMING_NUMBERS))
        spec.zone["oncoming"] = {name: _number(onc[k], source, f"traffic.oncoming.{k}", lo, hi)
                                 for k, (name, lo, hi) in ONCOMING_NUMBERS.items() if k in onc}
        if "speed" in spec.zone["oncoming"]:
            from wzbench.scenarios.mutcd import MPH

            spec.zone["oncoming"]["speed"] *= MPH
    if "lead_vehicle" in traffic:
        spec.overrides["lead_vehicle"] = _bool(traffic["lead_vehicle"], source, "traffic.lead_vehicle")
    if "command" in data:
        spec.overrides["command"] = _choice(data["command"], source, "command", COMMANDS[family])
    return spec


def load_spec(path: str | os.PathLike) -> LayoutSpec:
    """Read and check one spec file."""
    return spec_from_dict(read_spec_file(path), str(path))


def build_from_spec(spec: LayoutSpec, index: int | None = None, validate: bool = True,
                    rules: str | None = None) -> M.Layout:
    """The layout a spec describes; InputError (naming the spec file) when a value cannot be honoured.

    `rules` (:data:`RULES`): "v2" compiles as the v2 catalogue did (an advance sign that would stand before the map
    start left out, the route's own approach); "v4" fits every advance sign on the map and starts the route
    ``route.lead_in_s`` (default recipes.LEAD_IN_DEFAULT_S) of driving before the farthest one. None: "v2" for the
    committed catalogue's specs (scenarios/specs), "v4" for every other spec."""
    from wzbench.scenarios.recipes import LEAD_IN_DEFAULT_S, build_layout

    idx = spec.index if index is None else index
    if rules is None:
        rules = "v2" if in_committed_catalogue(spec.source) else "v4"
    if rules not in RULES:
        raise InputError("--rules", "rules", f"unknown value {rules!r} (allowed: {', '.join(RULES)})")
    v2 = rules == "v2"
    lead_in = spec.lead_in_s if spec.lead_in_s is not None else (None if v2 else LEAD_IN_DEFAULT_S)
    zone = dict(spec.zone)
    if not v2:
        zone.setdefault("traffic_control", "auto")  # v4: one-lane two-way operations get a flagger or a signal
        zone.setdefault("moving_workers", True)  # v4: the work space's workers walk
        zone.setdefault("crossover", True)  # v4: multi-lane detours cross the median through a crossover
        zone.setdefault("remark", "scar")  # v4: lane shifts re-marked, the old lines ground off (remarking)
        zone.setdefault("work_vehicle_exit", "auto")  # v4: a work vehicle pulls out of the work space where it can
    layout = build_layout(spec.town, spec.family, spec.seed, layout_id=spec.layout_id, index=idx or 0,
                          device_type=spec.draw_device_type or spec.device_type, overrides=dict(spec.overrides),
                          road=dict(spec.road), zone=zone, source=spec.source, validate=validate,
                          advance_signs="drop" if v2 else "fit", lead_in_s=lead_in)
    if spec.device_type is not None and layout.device_type != spec.device_type:
        placed = sorted({d.type for d in layout.devices})
        raise InputError(spec.source, "work_zone.device_type",
                         f"{spec.device_type!r} cannot be the {spec.family} layout's channelising device on this road "
                         f"(it places {', '.join(placed)}) (allowed: a type the family places, e.g. "
                         f"{layout.device_type})")
    return layout
