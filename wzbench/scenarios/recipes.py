"""Scenario-family recipes (docs/scenarios.md): every length from the MUTCD formulas.

`build_layout(town, family, seed, ...)` draws a road from the town style, lays out the work zone of the
family upstream to downstream in the road frame, and returns a world-frame :class:`Layout`. Parameters
that a caller overrides are range-checked; impossible requests raise :class:`InputError`.
"""
from __future__ import annotations

import dataclasses
import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from wzbench.errors import InputError
from wzbench.scenarios import model as M
from wzbench.scenarios import mutcd, work_vehicle
from wzbench.scenarios.builder import PROP_SIZES, LayoutBuilder, make_route
from wzbench.scenarios.frenet import Profile, ReferenceLine
from wzbench.scenarios.remarking import remark_shift
from wzbench.scenarios.towns import STYLES, RoadDraw, draw_road, reference_segments

EGO_HALF_WIDTH = 1.05
PARAM_RANGES = {
    "taper_factor": (1.0, 1.5),
    "workspace_length": (20.0, 400.0),
    "shift_offset": (1.0, 3.6),
    "face_gap": (0.2, 1.0),
}
MIN_LANES = {"lane_closure_merge": 2, "exit_ramp": 2}
BUFFER_FRACTION = mutcd.BUFFER_FRACTION
# minimum curve radius for a speed: v^2 / (g (e + f)) with e + f = 0.28 (superelevation plus side friction)
CURVE_E_PLUS_F = 0.28
ZONE_SPEED_MIN_MPH = 10.0  # work_zone.speed_limit_mph: at least this, at most the road's posted speed
ADVANCE_SIGNS = ("drop", "fit")  # what a recipe does with an advance sign that would stand before the map start
# Seconds of driving at the approach speed between a route's start and its farthest advance warning sign: every
# spec outside the v2 catalogue gets this unless it says otherwise (spec key route.lead_in_s), so the ego passes
# every sign meant for it (sign C, B, A, then the transition); the v2 catalogue keeps its starts (None).
LEAD_IN_DEFAULT_S = 5.0
# one-lane two-way operations (v4): "auto" puts flaggers on a one-lane section up to this long (they see or hear
# each other from end to end, MUTCD 6C.11), a temporary signal on a longer one (TA-12): a documented engineering
# choice, not a MUTCD number
FLAGGER_MAX_SECTION = 250.0
ONCOMING_RATE_VEH_H = (150.0, 450.0)  # drawn oncoming volume of a two-lane road with a flagger / signal
PLATOON_SPACING_S = 1.8  # s between the vehicles of an oncoming platoon (released from an upstream queue)
PLATOON_MAX = 6
GREEN_MIN_S = 10.0
CROSS_LEAD = 10.0  # m: a route through a median crossover starts to move over this far before its devices
STARTUP_S, SATURATION_HEADWAY_S = 2.0, 2.0  # HCM: start-up lost time and saturation headway of a queue
LEAD_IN_RANGE_S = (2.0, 30.0)
MAP_BEFORE_ROUTE = 10.0  # m of road modelled behind a route that starts before its signs
LEAD_IN_MARGIN = 5.0  # m more than lead_in_s at the approach speed, measured on the reference line: an inner lane
# of a curve is shorter (0.8 % for a lane 7 m inside a 900 m radius), the route must still drive the full lead-in
DEVICE_SPACING_MIN = 3.0  # m (10 ft): work_zone.device_spacing_m's practical minimum (two drums never touch)
EXIT_AT = 0.55  # the ramp leaves the right lane this far into the exit gap (of its length)
EXIT_GAP = (30.0, 400.0)  # m, work_zone.exit_gap_m
FORK_SPLIT = (70.0, 200.0)  # m over which a fork's branches separate: drawn 70-110, a spec's nose distance up to 200
FORK_NOSE_MIN = 10.0  # m: the gore nose stands at least this far after the split


def stated_down(bound: float, digits: int) -> float:
    """An upper bound as a refusal states it, rounded down (so that the stated bound itself keeps the rule)."""
    return math.floor(float(bound) * 10**digits + 1e-9) / 10**digits


def stated(bound: float, digits: int) -> float:
    """A bound that depends on the road, as a refusal states it (rounded to `digits` decimals): a value is checked
    against the stated bound, so the range accepts its own bounds (103.7 is not below "103.7" because the rule
    gives 103.714). The validator's placement tolerance (1 m) covers the rounding."""
    return round(float(bound), digits)


@dataclass
class RecipeParams:
    """Drawn (or overridden) recipe parameters, recorded in layout.params."""

    taper_factor: float
    workspace_length: float
    device_type: str
    side: str
    face_gap: float
    shift_offset: float
    start_in_closed_lane: bool
    lead_vehicle: bool
    command: str
    extra: dict = field(default_factory=dict)


def _check_override(name: str, value, allowed) -> None:
    src = "recipe parameters"
    if isinstance(allowed, tuple) and len(allowed) == 2 and all(isinstance(a, float) for a in allowed):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise InputError(src, name, f"expected a number in [{allowed[0]}, {allowed[1]}], got {value!r}")
        if not allowed[0] <= value <= allowed[1]:
            raise InputError(src, name, f"must be in [{allowed[0]}, {allowed[1]}], got {value!r}")
    elif value not in allowed:
        raise InputError(src, name, f"unknown value {value!r} (allowed: {', '.join(map(str, allowed))})")


def draw_params(rng: np.random.Generator, family: str, road: RoadDraw, device_type: str | None,
                overrides: dict) -> RecipeParams:
    style = road.style
    p = RecipeParams(
        taper_factor=float(rng.uniform(1.0, 1.5)),
        workspace_length=float(rng.uniform(*style.workspace_length)),
        device_type=device_type or str(rng.choice(M.CHANNELISING_TYPES)),
        side=str(rng.choice(["left", "right"])),
        face_gap=float(rng.uniform(0.25, 0.5)),
        shift_offset=float(rng.uniform(1.0, min(3.6, road.lane_width))),
        start_in_closed_lane=bool(rng.random() < 0.6),
        lead_vehicle=bool(rng.random() < 0.4),
        command=str(rng.choice(["LEFT", "RIGHT"] if family == "fork" else ["RIGHT", "STRAIGHT"])),
    )
    allowed = {
        **PARAM_RANGES,
        "device_type": M.CHANNELISING_TYPES,
        "side": ("left", "right"),
        "start_in_closed_lane": (True, False),
        "lead_vehicle": (True, False),
        "command": ("LEFT", "RIGHT") if family == "fork" else ("RIGHT", "STRAIGHT"),
    }
    for name, value in overrides.items():
        if name not in allowed:
            raise InputError("recipe parameters", name, f"unknown parameter (allowed: {', '.join(sorted(allowed))})")
        _check_override(name, value, allowed[name])
        setattr(p, name, type(getattr(p, name))(value))
    return p


def _point_type(p: RecipeParams, rng) -> str:
    """Channelising device for tapers: the layout's type if it is a point device, else cones or drums."""
    if p.device_type in ("traffic_cone", "drum", "vertical_panel"):
        return p.device_type
    return str(rng.choice(["traffic_cone", "drum"]))


def _tangent_type(p: RecipeParams) -> str:
    return "drum" if p.device_type == "type3_barricade" else p.device_type


def _offset(dtype: str, gap: float) -> float:
    """Lateral distance from a protected lane edge to the centre of a device line."""
    return gap + M.DEVICE_SIZES[dtype][1] / 2


class _Plan:
    """Shared state of one recipe run."""

    def __init__(self, town: str, family: str, seed: int, overrides: dict, device_type: str | None,
                 road_spec: dict | None = None, zone_spec: dict | None = None, source: str = "recipe parameters",
                 advance_signs: str = "drop", lead_in_s: float | None = None):
        if town not in STYLES:
            raise InputError("recipe parameters", "town", f"unknown value {town!r} (allowed: {', '.join(M.TOWNS)})")
        if family not in M.FAMILIES:
            raise InputError("recipe parameters", "family",
                             f"unknown value {family!r} (allowed: {', '.join(M.FAMILIES)})")
        self.town, self.family, self.seed = town, family, seed
        self.source = source
        if advance_signs not in ADVANCE_SIGNS:
            raise InputError("recipe parameters", "advance_signs",
                             f"unknown value {advance_signs!r} (allowed: {', '.join(ADVANCE_SIGNS)})")
        self.advance_signs = advance_signs
        self.lead_in_s = None if lead_in_s is None else float(lead_in_s)
        self.oncoming = dict((zone_spec or {}).get("oncoming") or {})  # spec traffic.oncoming: rate veh/h, speed m/s
        self.asked = set(overrides)  # recipe parameters the caller set (honoured or refused, never clamped)
        self.road_spec, self.zone = dict(road_spec or {}), dict(zone_spec or {})
        self.rng = np.random.default_rng(seed)
        style = STYLES[town]
        need = MIN_LANES.get(family, 1)
        if max(style.lanes_per_direction) < need and "lanes_per_direction" not in self.road_spec:
            raise InputError("recipe parameters", "family",
                             f"{family} needs >= {need} lanes per direction; {town} has "
                             f"{max(style.lanes_per_direction)}")
        one_way = family in ("fork", "exit_ramp") or style.freeway
        if "two_way" in self.road_spec:
            one_way = not self.road_spec["two_way"]
        min_shoulder = 1.0 if family in ("lane_shift_return", "straight_within_lane") else 0.0
        self.road = draw_road(style, self.rng, one_way=one_way, min_lanes=need, min_shoulder=min_shoulder)
        if self.road_spec:
            self.road = apply_road_spec(self.road, self.road_spec, family, source)
        if "speed_limit" in self.zone:
            self.road = apply_zone_speed(self.road, self.zone["speed_limit"], source)
        self.p = draw_params(self.rng, family, self.road, device_type, overrides)
        r = self.road
        self.v = r.speed
        self.L = lambda w: mutcd.taper_length(w, self.v)  # noqa: E731
        self.taper_spacing = mutcd.taper_spacing_max(self.v)
        self.tangent_spacing = mutcd.tangent_spacing_max(self.v)
        self.spacing = self.device_spacing()
        self.buffer = mutcd.buffer_length(self.v) * float(self.rng.uniform(1.0, 1.2))
        if "buffer_length" in self.zone:
            frac = BUFFER_FRACTION[family]
            need = stated(frac * mutcd.buffer_length(self.v), 1)
            if self.zone["buffer_length"] < need - 1e-9:
                raise InputError(source, "work_zone.buffer_length_m",
                                 f"{self.zone['buffer_length']} m is below {family}'s rule {frac:g} B = {need:.1f} m at "
                                 f"{self.v / mutcd.MPH:.0f} mph (MUTCD Table 6C-2) (allowed: {need:.1f}-400)")
        self.lane_change = max(30.0, 3.2 * r.zone_speed)
        self.approach = float(self.rng.uniform(200, 280) if style.freeway else self.rng.uniform(110, 160))
        rtype = mutcd.road_type(self.v, style.freeway, style.urban)
        self.signs = mutcd.SIGN_SPACING[rtype]
        self.rtype = rtype

    def device_spacing(self) -> dict[str, float]:
        """The spec's work_zone.device_spacing_m ({"taper", "tangent"}: the longest gap between devices, m), each at
        most MUTCD 6F.63's maximum at the road's speed (1.0 / 2.0 x the speed in mph, in ft)."""
        asked = dict(self.zone.get("device_spacing") or {})
        rules = {"taper": (self.taper_spacing, "1.0"), "tangent": (self.tangent_spacing, "2.0")}
        for cls, want in asked.items():
            top, times = stated_down(rules[cls][0], 1), rules[cls][1]
            if want > top + 1e-9:
                raise InputError(self.source, f"work_zone.device_spacing_m.{cls}_m",
                                 f"{want:g} m is above the maximum spacing on a {cls} at {self.v / mutcd.MPH:.0f} mph "
                                 f"({times} x the speed in mph, in ft; MUTCD 6F.63) (allowed: "
                                 f"{DEVICE_SPACING_MIN:.1f}-{top:.1f})")
        return asked

    def downstream_taper(self, lanes: int) -> float:
        """Length of a downstream taper returning `lanes` lanes (or a shoulder): drawn 15-30 m, or the spec's
        work_zone.downstream_taper_m, at most 100 ft a lane (MUTCD Table 6C-3). Drawn either way, so that the rest
        of the layout does not move."""
        drawn = float(self.rng.uniform(*mutcd.DOWNSTREAM_TAPER))
        if "downstream_taper" not in self.zone:
            return drawn
        want = float(self.zone["downstream_taper"])
        top = stated_down(mutcd.DOWNSTREAM_TAPER_RULE[1] * max(1, lanes), 2)
        if want > top + 1e-9:
            raise InputError(self.source, "work_zone.downstream_taper_m",
                             f"{want:g} m is above 100 ft a lane for the {max(1, lanes)} lane(s) it returns (MUTCD "
                             f"Table 6C-3) (allowed: {mutcd.DOWNSTREAM_TAPER_RULE[0]:.2f}-{top:.2f})")
        return want

    def buf(self, family: str) -> float:
        """Longitudinal buffer length of `family`: the spec's buffer_length_m, else the drawn B x fraction."""
        if "buffer_length" in self.zone:
            return float(self.zone["buffer_length"])
        return self.buffer * BUFFER_FRACTION[family]

    def reference(self, style, rng, upstream: float, zone: float, downstream: float,
                  straight_zone: bool = False) -> list[M.RefSegment]:
        """The reference line's pieces: the town style's (always drawn, so the seed's other draws do not move),
        replaced by the spec's curve sections when it gives them (a straight piece completes the road)."""
        segs = reference_segments(style, rng, upstream, zone, downstream, straight_zone=straight_zone)
        curves = self.road_spec.get("curves")
        if curves is None:
            return segs
        need = sum(seg.length for seg in segs)
        out = [M.RefSegment("straight" if not radius else "arc", float(need if length is None else length),
                            0.0 if not radius else 1.0 / float(radius)) for length, radius in curves]
        have = sum(seg.length for seg in out)
        if have < need:
            out.append(M.RefSegment("straight", float(need - have), 0.0))
        return out

    def stations_start(self, upstream: float = 0.0) -> float:
        """Station of the transition (first taper): room for all three advance signs upstream. `upstream`: the
        length of what stands before the transition and the signs are measured from (a shoulder taper); it
        lengthens the approach only when the plan fits every sign (`advance_signs="fit"`), so that the v2
        catalogue's layouts stay as they are."""
        if self.lead_in_s is not None:  # the route starts lead_in_s of driving before sign C, on the map
            return sum(self.signs) + upstream + max(40.0, self.lead_in_s * self.v + LEAD_IN_MARGIN + MAP_BEFORE_ROUTE)
        return sum(self.signs) + 40.0 + (upstream if self.advance_signs == "fit" else 0.0)

    def one_lane_control(self, n: int) -> str | None:
        """The traffic control of a one-lane two-way operation (work_zone.traffic_control: auto, flagger, signal,
        none; v4 default auto, v2 none): None, "flagger" or "signal" ("auto" decides with the section length)."""
        want = self.zone.get("traffic_control")
        if want in (None, "none"):
            return None
        if n != 1 or not self.road.two_way:
            if want != "auto":
                raise InputError(self.source, "work_zone.traffic_control",
                                 f"{want!r} needs a two-lane two-way road (allowed with lanes_per_direction 1 and "
                                 f"two_way true; this road has {n} lane(s) a direction"
                                 f"{'' if self.road.two_way else ', one-way'})")
            return None
        return want

    def crossover(self, n: int) -> bool:
        """Whether a multi-lane detour crosses the median through a crossover (TA-39): v4 (work_zone.crossover,
        default true there) on a road with two or more lanes a direction; a crossover_length_m elsewhere is
        refused."""
        want = bool(self.zone.get("crossover", False))
        if "crossover_length" in self.zone and not (want and n >= 2):
            raise InputError(self.source, "work_zone.crossover_length_m", "a median crossover needs a two-way road "
                             "with two or more lanes a direction, under the v4 rules (allowed there only)")
        return want and n >= 2

    def route_start(self, s_default: float, s_signs: float) -> float:
        """Station of the route's start: `s_default` (the recipe's approach before its first element), or with a
        lead-in, earlier still when needed, so that lead_in_s of driving lie before the farthest advance sign
        (the signs are measured back from `s_signs`)."""
        if self.lead_in_s is None:
            return s_default
        return min(s_default, s_signs - sum(self.signs) - self.lead_in_s * self.v - LEAD_IN_MARGIN)


def apply_zone_speed(road: RoadDraw, mph: float, source: str) -> RoadDraw:
    """The drawn road with the spec's work-zone speed limit (work_zone.speed_limit_mph): at least
    ZONE_SPEED_MIN_MPH, at most the road's posted speed (the default is 10 mph below it, at least 20)."""
    posted = stated(road.speed / mutcd.MPH, 1)
    if not ZONE_SPEED_MIN_MPH <= mph <= posted + 1e-9:
        why = f"above the road's posted {posted:g} mph" if mph > posted else "too low"
        raise InputError(source, "work_zone.speed_limit_mph",
                         f"{mph:g} mph is {why} (allowed: {ZONE_SPEED_MIN_MPH:g}-{posted:g}, at most the road's "
                         "posted speed)")
    return dataclasses.replace(road, zone_speed=mutcd.mph(float(mph)))


def apply_road_spec(road: RoadDraw, spec: dict, family: str, source: str) -> RoadDraw:
    """The drawn road with the spec's road values put in; InputError (naming `source` and the spec key) for a value
    the family cannot use."""
    changes = {}
    if "speed_mph" in spec:
        v = float(spec["speed_mph"])
        changes.update(speed=mutcd.mph(v), zone_speed=mutcd.mph(max(20.0, v - 10.0)))
    if "lanes_per_direction" in spec:
        n, need = int(spec["lanes_per_direction"]), MIN_LANES.get(family, 1)
        if n < need:
            raise InputError(source, "road.lanes_per_direction", f"{family} needs >= {need} lanes per direction, got {n}"
                                                                 f" (allowed: {need}-5)")
        changes["lanes_per_direction"] = n
    if "lane_width" in spec:
        changes["lane_width"] = float(spec["lane_width"])
    if "two_way" in spec:
        if spec["two_way"] and family in ("fork", "exit_ramp"):
            raise InputError(source, "road.two_way", f"{family} is built on a one-way carriageway (allowed: false)")
        changes["two_way"] = bool(spec["two_way"])
    two_way = changes.get("two_way", road.two_way)
    if "median" in spec:
        if spec["median"] > 0 and not two_way:
            raise InputError(source, "road.median_m", f"a median needs a two-way road, got {spec['median']} "
                                                      "(allowed: 0 on a one-way road)")
        changes["median"] = float(spec["median"])
    elif not two_way:
        changes["median"] = 0.0
    for key, name in (("shoulder_right", "shoulder_right_m"), ("shoulder_left", "shoulder_left_m")):
        if key in spec:
            changes[key] = float(spec[key])
    if family in ("lane_shift_return", "straight_within_lane"):
        for key in ("shoulder_right", "shoulder_left"):
            if key in spec and spec[key] < 1.0:
                raise InputError(source, f"road.{key}_m", f"{family} needs a shoulder >= 1.0 m, got {spec[key]} "
                                                          "(allowed: 1.0-4.0)")
    out = dataclasses.replace(road, **changes)
    curves = spec.get("curves")
    if curves:
        r_min = max(30.0, out.speed**2 / (9.81 * CURVE_E_PLUS_F))
        reach = max(abs(out.left_edge - out.shoulder_left), out.forward_right_edge + out.shoulder_right) + 10.0
        for i, (_length, radius) in enumerate(curves):
            if radius and abs(radius) < stated(max(r_min, reach), 0) - 1e-9:
                key = spec.get("curve_key", "road.curve_radius_m")
                where = key if key == "road.curve_radius_m" else f"{key}[{i}].radius_m"
                raise InputError(source, where, f"|radius| {abs(radius)} m is below the minimum "
                                                f"{max(r_min, reach):.0f} m for {out.speed / mutcd.MPH:.0f} mph "
                                                f"(v^2 / (g (e + f)), e + f = {CURVE_E_PLUS_F}) (allowed: "
                                                f">= {max(r_min, reach):.0f}, or 0 for straight)")
    return out


def _lanes(b: LayoutBuilder, r: RoadDraw, forward_profiles: dict[int, Profile] | None = None,
           oncoming_profiles: dict[int, Profile] | None = None) -> None:
    """Map lanes: forward, oncoming and shoulders. Profiles default to the map's constant offsets."""
    n, w = r.lanes_per_direction, r.lane_width
    for i in range(n):
        prof = (forward_profiles or {}).get(i, Profile.constant(r.forward_centre(i)))
        left = ("solid_yellow" if r.median > 0 else "double_yellow") if (i == 0 and r.two_way) else \
            ("solid_yellow" if i == 0 else "dashed_white")
        right = "solid_white" if i == n - 1 else "dashed_white"
        b.add_lane(f"f{i}", "travel", 1, w, prof, left, right)
    if r.two_way:
        for j in range(n):
            prof = (oncoming_profiles or {}).get(j, Profile.constant(r.oncoming_centre(j)))
            # seen along the reference direction: left side is the outer edge
            left = "solid_white" if j == n - 1 else "dashed_white"
            right = ("solid_yellow" if r.median > 0 else "double_yellow") if j == 0 else "dashed_white"
            b.add_lane(f"o{j}", "travel", -1, w, prof, left, right)
    if r.shoulder_right >= 1.0:
        b.add_lane("shoulder_r", "shoulder", 1, r.shoulder_right,
                   Profile.constant(r.forward_right_edge + r.shoulder_right / 2), "solid_white", "none")
    if r.shoulder_left >= 1.0:
        d = r.left_edge - r.shoulder_left / 2
        b.add_lane("shoulder_l", "shoulder", -1 if r.two_way else 1, r.shoulder_left, Profile.constant(d),
                   "none", "solid_white" if r.two_way else "solid_yellow")


def _signs(b: LayoutBuilder, plan: _Plan, s_t0: float, d_sign: float) -> None:
    """Three advance warning signs: the first (nearest) A before the transition, the second B before it, the third
    C before that (MUTCD Table 6C-1), placed farthest first. A plan that fits every sign (`advance_signs="fit"`,
    every spec outside the committed catalogue) has lengthened its approach for them (_Plan.stations_start); a
    sign that still would stand upstream of the road's start is refused with the reason. The v2 catalogue's plans
    (`"drop"`) leave such a sign out, beyond the modelled map, with its object id reserved so that later ids do
    not move: five of its freeway closures have two signs."""
    a, bb, c = plan.signs
    for name, s in (("C", s_t0 - a - bb - c), ("B", s_t0 - a - bb), ("A", s_t0 - a)):
        if s < 0.0:
            if plan.advance_signs == "fit":
                raise InputError(plan.source, "<layout>",
                                 f"advance warning sign {name} would stand {-s:.1f} m before the map start (signs "
                                 f"{a:g}, {bb:g}, {c:g} m apart for {plan.rtype}, MUTCD Table 6C-1) and the "
                                 f"{plan.family} recipe cannot lengthen its approach for it (allowed: a layout whose "
                                 "signs all stand on the map)")
            b.reserve_id()
            continue
        b.sign("advance_sign", s, d_sign)


def _lane_change(d_from: float, d_to: float, s_end: float, length: float) -> Profile:
    return Profile([(s_end - length, d_from), (s_end, d_to)], ["smooth"])


def _finish(plan: _Plan, b: LayoutBuilder, layout_id: str, index: int, route_option: str,
            command_marks: list[tuple[float, str]], s_route0: float, s_t0: float, s_zone_end: float,
            closed_lane_ids: list[str], side: str, offset: float) -> M.Layout:
    """Assemble the Layout: route along the chosen option, work-zone record, parked cars, params."""
    opt = next(o for o in b.options if o.option_id == route_option)
    route = make_route(opt, [(d - s_route0, c) for d, c in command_marks], trigger_s=max(5.0, s_t0 - 60 - s_route0))
    r = plan.road
    parked = plan.zone.get("parked_cars", r.style.parked_cars)
    if parked and r.shoulder_right < 2.0:
        if "parked_cars" in plan.zone:
            raise InputError(plan.source, "props.parked_cars", f"parked cars need a right shoulder >= 2.0 m, the road "
                                                               f"has {r.shoulder_right:.2f} m (allowed: false, or "
                                                               "shoulder_right_m >= 2.0)")
        parked = False
    if parked:
        d = r.forward_right_edge + r.shoulder_right / 2
        for s in np.arange(s_route0 + 10, s_t0 - 40, 12.0):
            if plan.rng.random() < 0.5:
                b.prop("parked_car", float(s), d)
        for s in np.arange(s_zone_end + 40, b.ref.length - 10, 12.0):
            if plan.rng.random() < 0.5 and plan.family not in ("fork", "exit_ramp"):
                b.prop("parked_car", float(s), d)
    _arrow_boards(plan, b)
    _check_spacing_placed(plan, b)
    moving = bool(plan.zone.get("moving_workers"))  # v4: drawn last, v2 draws unmoved (a spec's walk_m walks)
    walks = b.walks(plan.rng, drawn=moving) if moving or b.asked_walks else []
    _work_vehicle_exit(plan, b, walks)
    closed = np.vstack(b.closed_polys) if len(b.closed_polys) == 1 else _merge_polys(b.closed_polys)
    wz = M.WorkZone(speed_limit=r.zone_speed, approach_speed=r.speed, side=side, offset=offset,
                    closed_lane_ids=closed_lane_ids, elements=b.elements, closed_area=closed.tolist())
    for lane in b.lanes:
        if lane.lane_id in closed_lane_ids:
            lane.closed = [[s_t0, s_zone_end]]
    x0, y0, yaw0 = b.ref.pose(np.array([0.0]))
    road = M.Road(reference=b.ref.segments, lanes=b.lanes, speed_limit=r.speed, two_way=r.two_way,
                  shoulder_left=r.shoulder_left, shoulder_right=r.shoulder_right,
                  origin=[float(x0[0]), float(y0[0]), float(np.degrees(yaw0[0]))], junctions=plan_junctions(b))
    p = plan.p
    params = {
        "taper_factor": p.taper_factor, "workspace_length": p.workspace_length, "side": p.side,
        "face_gap": p.face_gap, "shift_offset": p.shift_offset, "start_in_closed_lane": p.start_in_closed_lane,
        "lead_vehicle": p.lead_vehicle, "command": route.commands[-1][1] if plan.family in ("fork", "exit_ramp") else "LANEFOLLOW",
        "lanes_per_direction": r.lanes_per_direction, "lane_width": r.lane_width, "approach_speed_mph":
        round(r.speed / mutcd.MPH), "zone_speed_mph": round(r.zone_speed / mutcd.MPH), "median": r.median,
        "road_type": plan.rtype, **p.extra,
    }
    return M.Layout(schema_version=M.SCHEMA_VERSION, layout_id=layout_id, index=index, town=plan.town,
                    family=plan.family, seed=plan.seed, device_type=placed_label(p.device_type, b.devices), road=road, work_zone=wz,
                    devices=b.devices, props=b.props, corridor=b.corridor, trajectory_options=b.options,
                    route=route, traffic=b.traffic, params=params, walks=walks)


WORK_VEHICLE_EXIT_FAMILIES = ("lane_closure_merge",)  # a work space beside an open lane of the route's direction


def _work_vehicle_exit(plan: _Plan, b: LayoutBuilder, walks: list[M.Walk]) -> None:
    """v4 (props.work_vehicle_exit: auto, true, false): a work vehicle parked at the work space's downstream end
    that pulls out into the open lane beside it (wzbench.scenarios.work_vehicle), at the first spot, from the
    downstream end, where it stands and pulls out clear of everything; `auto` leaves it out where none is clear,
    `true` refuses the spec. Drawn from nothing, so every other object and draw stays as it was."""
    want = plan.zone.get("work_vehicle_exit", False)
    if want is False:
        return
    key = "props.work_vehicle_exit"
    exit_ = getattr(b, "work_exit", None)
    if exit_ is None:
        if want is True:
            raise InputError(plan.source, key, f"true, but a {plan.family} layout has no work space beside an open "
                                               f"lane of the route's direction (used by: "
                                               f"{', '.join(WORK_VEHICLE_EXIT_FAMILIES)})")
        return
    corridor_id, s_a, s_b, d_inner, side = exit_
    length, width = PROP_SIZES["work_vehicle"][:2]
    stations = np.arange(s_b - length / 2 - 1.0, s_a + length / 2 + 1.0, -1.0)
    xy = b.ref.to_world(stations, d_inner + side * (1.0 + width / 2))
    spots = list(zip(xy[:, 0], xy[:, 1], b.ref.heading(stations)))
    centre = next(c.centre for c in b.corridor if c.corridor_id == corridor_id)
    spec = work_vehicle.place(centre, f"corridor:{corridor_id}", spots, plan.road.zone_speed, b.devices, b.props,
                              walks)
    if spec is None and want is True:
        raise InputError(plan.source, key, "true, but no place at the work space's end lets a work vehicle pull out "
                                           f"{work_vehicle.CLEARANCE:g} m clear of the devices, props and workers "
                                           "(allowed: auto, false)")
    if spec is not None:
        b.traffic.append(spec)


def _check_spacing_placed(plan: _Plan, b: LayoutBuilder) -> None:
    """A spec's work_zone.device_spacing_m is refused where no device line of its class took it: barriers and
    fences stand end to end, and some layouts have no such taper (a one-lane taper's devices are 20 ft apart)."""
    for cls, want in plan.spacing.items():
        key = f"work_zone.device_spacing_m.{cls}_m"
        if cls in b.unspaced:
            element, dtype = b.unspaced[cls]
            raise InputError(plan.source, key, f"{want:g} m, but the {element}'s {dtype} segments stand end to end "
                                               "(MUTCD 6F.85) (allowed: with a point work_zone.device_type: "
                                               "traffic_cone, drum, vertical_panel, type3_barricade)")
        if cls not in b.spaced:
            raise InputError(plan.source, key, f"{want:g} m, but this {plan.family} layout has no {cls} whose devices "
                                               "it spaces (allowed: leave it out)")


def _crew(plan: _Plan, b: LayoutBuilder, s_a: float, s_b: float, d_inner: float, d_outer: float) -> None:
    """The work space's work vehicles and workers (LayoutBuilder.work_space_props), or the spec's props.workers
    instead of the drawn workers: each inside the work space (s_m from s_a downstream, d_m from the device line's
    face d_inner into the closed area, walk_m downstream from there) and clear of the work vehicles."""
    asked = plan.zone.get("workers")
    if asked is None:
        b.work_space_props(s_a, s_b, d_inner, d_outer)
        return
    first, last = b.extent("work_space", s_a, s_b) or (s_a, s_b)  # between its devices (barriers end short)
    start = max(0.0, -stated_down(s_a - first, 1))  # rounded up
    length, room, half = stated_down(min(s_b, last) - s_a, 1), abs(d_outer - d_inner), PROP_SIZES["worker"][1] / 2
    d_top = stated_down(room - half, 1)
    for i, (s, d, walk) in enumerate(asked):
        where = f"props.workers[{i}]"
        if not start - 1e-9 <= s <= length + 1e-9:
            raise InputError(plan.source, f"{where}.s_m", f"{s:g} m is outside the work space's devices (allowed: "
                                                          f"{start:.1f}-{length:.1f}, m from its start downstream)")
        if not half - 1e-9 <= d <= d_top + 1e-9:
            allowed = f"{half:.1f}-{d_top:.1f}, m from the device line's face into it" if d_top >= half else \
                "none: no room for a worker; an empty list"
            raise InputError(plan.source, f"{where}.d_m", f"{d:g} m is outside the {room:.2f} m wide work space "
                                                          f"(allowed: {allowed})")
        if s + walk > length + 1e-9:
            raise InputError(plan.source, f"{where}.walk_m", f"{walk:g} m from s_m {s:g} walks past the work space's "
                                                             f"end (allowed: 0-{length - s:.1f})")
    side = 1.0 if d_outer > d_inner else -1.0
    vl, vw = PROP_SIZES["work_vehicle"][:2]
    for vs, vd in b.work_space_props(s_a, s_b, d_inner, d_outer, workers=asked):
        s0, d0 = vs - s_a, side * (vd - d_inner)
        for i, (s, d, walk) in enumerate(asked):
            if s - half < s0 + vl / 2 and s + walk + half > s0 - vl / 2 and abs(d - d0) < vw / 2 + half:
                raise InputError(plan.source, f"props.workers[{i}]",
                                 f"s_m {s:g}, d_m {d:g}{f', walk_m {walk:g}' if walk else ''} stands or walks in a "
                                 f"work vehicle (s_m {s0 - vl / 2:.1f}-{s0 + vl / 2:.1f}, d_m {d0 - vw / 2:.1f}-"
                                 f"{d0 + vw / 2:.1f}) (allowed: a place in the work space clear of it)")


ARROW_BOARD_CLEAR = 0.3  # m from the edge line (or the device line) to the board's near side


def _arrow_boards(plan: _Plan, b: LayoutBuilder) -> None:
    """Flashing arrow boards (MUTCD 6F.61, TA-33 / TA-37), one per merging taper that closes a lane of the route's
    direction: on the shoulder at the start of the taper when the shoulder holds it, else in the closed lane at the
    taper's end. `auto` (default) places them where MUTCD requires them: freeway lane closures (one-way, >= 2 lanes,
    >= 50 mph). Placed last, so every other object keeps its id."""
    want = plan.zone.get("arrow_board", "auto")
    r = plan.road
    required = mutcd.arrow_board_required(not r.two_way, r.lanes_per_direction, r.speed)
    faces_us = not (plan.family == "open_lane_straight" and r.lanes_per_direction == 1)  # else: oncoming closure
    merging = [el for el in b.elements if el.kind == "merging_taper"] if faces_us else []
    key = "work_zone.arrow_board"
    if want is False:
        if required and merging:
            raise InputError(plan.source, key, "false, but MUTCD 6F.61 requires an arrow board on a freeway lane "
                                               "closure (allowed: auto, true)")
        return
    if not merging:
        if want is True:
            raise InputError(plan.source, key, f"true, but this {plan.family} layout closes no lane of the route's "
                                               "direction with a merging taper (allowed: auto, false)")
        return
    if want == "auto" and not required:
        return
    _h, w, length = M.DEVICE_SIZES["arrow_board"]
    for k, el in enumerate(merging):
        sgn = 1.0 if el.d_start > el.d_end else -1.0  # towards the closed side
        shoulder = r.shoulder_right if sgn > 0 else r.shoulder_left
        if k == 0 and shoulder >= 0.3 + ARROW_BOARD_CLEAR + w + 0.1:  # on the shoulder, at the taper's start
            s, d = el.s_start + 1.0 + length / 2, el.d_start + sgn * (ARROW_BOARD_CLEAR + w / 2)
        elif k > 0:  # the next lane's taper starts inside the lane already closed
            s, d = el.s_start + 1.0 + length / 2, el.d_start + sgn * (ARROW_BOARD_CLEAR + w / 2)
        else:  # narrow shoulder: in the closed lane, behind the taper's end
            s, d = el.s_end + 1.0 + length / 2, el.d_end + sgn * (ARROW_BOARD_CLEAR + w / 2)
        # the board's arrow points to its left (sensors.meshes.arrow_board); turned round it points right
        b.single_device("arrow_board", "arrow_board", float(s), float(d), 0.0 if sgn > 0 else 180.0)


def placed_label(wanted: str, devices: list[M.Device]) -> str:
    """The layout's `device_type` label: the type asked for when it is placed, else the type most placed along the
    work space (a family that cannot place a type substitutes drums or cones; the label says so)."""
    if any(d.type == wanted for d in devices):
        return wanted
    work = Counter(d.type for d in devices if d.element == "work_space") or Counter(d.type for d in devices)
    return work.most_common(1)[0][0]


def _merge_polys(polys: list[np.ndarray]) -> np.ndarray:
    """Several closed areas are stored as one polygon ring per area joined through the first vertex."""
    out = [polys[0]]
    for poly in polys[1:]:
        out.append(np.vstack([poly, poly[:1]]))
        out.append(polys[0][:1])
    return np.vstack(out)


def plan_junctions(b: LayoutBuilder) -> list[M.Junction]:
    return getattr(b, "junctions", [])


def _lead(b: LayoutBuilder, plan: _Plan, option_id: str) -> None:
    if plan.p.lead_vehicle:
        b.traffic.append(M.TrafficSpec("lead", f"option:{option_id}", float(plan.rng.uniform(35, 55)),
                                       plan.road.zone_speed * 0.9))


# ---- families ------------------------------------------------------------------------------------

def closed_lane_indices(names: list[str], n: int, side: str | None, source: str) -> tuple[list[int], str]:
    """Spec closed_lanes -> (lane indices, side). Names: "right"/"left" (outermost lane on that side), "right2"/
    "left2" (the second), or a map lane id "f<i>" (0 = leftmost); 1 or 2 adjacent lanes on one side, one lane open."""
    key = "work_zone.closed_lanes"
    allowed = ["right", "right2", "left", "left2"] + [f"f{i}" for i in range(n)]
    idx = []
    for name in names:
        word = {"right": n - 1, "right2": n - 2, "left": 0, "left2": 1}
        if name in word:
            idx.append(word[name])
        elif isinstance(name, str) and name[:1] == "f" and name[1:].isdigit() and int(name[1:]) < n:
            idx.append(int(name[1:]))
        else:
            raise InputError(source, key, f"unknown lane {name!r} on a {n}-lane carriageway (allowed: "
                                          f"{', '.join(allowed)})")
    idx = sorted(set(idx))
    if not 1 <= len(idx) <= min(2, n - 1):
        raise InputError(source, key, f"{names!r} closes {len(idx)} of {n} lanes (allowed: 1 to {min(2, n - 1)} "
                                      "lanes, one left open)")
    if idx == list(range(n - len(idx), n)):
        got = "right"
    elif idx == list(range(len(idx))):
        got = "left"
    else:
        raise InputError(source, key, f"{names!r} are not adjacent lanes at one edge (allowed: e.g. [\"right\"], "
                                      "[\"right\", \"right2\"], [\"left\"])")
    if side is not None and side != got:
        raise InputError(source, "work_zone.side", f"{side!r} but closed_lanes {names!r} are on the {got} "
                                                   f"(allowed: {got})")
    return idx, got


def lane_closure_merge(plan: _Plan, layout_id: str, index: int) -> M.Layout:
    r, p, rng = plan.road, plan.p, plan.rng
    n, w = r.lanes_per_direction, r.lane_width
    side = p.side
    closed = [n - 1] if side == "right" else [0]
    if n >= 3 and rng.random() < 0.35:
        closed = [n - 2, n - 1] if side == "right" else [0, 1]
    if "closed_lanes" in plan.zone:
        closed, side = closed_lane_indices(plan.zone["closed_lanes"], n, plan.zone.get("side"), plan.source)
        p.side = side
    sgn = 1.0 if side == "right" else -1.0  # towards the closed side
    open_edge = r.forward_left_edge + (min(closed) if side == "right" else max(closed) + 1) * w
    outer_edge = r.forward_right_edge if side == "right" else r.forward_left_edge
    ptype, ttype = _point_type(p, rng), _tangent_type(p)
    d_line_t = open_edge + sgn * _offset(ttype, p.face_gap)
    # tapers: one per closed lane (outermost first), a 2L tangent between them (TA-37)
    shoulder_w = r.shoulder_right if side == "right" else r.shoulder_left
    shoulder_taper = max(mutcd.min_taper_length("shoulder_taper", shoulder_w, plan.v) * p.taper_factor, 10.0) \
        if shoulder_w >= 1.0 else 0.0
    s_t0 = plan.stations_start(1.0 + shoulder_taper if shoulder_taper else 0.0)  # the signs stand before it
    L = plan.L(w) * p.taper_factor
    s_shoulder = None
    ref_len_guess = s_t0 + len(closed) * 3 * L + plan.buffer + p.workspace_length + 200 + plan.approach
    stations = {}
    s = s_t0
    tapers = []
    for k in range(len(closed)):
        d_from = outer_edge - sgn * k * w + sgn * 0.3
        d_to = outer_edge - sgn * (k + 1) * w + sgn * _offset(ptype, p.face_gap)
        tapers.append((s, s + L, d_from, d_to))
        s += L + (2 * L if k < len(closed) - 1 else 0)
    s_t1 = tapers[-1][1]
    s_b1 = s_t1 + plan.buf("lane_closure_merge")
    s_w1 = s_b1 + p.workspace_length
    s_d1 = s_w1 + plan.downstream_taper(len(closed))
    s_end = s_d1 + float(rng.uniform(60, 100))
    s_route0 = plan.route_start(s_t0 - plan.approach, s_t0 - 1.0 - shoulder_taper if shoulder_w >= 1.0 else s_t0)
    ref = ReferenceLine(plan.reference(r.style, rng, s_t0, s_end - s_t0, 20.0))
    del ref_len_guess, stations
    b = LayoutBuilder(ref, r, rng, plan.spacing)
    _lanes(b, r)
    if shoulder_w >= 1.0:  # shoulder taper L/3 upstream of the merging taper
        s_shoulder = s_t0 - 1.0 - shoulder_taper
        b.device_line("shoulder_taper", Profile([(s_shoulder, outer_edge + sgn * (shoulder_w - 0.3)),
                                                 (s_t0 - 1.0, outer_edge + sgn * 0.3)], ["linear"]),
                      s_shoulder, s_t0 - 1.0, ptype, plan.taper_spacing,
                      mutcd.min_taper_length("shoulder_taper", shoulder_w, plan.v))
    _signs(b, plan, s_shoulder or s_t0, outer_edge + sgn * (shoulder_w + 1.0))
    for k, (a, bb, d_from, d_to) in enumerate(tapers):
        b.device_line("merging_taper", Profile([(a, d_from), (bb, d_to)], ["linear"]), a, bb, ptype,
                      plan.taper_spacing, plan.L(w))
        if k < len(tapers) - 1:  # tangent between tapers along the next lane line
            b.device_line("buffer", Profile.constant(d_to), bb, tapers[k + 1][0], ptype, plan.tangent_spacing)
    line = Profile.constant(d_line_t)
    b.device_line("buffer", line, s_t1, s_b1, ttype, plan.tangent_spacing, mutcd.buffer_length(plan.v),
                  endpoints=False)
    b.device_line("work_space", line, s_b1, s_w1, ttype, plan.tangent_spacing)
    if p.device_type == "type3_barricade":
        b.barricades_across("work_space", s_b1 - 1.0, open_edge + sgn * 0.9, outer_edge - sgn * 0.4)
    b.device_line("downstream_taper", Profile([(s_w1, d_line_t), (s_d1, outer_edge + sgn * 0.3)], ["linear"]),
                  s_w1, s_d1, ptype, mutcd.DOWNSTREAM_SPACING, mutcd.DOWNSTREAM_TAPER[0], endpoints=False)
    b.sign("end_sign", s_d1 + 20.0, outer_edge + sgn * (shoulder_w + 1.0))
    _crew(plan, b, s_b1, s_w1, d_line_t + sgn * M.DEVICE_SIZES[ttype][1] / 2, outer_edge + sgn * shoulder_w)
    open_lanes = [i for i in range(n) if i not in closed]
    target = max(open_lanes) if side == "right" else min(open_lanes)
    b.work_exit = (f"f{target}", s_b1, s_w1, d_line_t + sgn * M.DEVICE_SIZES[ttype][1] / 2, sgn)
    b.closed_area(s_t0, s_d1, Profile([(s_t0, outer_edge), (s_t1, open_edge), (s_w1, open_edge), (s_d1, outer_edge)],
                                      ["linear", "linear", "linear"]), Profile.constant(outer_edge))
    start_lane = (min(closed) if side == "right" else max(closed)) if p.start_in_closed_lane else \
        int(rng.choice(open_lanes))
    d_start, d_target = r.forward_centre(start_lane), r.forward_centre(target)
    marks = [(s_route0, "LANEFOLLOW")]
    if start_lane in closed:
        s_done = s_t0 - 5.0
        prof = _lane_change(d_start, d_target, s_done, plan.lane_change)
        marks += [(s_done - plan.lane_change, "CHANGELANERIGHT" if d_target > d_start else "CHANGELANELEFT"),
                  (s_done, "LANEFOLLOW")]
        final_lane = target
    else:
        prof = Profile.constant(d_start)
        final_lane = start_lane
    b.option("main", "LANEFOLLOW", prof, s_route0, s_end)
    for i in open_lanes:
        b.corridor_lane(f"f{i}", Profile.constant(r.forward_centre(i)), s_route0, s_end, w, ["main"] if i == final_lane else [])
    for i in closed:
        b.corridor_lane(f"f{i}_up", Profile.constant(r.forward_centre(i)), s_route0, s_t0, w, ["main"] if i == start_lane else [])
        b.corridor_lane(f"f{i}_down", Profile.constant(r.forward_centre(i)), s_d1, s_end, w, [])
    _lead(b, plan, "main")
    if len(open_lanes) >= 2 and rng.random() < 0.5:
        other = next(i for i in open_lanes if i != final_lane)
        b.traffic.append(M.TrafficSpec("slow", f"corridor:f{other}", float(rng.uniform(20, 60)), r.zone_speed * 0.7))
    p.extra.update(closed_lanes=len(closed), start_lane=start_lane, taper_length=L)
    return _finish(plan, b, layout_id, index, "main", marks, s_route0, s_t0, s_d1,
                   [f"f{i}" for i in closed], side, w * len(closed))


def lane_shift_return(plan: _Plan, layout_id: str, index: int) -> M.Layout:
    """TA-36: work at the right edge, every lane shifts left by W (the left shoulder / oncoming side too)."""
    r, p, rng = plan.road, plan.p, plan.rng
    n, w = r.lanes_per_direction, r.lane_width
    room = r.shoulder_left - 0.1 if r.shoulder_left >= 1.1 else p.shift_offset
    if "shift_offset" in plan.asked:
        if p.shift_offset > stated(room, 2) + 1e-9:
            raise InputError(plan.source, "work_zone.shift_offset_m",
                             f"{p.shift_offset} m does not fit: the lanes shift left onto the left shoulder of "
                             f"{r.shoulder_left} m (allowed: 1.0-{room:.2f}, i.e. <= shoulder_left_m - 0.1)")
        W = p.shift_offset  # within the stated bound: honoured as asked
    else:
        W = max(min(p.shift_offset, room), 1.0)
    ptype, ttype = _point_type(p, rng), _tangent_type(p)
    s_t0 = plan.stations_start()
    Ls = 0.5 * plan.L(W) * p.taper_factor
    s_t1 = s_t0 + Ls
    s_b1 = s_t1 + plan.buf(plan.family)
    s_w1 = s_b1 + p.workspace_length
    s_r1 = s_w1 + Ls
    s_end = s_r1 + float(rng.uniform(60, 100))
    s_route0 = plan.route_start(s_t0 - plan.approach, s_t0)
    ref = ReferenceLine(plan.reference(r.style, rng, s_t0, s_end - s_t0, 20.0))
    b = LayoutBuilder(ref, r, rng, plan.spacing)
    lead = 0.3 * Ls  # moving away from the devices: the lane leads the device line
    shift = Profile([(s_t0 - lead, 0.0), (s_t1 - lead, -W), (s_w1 + lead, -W), (s_r1 + lead, 0.0)],
                    ["smooth", "linear", "smooth"])
    fwd = {i: Profile([(s, d + r.forward_centre(i)) for s, d in shift.knots], shift.modes) for i in range(n)}
    onc = {j: Profile([(s, d + r.oncoming_centre(j)) for s, d in shift.knots], shift.modes) for j in range(n)} if r.two_way else {}
    _lanes(b, r)
    edge = r.forward_right_edge
    dl = edge + _offset(ptype, p.face_gap)
    dev = Profile([(s_t0, dl), (s_t1, dl - W), (s_w1, dl - W), (s_r1, dl)], ["linear", "linear", "linear"])
    _signs(b, plan, s_t0, edge + r.shoulder_right + 1.0)
    b.device_line("shifting_taper", dev, s_t0, s_t1, ptype, plan.taper_spacing, 0.5 * plan.L(W))
    dl_t = edge - W + _offset(ttype, p.face_gap)
    b.device_line("buffer", Profile.constant(dl_t), s_t1, s_b1, ttype, plan.tangent_spacing, endpoints=False)
    b.device_line("work_space", Profile.constant(dl_t), s_b1, s_w1, ttype, plan.tangent_spacing)
    b.device_line("return_taper", dev, s_w1, s_r1, ptype, plan.taper_spacing, 0.5 * plan.L(W), endpoints=False)
    b.sign("end_sign", s_r1 + 20.0, edge + r.shoulder_right + 1.0)
    _crew(plan, b, s_b1, s_w1, dl_t + M.DEVICE_SIZES[ttype][1] / 2, edge + r.shoulder_right)
    b.closed_area(s_t0, s_r1, dev.shifted(-_offset(ptype, p.face_gap)), Profile.constant(edge + r.shoulder_right))
    start_lane = int(rng.integers(0, n))
    b.option("main", "LANEFOLLOW", fwd[start_lane], s_route0, s_end)
    for i in range(n):
        b.corridor_lane(f"f{i}", fwd[i], s_route0, s_end, w, ["main"] if i == start_lane else [])
    # traffic follows the shifted lanes
    for j, prof in onc.items():
        if j == n - 1 and rng.random() < 0.5:
            b.corridor_lane(f"o{j}", prof, s_route0, s_end, w, [], direction=-1)
            b.traffic.append(M.TrafficSpec("oncoming", f"corridor:o{j}", float(rng.uniform(80, 160)), r.zone_speed))
    _lead(b, plan, "main")
    p.extra.update(shift_offset=W, shift_taper_length=Ls, start_lane=start_lane)
    if "remark" in plan.zone:  # v4 (work_zone.remark): recorded, so the validator knows a spec that turned it off
        p.extra["remark"] = plan.zone["remark"]
    layout = _finish(plan, b, layout_id, index, "main", [(s_route0, "LANEFOLLOW")], s_route0, s_t0, s_r1,
                     [], "right", W)
    if plan.zone.get("remark"):  # temporary lines on the shifted path, the lines under it removed (MUTCD 6F.77-78)
        remark_shift(layout, shift, plan.zone["remark"])
    return layout


def merge_detour_return(plan: _Plan, layout_id: str, index: int) -> M.Layout:
    """TA-10 / TA-32 / TA-39: close the forward lane(s), cross into the oncoming roadway, cross back."""
    r, p, rng = plan.road, plan.p, plan.rng
    n, w, m = r.lanes_per_direction, r.lane_width, r.median
    ptype, ttype = _point_type(p, rng), _tangent_type(p)
    sep_type = ttype if M.DEVICE_SIZES[ttype][1] <= 0.62 else "drum"
    control = plan.one_lane_control(n)  # v4: a flagger or signal alternating the one lane left open
    s_t0 = plan.stations_start()
    L = plan.L(w) * p.taper_factor
    s = s_t0
    outer = r.forward_right_edge
    d_close = r.forward_left_edge + _offset(ptype, p.face_gap)  # final closure line, forward side of centre
    tapers = []
    crossing = plan.crossover(n)  # v4: a median crossover (TA-39) instead of a second merging taper
    if n >= 2:  # first taper merges the right lanes into lane 0
        d_mid = r.forward_left_edge + w + _offset(ptype, p.face_gap)
        tapers.append((s, s + plan.L((n - 1) * w) * p.taper_factor, outer + 0.3, d_mid, plan.L((n - 1) * w)))
        s = tapers[-1][1] + L
        if crossing:
            shift = r.forward_centre(0) - (-(m / 2 + w) + _offset(sep_type, 0.0)) / 2 - \
                (d_close - M.DEVICE_SIZES[ttype][1] / 2) / 2  # lane 0's centre to the detour lane's, about
            x_min = 0.5 * plan.L(abs(shift))  # the traffic's lateral shift: a shifting taper's L / 2 (6C.08)
            if "crossover_length" in plan.zone and plan.zone["crossover_length"] < stated(x_min, 1) - 1e-9:
                raise InputError(plan.source, "work_zone.crossover_length_m",
                                 f"{plan.zone['crossover_length']} m is below the {abs(shift):.2f} m crossover's "
                                 f"L / 2 = {x_min:.1f} m at {plan.v / mutcd.MPH:.0f} mph (MUTCD 6C.08 Table 6C-3) "
                                 f"(allowed: {stated(x_min, 1):.1f}-600)")
            Lx = float(plan.zone.get("crossover_length", max(x_min, plan.lane_change) * p.taper_factor))
            tapers.append((s, s + Lx, d_mid, d_close, x_min))
            p.extra.update(crossover_length=round(Lx, 3), crossover_shift=round(abs(shift), 3))
        else:
            tapers.append((s, s + L, d_mid, d_close, plan.L(w)))
    elif control:  # a one-lane, two-way traffic taper: 50-100 ft (MUTCD Table 6C-3), 50 ft x the taper factor
        if "one_lane_taper" in plan.zone and "taper_factor" in plan.asked:
            raise InputError(plan.source, "work_zone.one_lane_taper_m", "give either one_lane_taper_m or "
                             "taper_factor for a one-lane two-way taper, not both")
        L1 = float(plan.zone["one_lane_taper"]) if "one_lane_taper" in plan.zone else \
            mutcd.FLAGGER_TAPER_MIN * p.taper_factor
        tapers.append((s, s + L1, outer + 0.3, d_close, mutcd.FLAGGER_TAPER[0]))
    else:
        tapers.append((s, s + L, outer + 0.3, d_close, plan.L(w)))
    s_cross = tapers[-1][0]
    s_t1 = tapers[-1][1]
    s_b1 = s_t1 + plan.buf(plan.family)
    s_w1 = s_b1 + p.workspace_length
    s_d1 = s_w1 + plan.downstream_taper(n)
    s_back = s_d1 + plan.lane_change
    s_end = s_back + float(rng.uniform(60, 90))
    s_route0 = plan.route_start(tapers[0][0] - plan.approach, s_t0)
    ref = ReferenceLine(plan.reference(r.style, rng, s_t0, s_end - s_t0 + 60, 20.0))
    b = LayoutBuilder(ref, r, rng, plan.spacing)
    _lanes(b, r)
    _signs(b, plan, s_t0, outer + r.shoulder_right + 1.0)
    for k, (a, bb, d0, d1, lmin) in enumerate(tapers):
        if crossing and k == len(tapers) - 1:
            b.device_line("crossover", Profile([(a, d0), (bb, d1)], ["linear"]), a, bb, ptype, plan.taper_spacing,
                          lmin)
            continue
        if control:
            b.device_line("flagger_taper", Profile([(a, d0), (bb, d1)], ["linear"]), a, bb, ptype,
                          mutcd.DOWNSTREAM_SPACING, lmin)
            continue
        b.device_line("merging_taper", Profile([(a, d0), (bb, d1)], ["linear"]), a, bb, ptype, plan.taper_spacing, lmin)
    if n >= 2:
        b.device_line("buffer", Profile.constant(tapers[0][3]), tapers[0][1], tapers[1][0], ptype,
                      plan.tangent_spacing, endpoints=False)
    line = Profile.constant(d_close)
    b.device_line("buffer", line, s_t1, s_b1, ttype, plan.tangent_spacing, endpoints=False)
    b.device_line("work_space", line, s_b1, s_w1, ttype, plan.tangent_spacing)
    if p.device_type == "type3_barricade":
        b.barricades_across("work_space", s_b1 - 1.0, d_close + 0.9, outer - 0.4)
    b.device_line("downstream_taper", Profile([(s_w1, d_close), (s_d1, outer + 0.3)], ["linear"]), s_w1, s_d1,
                  ptype, mutcd.DOWNSTREAM_SPACING, mutcd.DOWNSTREAM_TAPER[0], endpoints=False)
    b.sign("end_sign", s_back + 20.0, outer + r.shoulder_right + 1.0)
    _crew(plan, b, s_b1, s_w1, d_close + M.DEVICE_SIZES[ttype][1] / 2, outer + r.shoulder_right)
    b.closed_area(tapers[0][0], s_d1, Profile([(tapers[0][0], outer), (s_t1, r.forward_left_edge),
                                               (s_w1, r.forward_left_edge), (s_d1, outer)],
                                              ["linear", "linear", "linear"]), Profile.constant(outer + r.shoulder_right))
    # the detour lane in the oncoming roadway, centred in the space left between the device faces
    face_close = d_close - M.DEVICE_SIZES[ttype][1] / 2
    if n >= 2:
        d_sep = -(m / 2 + w)
        face_sep = d_sep + M.DEVICE_SIZES[sep_type][1] / 2
        d_det = 0.5 * (face_close + face_sep)
        width_det = face_close - face_sep
        b.device_line("two_way_section", Profile.constant(d_sep), s_t1, s_d1, sep_type, plan.tangent_spacing)
        b.traffic.append(M.TrafficSpec("oncoming", "lane:o1", float(rng.uniform(60, 140)), r.zone_speed))
    else:
        d_det = r.oncoming_centre(0)
        width_det = w
    start_lane = 0 if n == 1 else int(rng.integers(0, n))
    d_start = r.forward_centre(start_lane)
    prof_knots = [(s_route0, d_start)]
    modes = []
    if n >= 2 and start_lane != 0:
        prof_knots += [(tapers[0][0] - plan.lane_change - 5, d_start), (tapers[0][0] - 5, r.forward_centre(0))]
        modes += ["linear", "smooth"]
    # where the route crosses: over the crossover (starting CROSS_LEAD ahead of its devices, which close lane 0
    # behind it), else before the second taper as v2
    x0, x1 = (s_cross - CROSS_LEAD, s_t1) if crossing else (s_cross - 5 - plan.lane_change, s_cross - 5)
    prof_knots += [(x0, r.forward_centre(0)), (x1, d_det),
                   (s_d1, d_det), (s_back, r.forward_centre(0)), (s_end, r.forward_centre(0))]
    modes += ["linear", "smooth", "linear", "smooth", "linear"]
    if n == 1:
        prof_knots[0] = (s_route0, d_start)
    detour = Profile(prof_knots, modes)
    b.option("main", "LANEFOLLOW", detour, s_route0, s_end)
    b.corridor_lane("detour", detour, s_route0, s_end, max(width_det, 3.0), ["main"])
    for i in range(n):
        b.corridor_lane(f"f{i}_up", Profile.constant(r.forward_centre(i)), s_route0, tapers[0][0] if i else s_cross,
                        w, [])
        b.corridor_lane(f"f{i}_down", Profile.constant(r.forward_centre(i)), s_d1, s_end, w, [])
    _lead(b, plan, "main")
    p.extra.update(start_lane=start_lane, detour_offset=d_det, taper_length=L)
    ops = [one_lane_operation(plan, b, control, s_cross, s_b1, s_w1, s_back)] if control else []
    marks = [(s_route0, "LANEFOLLOW"), (x0, "CHANGELANELEFT"), (x1, "LANEFOLLOW"),
             (s_d1, "CHANGELANERIGHT"), (s_back, "LANEFOLLOW")]
    layout = _finish(plan, b, layout_id, index, "main", marks, s_route0, s_t0, s_d1,
                     [f"f{i}" for i in range(n)], "right", w * n)
    layout.controls = ops
    return layout


def one_lane_operation(plan: _Plan, b: LayoutBuilder, kind: str, s_cross: float, s_b1: float, s_w1: float,
                       s_back: float) -> M.TrafficControl:
    """The traffic control of a one-lane two-way operation (TA-10 flaggers / TA-12 temporary signals): a stop line
    a direction, each at MUTCD Table 6E-1's distance from the work space (and clear of the route's lane changes),
    an oncoming platoon queued towards its own line, flaggers standing at the lines, and the signal timing."""
    r, rng = plan.road, plan.rng
    v = r.zone_speed
    station = mutcd.flagger_station_distance(r.speed)
    s_stop = min(s_cross - 8.0 - plan.lane_change, s_b1 - station)
    s_stop_o = max(s_w1 + station, s_back + 5.0)
    section = s_stop_o - s_stop
    if kind == "auto":
        kind = "flagger" if section <= FLAGGER_MAX_SECTION else "signal"
    heading = lambda st: float(np.degrees(b.ref.heading(np.array([st]))[0]))  # noqa: E731
    (x1, y1), = b.ref.to_world(np.array([s_stop]), np.array([r.forward_centre(0)]))
    (x2, y2), = b.ref.to_world(np.array([s_stop_o]), np.array([r.oncoming_centre(0)]))
    lines = [M.StopLine(1, float(x1), float(y1), heading(s_stop), r.lane_width / 2, "f0"),
             M.StopLine(-1, float(x2), float(y2), heading(s_stop_o) - 180.0, r.lane_width / 2, "o0")]
    yellow = mutcd.yellow_interval(v) if kind == "signal" else 0.0
    all_red = mutcd.red_clearance(section, v)
    rate = float(plan.oncoming.get("rate") or rng.uniform(*ONCOMING_RATE_VEH_H))
    speed = float(plan.oncoming.get("speed") or v)
    green = GREEN_MIN_S
    for _ in range(2):  # the platoon a cycle brings, and the green that discharges it
        platoon = int(min(PLATOON_MAX, max(1, math.ceil(rate * 2 * (green + yellow + all_red) / 3600.0))))
        green = max(GREEN_MIN_S, STARTUP_S + SATURATION_HEADWAY_S * platoon)
    lane = next(ln for ln in b.lanes if ln.lane_id == "o0")
    pts = np.asarray(lane.centre, dtype=float)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    s_line = float(along[int(np.argmin(np.hypot(pts[:, 0] - x2, pts[:, 1] - y2)))])
    spacing = max(12.0, PLATOON_SPACING_S * speed)
    for k in range(platoon):
        s0 = s_line - 10.0 - k * spacing
        if s0 < 5.0:
            break
        b.traffic.append(M.TrafficSpec("oncoming", "lane:o0", float(s0), speed))
    if kind == "flagger":  # on the shoulder beside each line, the paddle towards the traffic it stops
        prop_ids = [b.prop("flagger", s_stop, r.forward_right_edge + max(0.6, r.shoulder_right / 2)).prop_id,
                    b.prop("flagger", s_stop_o, r.left_edge - max(0.6, r.shoulder_left / 2), 180.0).prop_id]
    else:  # a signal trailer beyond each shoulder, its head towards the traffic it stops
        off = 1.0 + PROP_SIZES["temporary_signal"][1] / 2
        prop_ids = [b.prop("temporary_signal", s_stop, r.forward_right_edge + r.shoulder_right + off).prop_id,
                    b.prop("temporary_signal", s_stop_o, r.left_edge - r.shoulder_left - off, 180.0).prop_id]
    cycle = 2.0 * (green + yellow + all_red)
    plan.p.extra.update(traffic_control=kind, oncoming_rate_veh_h=round(rate, 1), one_lane_section=round(section, 2))
    return M.TrafficControl(0, kind, lines, float(section), float(green), float(yellow), float(all_red),
                            float(rng.uniform(0.0, cycle)), prop_ids)


def straight_within_lane(plan: _Plan, layout_id: str, index: int) -> M.Layout:
    """TA-5 / TA-6: shoulder work; a shoulder taper L/3 and devices along the edge line."""
    r, p, rng = plan.road, plan.p, plan.rng
    n, w = r.lanes_per_direction, r.lane_width
    side = "right" if (r.two_way or rng.random() < 0.7) else "left"
    sgn = 1.0 if side == "right" else -1.0
    edge = r.forward_right_edge if side == "right" else r.forward_left_edge
    sh = r.shoulder_right if side == "right" else r.shoulder_left
    ptype, ttype = _point_type(p, rng), _tangent_type(p)
    if M.DEVICE_SIZES[ttype][1] + p.face_gap > sh - 0.2:
        ttype = ptype if M.DEVICE_SIZES[ptype][1] + p.face_gap <= sh - 0.2 else "traffic_cone"
    s_t0 = plan.stations_start()
    Ls = max(mutcd.min_taper_length("shoulder_taper", sh, plan.v) * p.taper_factor, 10.0)
    s_t1 = s_t0 + Ls
    s_w0 = s_t1 + plan.buf(plan.family)
    s_w1 = s_w0 + p.workspace_length
    s_d1 = s_w1 + plan.downstream_taper(1)  # the shoulder
    s_end = s_d1 + float(rng.uniform(60, 100))
    s_route0 = plan.route_start(s_t0 - plan.approach, s_t0)
    ref = ReferenceLine(plan.reference(r.style, rng, s_t0, s_end - s_t0, 20.0))
    b = LayoutBuilder(ref, r, rng, plan.spacing)
    _lanes(b, r)
    dl = edge + sgn * _offset(ttype, p.face_gap)
    _signs(b, plan, s_t0, edge + sgn * (sh + 1.0))
    b.device_line("shoulder_taper", Profile([(s_t0, edge + sgn * (sh - 0.25)), (s_t1, dl)], ["linear"]), s_t0, s_t1,
                  ptype, plan.taper_spacing, mutcd.min_taper_length("shoulder_taper", sh, plan.v))
    b.device_line("buffer", Profile.constant(dl), s_t1, s_w0, ttype, plan.tangent_spacing, endpoints=False)
    b.device_line("work_space", Profile.constant(dl), s_w0, s_w1, ttype, plan.tangent_spacing)
    b.device_line("downstream_taper", Profile([(s_w1, dl), (s_d1, edge + sgn * (sh - 0.25))], ["linear"]), s_w1, s_d1,
                  ptype, mutcd.DOWNSTREAM_SPACING, mutcd.DOWNSTREAM_TAPER[0], endpoints=False)
    b.sign("end_sign", s_d1 + 20.0, edge + sgn * (sh + 1.0))
    _crew(plan, b, s_w0, s_w1, dl + sgn * M.DEVICE_SIZES[ttype][1] / 2, edge + sgn * (sh + 2.5))
    b.closed_area(s_t0, s_d1, Profile([(s_t0, edge + sgn * sh), (s_t1, edge), (s_w1, edge), (s_d1, edge + sgn * sh)],
                                      ["linear"] * 3), Profile.constant(edge + sgn * (sh + 2.5)))
    lane = n - 1 if side == "right" else 0
    b.option("main", "LANEFOLLOW", Profile.constant(r.forward_centre(lane)), s_route0, s_end)
    for i in range(n):
        b.corridor_lane(f"f{i}", Profile.constant(r.forward_centre(i)), s_route0, s_end, w, ["main"] if i == lane else [])
    _lead(b, plan, "main")
    return _finish(plan, b, layout_id, index, "main", [(s_route0, "LANEFOLLOW")], s_route0, s_t0, s_d1,
                   ["shoulder_r" if side == "right" else "shoulder_l"], side, sh)


def open_lane_straight(plan: _Plan, layout_id: str, index: int) -> M.Layout:
    """TA-33 on the other lane: an adjacent lane is closed, the ego's lane stays open and straight."""
    r, p, rng = plan.road, plan.p, plan.rng
    n, w = r.lanes_per_direction, r.lane_width
    ptype, ttype = _point_type(p, rng), _tangent_type(p)
    s_t0 = plan.stations_start()
    if n == 1:  # the oncoming lane is closed; its taper faces oncoming traffic (at our downstream end)
        ego = 0
        outer = r.left_edge
        d_line = -(r.median / 2 + _offset(ttype, p.face_gap))
        d_line_p = -(r.median / 2 + _offset(ptype, p.face_gap))
        L = plan.L(w) * p.taper_factor
        s_w0 = s_t0 + plan.downstream_taper(1)  # the oncoming lane's, at our upstream end
        s_w1 = s_w0 + p.workspace_length
        s_b1 = s_w1 + plan.buf(plan.family)
        s_t1 = s_b1 + L
        s_end = s_t1 + float(rng.uniform(40, 80))
        s_route0 = plan.route_start(s_t0 - plan.approach, s_t0)
        ref = ReferenceLine(plan.reference(r.style, rng, s_t0, s_end - s_t0, 20.0))
        b = LayoutBuilder(ref, r, rng, plan.spacing)
        _lanes(b, r)
        _signs(b, plan, s_t0, r.forward_right_edge + r.shoulder_right + 1.0)
        b.device_line("downstream_taper", Profile([(s_t0, outer - 0.3), (s_w0, d_line_p)], ["linear"]), s_t0, s_w0,
                      ptype, mutcd.DOWNSTREAM_SPACING, mutcd.DOWNSTREAM_TAPER[0])
        b.device_line("work_space", Profile.constant(d_line), s_w0, s_w1, ttype, plan.tangent_spacing, endpoints=False)
        b.device_line("buffer", Profile.constant(d_line), s_w1, s_b1, ttype, plan.tangent_spacing, endpoints=False)
        b.device_line("merging_taper", Profile([(s_b1, d_line_p), (s_t1, outer - 0.3)], ["linear"]), s_b1, s_t1, ptype,
                      plan.taper_spacing, plan.L(w))
        _crew(plan, b, s_w0, s_w1, d_line - M.DEVICE_SIZES[ttype][1] / 2, outer - r.shoulder_left)
        b.closed_area(s_t0, s_t1, Profile([(s_t0, outer), (s_w0, -r.median / 2), (s_b1, -r.median / 2), (s_t1, outer)],
                                          ["linear"] * 3), Profile.constant(outer - r.shoulder_left))
        closed_ids, side, s_zone_end = ["o0"], "left", s_t1
    else:
        ego = int(rng.integers(0, n))
        nb = [i for i in (ego - 1, ego + 1) if 0 <= i < n]
        c = int(rng.choice(nb))
        side = "right" if c > ego else "left"
        sgn = 1.0 if side == "right" else -1.0
        # close lane c and everything beyond it on that side
        closed = list(range(c, n)) if side == "right" else list(range(0, c + 1))
        open_edge = r.forward_left_edge + (c if side == "right" else c + 1) * w
        outer = r.forward_right_edge if side == "right" else r.forward_left_edge
        Wc = w * len(closed)
        L = plan.L(Wc) * p.taper_factor
        s_t1 = s_t0 + L
        s_b1 = s_t1 + plan.buf(plan.family)
        s_w1 = s_b1 + p.workspace_length
        s_d1 = s_w1 + plan.downstream_taper(len(closed))
        s_end = s_d1 + float(rng.uniform(60, 100))
        s_route0 = plan.route_start(s_t0 - plan.approach, s_t0)
        ref = ReferenceLine(plan.reference(r.style, rng, s_t0, s_end - s_t0, 20.0))
        b = LayoutBuilder(ref, r, rng, plan.spacing)
        _lanes(b, r)
        sh = r.shoulder_right if side == "right" else r.shoulder_left
        _signs(b, plan, s_t0, outer + sgn * (sh + 1.0))
        dl_p = open_edge + sgn * _offset(ptype, p.face_gap)
        dl_t = open_edge + sgn * _offset(ttype, p.face_gap)
        b.device_line("merging_taper", Profile([(s_t0, outer + sgn * 0.3), (s_t1, dl_p)], ["linear"]), s_t0, s_t1, ptype,
                      plan.taper_spacing, plan.L(Wc))
        b.device_line("buffer", Profile.constant(dl_t), s_t1, s_b1, ttype, plan.tangent_spacing, endpoints=False)
        b.device_line("work_space", Profile.constant(dl_t), s_b1, s_w1, ttype, plan.tangent_spacing)
        if p.device_type == "type3_barricade":
            b.barricades_across("work_space", s_b1 - 1.0, open_edge + sgn * 0.9, outer - sgn * 0.4)
        b.device_line("downstream_taper", Profile([(s_w1, dl_p), (s_d1, outer + sgn * 0.3)], ["linear"]), s_w1, s_d1,
                      ptype, mutcd.DOWNSTREAM_SPACING, mutcd.DOWNSTREAM_TAPER[0], endpoints=False)
        b.sign("end_sign", s_d1 + 20, outer + sgn * (sh + 1.0))
        _crew(plan, b, s_b1, s_w1, dl_t + sgn * M.DEVICE_SIZES[ttype][1] / 2, outer + sgn * sh)
        b.closed_area(s_t0, s_d1, Profile([(s_t0, outer), (s_t1, open_edge), (s_w1, open_edge), (s_d1, outer)],
                                          ["linear"] * 3), Profile.constant(outer))
        closed_ids, s_zone_end = [f"f{i}" for i in closed], s_d1
        for i in closed:
            b.corridor_lane(f"f{i}_up", Profile.constant(r.forward_centre(i)), s_route0, s_t0, w, [])
            b.corridor_lane(f"f{i}_down", Profile.constant(r.forward_centre(i)), s_d1, s_end, w, [])
    b.option("main", "LANEFOLLOW", Profile.constant(r.forward_centre(ego)), s_route0, s_end)
    for i in range(n):
        if n == 1 or i not in [int(x[1:]) for x in closed_ids if x.startswith("f")]:
            b.corridor_lane(f"f{i}", Profile.constant(r.forward_centre(i)), s_route0, s_end, w, ["main"] if i == ego else [])
    _lead(b, plan, "main")
    p.extra.update(ego_lane=ego)
    return _finish(plan, b, layout_id, index, "main", [(s_route0, "LANEFOLLOW")], s_route0, s_t0, s_zone_end,
                   closed_ids, side, w)


def _exit_gap(plan: _Plan) -> float:
    """Length of the exit gap: the spec's exit_gap_m, or sized by its junction_distance_m (the junction, where the
    ramp leaves the right lane, stands EXIT_AT of the gap after the work space's end), else max(70, 2.6 lane
    changes)."""
    if "junction_distance" not in plan.zone:
        return plan.zone.get("exit_gap", max(70.0, 2.6 * plan.lane_change))
    key, want = "work_zone.junction_distance_m", float(plan.zone["junction_distance"])
    if "exit_gap" in plan.zone:
        raise InputError(plan.source, key, f"give either exit_gap_m or junction_distance_m, not both (the junction "
                                           f"stands {EXIT_AT:g} of the exit gap after the work space's end)")
    lo, hi = EXIT_AT * EXIT_GAP[0], EXIT_AT * EXIT_GAP[1]
    if not lo - 1e-9 <= want <= hi + 1e-9:
        raise InputError(plan.source, key, f"{want:g} m is out of range: the junction stands {EXIT_AT:g} of the "
                                           f"{EXIT_GAP[0]:g}-{EXIT_GAP[1]:g} m exit gap after the work space's end "
                                           f"(allowed: {lo:.1f}-{hi:.1f})")
    return want / EXIT_AT


def exit_ramp(plan: _Plan, layout_id: str, index: int) -> M.Layout:
    """TA-42/43: right lane closed upstream of an exit, with a gap in the devices for exiting traffic."""
    r, p, rng = plan.road, plan.p, plan.rng
    n, w = r.lanes_per_direction, r.lane_width
    ptype, ttype = _point_type(p, rng), _tangent_type(p)
    if ttype in M.LINE_DEVICES and ttype != "movable_barrier":
        ttype = ttype  # barriers along the work space are fine; the gap is left open
    right = n - 1
    outer = r.forward_right_edge
    open_edge = outer - w
    s_t0 = plan.stations_start()
    L = plan.L(w) * p.taper_factor
    s_t1 = s_t0 + L
    s_b1 = s_t1 + plan.buf(plan.family)
    s_w1 = s_b1 + p.workspace_length
    gap = _exit_gap(plan)
    s_g1 = s_w1 + gap
    s_exit = s_w1 + EXIT_AT * gap  # the ramp leaves the right lane inside the gap
    ramp_len = float(rng.uniform(120, 160))
    ramp_off = float(rng.uniform(18, 26))
    s_w2 = s_g1 + float(rng.uniform(40, 80))  # closed right lane continues past the gap
    s_d1 = s_w2 + plan.downstream_taper(1)
    s_end = max(s_d1, s_exit + ramp_len) + float(rng.uniform(60, 90))
    s_route0 = plan.route_start(s_t0 - plan.approach, s_t0)
    ref = ReferenceLine(plan.reference(r.style, rng, s_t0, s_end - s_t0, 20.0, straight_zone=True))
    b = LayoutBuilder(ref, r, rng, plan.spacing)
    _lanes(b, r)
    ramp = Profile([(s_exit, r.forward_centre(right)), (s_exit + ramp_len, r.forward_centre(right) + ramp_off)], ["smooth"])
    b.add_lane("ramp", "ramp", 1, w, ramp, "solid_white", "solid_white", s0=s_exit, s1=ref.length,
               speed_limit=r.zone_speed)
    b.junctions = [M.Junction("exit", s_exit, ["ramp"])]
    _signs(b, plan, s_t0, outer + r.shoulder_right + 1.0)
    dl_p = open_edge + _offset(ptype, p.face_gap)
    dl_t = open_edge + _offset(ttype, p.face_gap)
    b.device_line("merging_taper", Profile([(s_t0, outer + 0.3), (s_t1, dl_p)], ["linear"]), s_t0, s_t1, ptype,
                  plan.taper_spacing, plan.L(w))
    b.device_line("buffer", Profile.constant(dl_t), s_t1, s_b1, ttype, plan.tangent_spacing, endpoints=False)
    b.device_line("work_space", Profile.constant(dl_t), s_b1, s_w1, ttype, plan.tangent_spacing)
    # after the gap: the lane line again, and the ramp's left edge (the gore)
    b.device_line("work_space", Profile.constant(dl_p), s_g1, s_w2, ptype, plan.tangent_spacing)
    gore = ramp.shifted(-(w / 2 + _offset(ptype, p.face_gap)))
    s_gore0 = s_g1
    b.device_line("work_space", gore, s_gore0, s_w2, ptype, plan.tangent_spacing)
    b.device_line("downstream_taper", Profile([(s_w2, dl_p), (s_d1, outer + 0.3)], ["linear"]), s_w2, s_d1,
                  ptype, mutcd.DOWNSTREAM_SPACING, mutcd.DOWNSTREAM_TAPER[0], endpoints=False)
    _crew(plan, b, s_b1, s_w1, dl_t + M.DEVICE_SIZES[ttype][1] / 2, outer + r.shoulder_right)
    b.closed_area(s_t0, s_w1, Profile([(s_t0, outer), (s_t1, open_edge)], ["linear"]), Profile.constant(outer))
    b.closed_area(s_g1, s_d1, Profile([(s_w2, open_edge), (s_d1, outer)], ["linear"]),
                  Profile([(s_g1, outer), (s_w2, outer)], ["linear"]))
    through_lane = right - 1
    d_through = r.forward_centre(through_lane)
    start_lane = int(rng.integers(0, n - 1))
    s_change = s_t0 - 10
    base_knots = [(s_route0, r.forward_centre(start_lane))]
    if start_lane != through_lane:
        base_knots += [(s_change - plan.lane_change, r.forward_centre(start_lane)), (s_change, d_through)]
    through = Profile(base_knots + [(s_end, d_through)], ["linear", "smooth", "linear"][:len(base_knots)] if start_lane != through_lane else ["linear"])
    s_x0 = s_w1 + 0.12 * gap
    exit_knots = base_knots + [(s_x0, d_through), (s_x0 + 0.42 * gap, r.forward_centre(right))]
    exit_modes = (["linear", "smooth"] if start_lane != through_lane else []) + ["linear", "smooth"]
    exit_prof = Profile(exit_knots, exit_modes)
    s_grid = np.arange(s_route0, s_end + 0.25, 0.25)
    d_exit = np.where(s_grid < s_exit, exit_prof(s_grid), np.maximum(exit_prof(s_grid), ramp(s_grid)))
    exit_pts = ref.to_world(s_grid, d_exit)
    b.option("through", "STRAIGHT", through, s_route0, s_end)
    b.option("exit", "RIGHT", None, s_route0, s_end, points=exit_pts)
    for i in range(n - 1):
        b.corridor_lane(f"f{i}", Profile.constant(r.forward_centre(i)), s_route0, s_end, w,
                        ["through", "exit"] if i == through_lane else [])
    b.corridor_lane(f"f{right}_up", Profile.constant(r.forward_centre(right)), s_route0, s_t0, w, [])
    b.corridor_lane(f"f{right}_gap", Profile.constant(r.forward_centre(right)), s_x0, s_exit + 10, w, ["exit"])
    b.corridor_lane("ramp", ramp, s_exit, s_end, w, ["exit"])
    b.corridor_lane(f"f{right}_down", Profile.constant(r.forward_centre(right)), s_d1, s_end, w, [])
    chosen = "exit" if p.command == "RIGHT" else "through"
    _lead(b, plan, chosen)
    marks = [(s_route0, "LANEFOLLOW"), (s_w1 - 40, p.command), (s_exit + ramp_len, "LANEFOLLOW")]
    if start_lane != through_lane:
        marks += [(s_change - plan.lane_change, "CHANGELANERIGHT"), (s_change, "LANEFOLLOW")]
    p.extra.update(start_lane=start_lane, exit_station=s_exit, gap_length=gap)
    return _finish(plan, b, layout_id, index, chosen, marks, s_route0, s_t0, s_d1, [f"f{right}"], "right", w)


def _fork_profiles(r: RoadDraw, s_split: float, s_sep: float, sep: float):
    n, w = r.lanes_per_direction, r.lane_width
    gl = Profile([(s_split, 0.0), (s_sep, -sep / 2 - (w / 2 if n == 1 else 0))], ["smooth"])
    gr = Profile([(s_split, 0.0), (s_sep, sep / 2 + (w / 2 if n == 1 else 0))], ["smooth"])
    return gl, gr


def _fork_nose(r: RoadDraw, p: RecipeParams, s_split: float, s_sep: float, sep: float) -> float:
    """Station of the gore nose: where the two branches' device lines are 0.4 m apart (as `fork` places it)."""
    gl, gr = _fork_profiles(r, s_split, s_sep, sep)
    s_grid = np.linspace(s_split, s_sep, 400)
    return max(float(s_grid[np.argmax(_fork_gap(r, p, gl, gr, s_grid) >= 0.4)]), s_split + 10)


def _fork_split(plan: _Plan, sep: float, drawn: float) -> tuple[float, float | None]:
    """(split length, gore nose distance): the drawn split and the nose where its device lines part, or for the
    spec's work_zone.junction_distance_m (the junction, the split, to the gore nose) the split that puts the nose
    there: its devices part at a fixed fraction of the split (the branches' shape), so the split is
    distance / fraction, within FORK_SPLIT."""
    if "junction_distance" not in plan.zone:
        return drawn, None
    want = float(plan.zone["junction_distance"])
    gl, gr = _fork_profiles(plan.road, 0.0, 1.0, sep)
    part = lambda u: _fork_gap(plan.road, plan.p, gl, gr, np.array([u]))[0] - 0.4  # noqa: E731
    lo, hi = 0.0, 1.0
    for _ in range(60):  # bisection: where the two device lines are 0.4 m apart, on a split of length 1
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if part(mid) >= 0 else (mid, hi)
    low, top = stated(max(FORK_NOSE_MIN, hi * FORK_SPLIT[0]), 1), stated(hi * FORK_SPLIT[1], 1)
    if not low - 1e-9 <= want <= top + 1e-9:
        raise InputError(plan.source, "work_zone.junction_distance_m",
                         f"{want:g} m is out of range: the gore nose stands {hi:.3f} of the split after the junction, "
                         f"the branches separating by {sep:.1f} m over {FORK_SPLIT[0]:g}-{FORK_SPLIT[1]:g} m "
                         f"(allowed: {low:.1f}-{top:.1f})")
    return want / hi, want


def _fork_gap(r: RoadDraw, p: RecipeParams, gl: Profile, gr: Profile, s) -> np.ndarray:
    """Lateral distance between a fork's two gore device lines (their centres) at stations s."""
    n, w = r.lanes_per_direction, r.lane_width
    ttype = "drum" if _tangent_type(p) in M.LINE_DEVICES else _tangent_type(p)
    n_left = max(1, n // 2) if n > 1 else 1
    lane_l, lane_r = (n_left - 1, n_left) if n > 1 else (0, 0)
    inner_l = gl.shifted(r.forward_centre(lane_l)).shifted(w / 2 + _offset(ttype, p.face_gap))
    inner_r = gr.shifted(r.forward_centre(lane_r)).shifted(-(w / 2 + _offset(ttype, p.face_gap)))
    return inner_r(s) - inner_l(s)


def fork(plan: _Plan, layout_id: str, index: int) -> M.Layout:
    """TA-26 / gore: the work space splits the road into two branches; the command picks one."""
    r, p, rng = plan.road, plan.p, plan.rng
    n, w = r.lanes_per_direction, r.lane_width
    ptype, ttype = _point_type(p, rng), _tangent_type(p)
    if ttype in M.LINE_DEVICES:
        ttype = "drum"
    s_t0 = plan.stations_start()
    s_split = s_t0 + 20.0
    split_len = float(rng.uniform(70, 110))
    sep = float(rng.uniform(10, 16))  # lateral separation added between the branches
    split_len, nose_at = _fork_split(plan, sep, split_len)
    s_sep = s_split + split_len
    s_w1 = s_sep + p.workspace_length
    if "workspace_length" in plan.asked:  # an asked work space is the gore's device-protected length
        s_w1 = (s_split + nose_at if nose_at else _fork_nose(r, p, s_split, s_sep, sep)) + 3.0 + p.workspace_length
    s_end = s_w1 + float(rng.uniform(60, 100))
    s_route0 = plan.route_start(s_t0 - plan.approach, s_t0)
    ref = ReferenceLine(plan.reference(r.style, rng, s_t0, s_end - s_t0, 20.0, straight_zone=True))
    b = LayoutBuilder(ref, r, rng, plan.spacing)
    n_left = max(1, n // 2) if n > 1 else 1
    left_ids = list(range(n_left)) if n > 1 else [0]
    right_ids = list(range(n_left, n)) if n > 1 else [0]
    gl = Profile([(s_split, 0.0), (s_sep, -sep / 2 - (w / 2 if n == 1 else 0))], ["smooth"])
    gr = Profile([(s_split, 0.0), (s_sep, sep / 2 + (w / 2 if n == 1 else 0))], ["smooth"])
    # approach lanes end at the split; branch lanes start there
    for i in range(n):
        b.add_lane(f"f{i}", "travel", 1, w, Profile.constant(r.forward_centre(i)),
                   "solid_yellow" if i == 0 else "dashed_white", "solid_white" if i == n - 1 else "dashed_white",
                   s0=0.0, s1=s_split)
    bl = {i: gl.shifted(r.forward_centre(i)) for i in left_ids}
    br = {i: gr.shifted(r.forward_centre(i)) for i in right_ids}
    for i, prof in bl.items():
        b.add_lane(f"L{i}", "branch", 1, w, prof, "solid_yellow" if i == 0 else "dashed_white",
                   "solid_white" if i == left_ids[-1] else "dashed_white", s0=s_split, s1=ref.length)
    for i, prof in br.items():
        b.add_lane(f"R{i}", "branch", 1, w, prof, "solid_white" if i == right_ids[0] else "dashed_white",
                   "solid_white" if i == right_ids[-1] else "dashed_white", s0=s_split, s1=ref.length)
    if r.shoulder_right >= 1.0:
        b.add_lane("shoulder_r", "shoulder", 1, r.shoulder_right,
                   Profile.constant(r.forward_right_edge + r.shoulder_right / 2), "solid_white", "none", s1=s_split)
    b.junctions = [M.Junction("fork", s_split, [f"L{i}" for i in left_ids] + [f"R{i}" for i in right_ids])]
    _signs(b, plan, s_t0, r.forward_right_edge + r.shoulder_right + 1.0)
    inner_l = bl[left_ids[-1]].shifted(w / 2 + _offset(ttype, p.face_gap))
    inner_r = br[right_ids[0]].shifted(-(w / 2 + _offset(ttype, p.face_gap)))
    s_grid = np.linspace(s_split, s_sep, 400)
    s_nose = float(s_grid[np.argmax(inner_r(s_grid) - inner_l(s_grid) >= 0.4)])
    s_nose = max(s_nose, s_split + 10) if nose_at is None else s_split + nose_at
    d_nose = 0.5 * float(inner_l(np.array([s_nose]))[0] + inner_r(np.array([s_nose]))[0])
    b.device_line("buffer", Profile.constant(d_nose), s_nose, s_nose, ptype, single=True)
    b.device_line("work_space", inner_l, s_nose + 3.0, s_w1, ttype, plan.tangent_spacing)
    b.device_line("work_space", inner_r, s_nose + 3.0, s_w1, ttype, plan.tangent_spacing)
    # the crew works where the gore is full width, or (an asked work space ending before that) in its second half
    s_crew = s_sep if s_w1 > s_sep + 20.0 or "workspace_length" not in plan.asked else 0.5 * (s_nose + 3.0 + s_w1)
    _crew(plan, b, s_crew, s_w1, float(inner_l(np.array([s_crew]))[0]) + M.DEVICE_SIZES[ttype][1] / 2,
          float(inner_r(np.array([s_crew]))[0]) - M.DEVICE_SIZES[ttype][1] / 2)
    b.closed_area(s_nose, s_w1, inner_l, inner_r)
    lane_l, lane_r = left_ids[-1], right_ids[0]
    start_lane = lane_l if p.command == "LEFT" else lane_r
    b.option("left", "LEFT", bl[lane_l], s_route0, s_end)
    b.option("right", "RIGHT", br[lane_r], s_route0, s_end)
    for i, prof in bl.items():
        b.corridor_lane(f"L{i}", prof, s_route0, s_end, w, ["left"] if i == lane_l else [])
    for i, prof in br.items():
        b.corridor_lane(f"R{i}", prof, s_route0, s_end, w, ["right"] if i == lane_r else [])
    chosen = "left" if p.command == "LEFT" else "right"
    _lead(b, plan, chosen)
    p.extra.update(start_lane=start_lane, split_station=s_split, branch_separation=sep)
    marks = [(s_route0, "LANEFOLLOW"), (s_split - 60, p.command), (s_sep, "LANEFOLLOW")]
    return _finish(plan, b, layout_id, index, chosen, marks, s_route0, s_t0, s_w1, [], "centre", sep)


RECIPES = {
    "lane_closure_merge": lane_closure_merge,
    "lane_shift_return": lane_shift_return,
    "merge_detour_return": merge_detour_return,
    "straight_within_lane": straight_within_lane,
    "open_lane_straight": open_lane_straight,
    "exit_ramp": exit_ramp,
    "fork": fork,
}


def build_layout(town: str, family: str, seed: int, *, layout_id: str | None = None, index: int = 0,
                 device_type: str | None = None, overrides: dict | None = None, validate: bool = True,
                 road: dict | None = None, zone: dict | None = None, source: str = "recipe parameters",
                 advance_signs: str = "drop", lead_in_s: float | None = None) -> M.Layout:
    """One layout of `family` on a road of `town`'s style, fully determined by `seed` (and overrides).

    `road` and `zone` carry a spec's values (wzbench.scenarios.spec): road {speed_mph, lanes_per_direction,
    lane_width, shoulder_left, shoulder_right, median, two_way, curves}, zone {closed_lanes, side, shift_offset,
    workspace_length, buffer_length, exit_gap, arrow_board, parked_cars, speed_limit (mph), remark (lane shifts:
    "scar" / "clean" re-mark the shifted path, wzbench.scenarios.remarking), device_spacing {taper, tangent},
    downstream_taper, junction_distance, workers [(s, d, walk)]}; a value the recipe
    cannot honour is an InputError naming `source` and the spec key. `advance_signs`: "fit" lengthens the approach
    so that every advance warning sign stands on the map (refusing a layout where it cannot); "drop" (default: the
    v2 catalogue's search and the training sets, whose draws must not move) leaves out a sign that would stand
    before the map start. `lead_in_s` (None: the recipe's own approach, as v2): the route starts that many
    seconds of driving at the approach speed before the farthest advance sign. With `validate` (default) a draw that breaks a rule is refused with
    an InputError naming the first violation, so a caller gets either a valid layout or a clear refusal.
    """
    if device_type is not None and device_type not in M.CHANNELISING_TYPES:
        raise InputError("recipe parameters", "device_type",
                         f"unknown value {device_type!r} (allowed: {', '.join(M.CHANNELISING_TYPES)})")
    plan = _Plan(town, family, int(seed), dict(overrides or {}), device_type, road, zone, source, advance_signs,
                 lead_in_s)
    layout = RECIPES[family](plan, layout_id or f"{town}_{family}_{seed}", index)
    if plan.lead_in_s is not None:
        layout.params["route_lead_in_s"] = plan.lead_in_s
    if validate:
        from wzbench.scenarios.validate import validate_layout

        problems = validate_layout(layout)
        if problems:
            field = "seed" if source == "recipe parameters" else "<layout>"
            raise InputError(source, field, f"draw {seed} violates the rules ({len(problems)}): {problems[0]}")
    return layout
