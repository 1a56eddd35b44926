"""The layout validator: MUTCD rules, corridor and trajectory checks, XML/JSON consistency.

`validate_layout(layout)` returns a list of violation strings (empty = valid). `check_catalogue`
adds catalogue-wide checks (ids, coverage, XML). Every check recomputes its rule from wzbench.scenarios.mutcd
and the world-frame objects (wzbench.scenarios.measure) rather than trusting the numbers a recipe recorded; a
hand-edited layout is checked exactly like a generated one. Each message names the element, the measured and the
required value and the MUTCD section.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np

from wzbench.geometry import as_points, headings, point_rect_distance, segment_lengths
from wzbench.scenarios import measure as MS
from wzbench.scenarios import model as M
from wzbench.scenarios import mutcd, work_vehicle
from wzbench.scenarios.remarking import check_remarking
from wzbench.scenarios.routes_xml import WAYPOINT_STEP, RouteEntry, route_id_for

EGO_HALF_WIDTH = 1.05
MIN_BODY_CLEARANCE = 0.5
MIN_CORRIDOR_WIDTH = 2.4
TAPER_KINDS = ("merging_taper", "shifting_taper", "return_taper", "shoulder_taper", "downstream_taper",
               "flagger_taper")
LINE_JOINT_TOL = 0.5
NEAR = 6.0  # m: obstacles farther than this from a corridor point do not bound its width


def _obstacles(layout: M.Layout) -> np.ndarray:
    """(K, 5) x, y, yaw_rad, length, width for every device and prop."""
    rows = [(d.x, d.y, np.radians(d.yaw_deg), d.length, d.width) for d in layout.devices]
    rows += [(p.x, p.y, np.radians(p.yaw_deg), p.length, p.width) for p in layout.props]
    return np.array(rows, dtype=float).reshape(-1, 5)


def _distances(points: np.ndarray, obs: np.ndarray) -> np.ndarray:
    if len(obs) == 0:
        return np.full((len(points), 0), np.inf)
    return point_rect_distance(points[:, 0:1], points[:, 1:2], obs[None, :, 0], obs[None, :, 1], obs[None, :, 2],
                               obs[None, :, 3], obs[None, :, 4])


PLACEMENT_TOL = 1.0  # m: devices sit +-0.4 m from their stations (builder.LONG_NOISE), so a measured length may
# fall short of the designed one by up to 0.8 m
TRANSITION_KINDS = ("merging_taper", "shifting_taper", "shoulder_taper", "flagger_taper", "crossover")
TANGENT_KINDS = ("buffer", "work_space", "two_way_section")


def _taper_rule(line: MS.DeviceLine, layout: M.Layout, frame: MS.RoadFrame, v: float) -> tuple[float, float, str]:
    """(W, required length, which lanes) for a taper, W from the lanes its devices sweep across."""
    d_a, d_b = (float(x) for x in line.fit(np.array([line.s_first, line.s_last])))
    lanes = MS.lanes_at(layout, frame, 0.5 * (line.s_first + line.s_last))
    if line.kind == "merging_taper":
        w, ids = MS.crossed_width(lanes, d_a, d_b, ("travel",))
    elif line.kind == "shoulder_taper":
        w, ids = MS.crossed_width(lanes, d_a, d_b, ("shoulder",))
    else:
        w, ids = 0.0, []
    what = f"W = {w:.2f} m, the width of {'+'.join(ids)}" if ids else ""
    if not ids:
        w = abs(d_b - d_a)
        what = f"W = {w:.2f} m, the device line's lateral shift"
    if line.kind == "downstream_taper":
        return w, mutcd.DOWNSTREAM_TAPER[0], what
    return w, mutcd.min_taper_length(line.kind, max(w, 1e-3), v), what


def check_crossovers(layout: M.Layout, lines: list[MS.DeviceLine]) -> list[str]:
    """A median crossover (v4, TA-39): its device line at least L / 2 of the traffic's lateral shift long (a
    shifting taper's rule, MUTCD 6C.08 Table 6C-3), and the route crossing within its stations."""
    out = []
    shift = layout.params.get("crossover_shift")
    for line in (ln for ln in lines if ln.kind == "crossover"):
        if shift is None:
            out.append(f"crossover #{line.index}: no crossover_shift recorded in the layout's params")
            continue
        need = mutcd.min_taper_length("shifting_taper", float(shift), MS.road_speed(layout))
        if line.length + PLACEMENT_TOL < need:
            out.append(f"crossover #{line.index} (s={line.s_first:.1f}): measured {line.length:.1f} m, required "
                       f">= {need:.1f} m (L / 2 for its {float(shift):.2f} m shift; MUTCD 6C.08 Table 6C-3, TA-39)")
    return out


def check_tapers(layout: M.Layout, lines: list[MS.DeviceLine], frame: MS.RoadFrame) -> list[str]:
    """Taper lengths measured from device positions against MUTCD Table 6C-3/6C-4 (L = W S^2/60 below 45 mph,
    W S at and above; merging >= L, shifting/return >= L/2, shoulder >= L/3, downstream 50-100 ft per lane)."""
    out = []
    v = MS.road_speed(layout)
    for line in lines:
        if line.kind not in TAPER_KINDS:
            continue
        where = f"{line.kind} #{line.index} (s={line.s_first:.1f})"
        if len(line.s) < 2:
            out.append(f"{where}: {len(line.s)} device(s); a taper needs a line of devices (MUTCD 6C.08)")
            continue
        d_a, d_b = line.fit(np.array([line.s_first, line.s_last]))
        if abs(d_b - d_a) < 0.1:
            out.append(f"{where}: its devices shift only {abs(d_b - d_a):.2f} m across the road; a taper moves "
                       "traffic sideways (MUTCD 6C.08)")
            continue
        w, need, what = _taper_rule(line, layout, frame, v)
        if line.length + PLACEMENT_TOL < need:
            out.append(f"{where}: measured {line.length:.1f} m, required >= {need:.1f} m ({what}, "
                       f"{v / mutcd.MPH:.0f} mph; MUTCD 6C.08 Table 6C-3/6C-4)")
        if line.kind == "flagger_taper" and line.length > mutcd.FLAGGER_TAPER_MAX + PLACEMENT_TOL:
            out.append(f"{where}: measured {line.length:.1f} m, required <= {mutcd.FLAGGER_TAPER_MAX:.1f} m (a one-lane, "
                       "two-way traffic taper is 50-100 ft; MUTCD 6C.08 Table 6C-3)")
        if line.kind == "downstream_taper":
            lanes = MS.lanes_at(layout, frame, 0.5 * (line.s_first + line.s_last))
            _, ids = MS.crossed_width(lanes, float(d_a), float(d_b), ("travel",))
            top = mutcd.DOWNSTREAM_TAPER_RULE[1] * max(1, len(ids))
            own = float(line.s[-1] - line.s[0])  # its own devices (the line before may end a barrier early)
            if own > top + PLACEMENT_TOL:
                out.append(f"{where}: measured {own:.1f} m, required <= {top:.1f} m (100 ft per lane, "
                           f"{max(1, len(ids))} lane(s); MUTCD 6C.08 Table 6C-3)")
    return out


def check_spacing(layout: M.Layout, lines: list[MS.DeviceLine]) -> list[str]:
    """Gaps between consecutive devices along the lane: <= S ft (S in mph) on tapers and crossovers, <= 2 S ft along
    tangents, about 20 ft (6 m) on downstream tapers; line devices end to end (joints <= 0.5 m). MUTCD 6F.63."""
    out = []
    v = MS.road_speed(layout)
    for line in lines:
        if len(line.s) < 2 or line.kind == "arrow_board":
            continue
        s = np.concatenate([[line.s_first], line.s]) if line.s_first < line.s[0] - 1e-9 else line.s
        gaps = np.diff(s)
        where = f"{line.kind} #{line.index} (s={line.s_first:.1f})"
        if line.types[0] in M.LINE_DEVICES:
            joints = np.diff(line.s) - 0.5 * (line.lengths[1:] + line.lengths[:-1])
            i = int(np.argmax(joints))
            if joints[i] > LINE_JOINT_TOL + 1e-6:
                out.append(f"{where}: measured joint {joints[i]:.2f} m between devices {line.ids[i]}-"
                           f"{line.ids[i + 1]}, required <= {LINE_JOINT_TOL} m (barriers end to end; MUTCD 6F.85)")
            continue
        if line.kind == "downstream_taper":
            limit, rule = mutcd.DOWNSTREAM_SPACING, "about 20 ft on a downstream taper"
        elif line.kind in TAPER_KINDS or line.kind == "crossover":
            limit, rule = mutcd.taper_spacing_max(v), f"S ft on a taper at {v / mutcd.MPH:.0f} mph"
        elif line.kind in TANGENT_KINDS:
            limit, rule = mutcd.tangent_spacing_max(v), f"2 S ft along a tangent at {v / mutcd.MPH:.0f} mph"
        else:
            continue
        i = int(np.argmax(gaps))
        if gaps[i] > limit + 1e-6:
            out.append(f"{where}: measured device spacing {gaps[i]:.2f} m along the lane, required <= {limit:.2f} m "
                       f"({rule}; MUTCD 6F.63)")
    return out


def _interval_gap(a: MS.DeviceLine, b: MS.DeviceLine) -> float:
    """Longitudinal distance between two device lines' extents (0 when they overlap)."""
    return max(0.0, b.s_first - a.s_last, a.s_first - b.s_last)


def _own_gap(a: MS.DeviceLine, b: MS.DeviceLine) -> float:
    """Longitudinal distance between two lines' own devices (not the devices their extents borrow)."""
    return max(0.0, float(b.s[0] - a.s[-1]), float(a.s[0] - b.s[-1]))


def check_buffer(layout: M.Layout, lines: list[MS.DeviceLine]) -> list[str]:
    """Longitudinal buffer between the transition (last taper before the work space) and the work space, against
    the family's documented rule (a fraction of B = Table 6C-2 stopping sight distance; MUTCD 6C.06)."""
    frac = mutcd.BUFFER_FRACTION.get(layout.family)
    if frac is None:
        return []
    works = [ln for ln in lines if ln.kind == "work_space" and np.ptp(ln.s) > 1.0]  # not barricades across a lane
    tapers = [ln for ln in lines if ln.kind in TRANSITION_KINDS]
    if not works or not tapers:
        return [f"buffer: no {'work space' if not works else 'transition taper'} devices to measure it from "
                "(MUTCD 6C.06)"]
    ws = min(works, key=lambda ln: ln.s[0])
    taper = min(tapers, key=lambda t: (_own_gap(t, ws), -t.s[-1]))
    got = _own_gap(taper, ws)
    v = MS.road_speed(layout)
    need = frac * mutcd.buffer_length(v)
    if got + PLACEMENT_TOL < need:
        return [f"buffer after {taper.kind} #{taper.index}: measured {got:.1f} m, required >= {need:.1f} m "
                f"({layout.family}: {frac:g} B, B = {mutcd.buffer_length(v):.1f} m at {v / mutcd.MPH:.0f} mph; "
                "MUTCD 6C.06 Table 6C-2)"]
    return []


def check_work_space(layout: M.Layout, lines: list[MS.DeviceLine], frame: MS.RoadFrame) -> list[str]:
    """The work space is as long as asked (params.workspace_length) and every work vehicle and worker stands inside
    it: between its first and last device, on the closed side of its device line (MUTCD 6C.06)."""
    out = []
    works = [ln for ln in lines if ln.kind == "work_space"]
    if not works:
        return ["work_space: no devices protect a work space (MUTCD 6C.06)"]
    asked = layout.params.get("workspace_length")
    longest = max(works, key=lambda ln: ln.length)
    # barriers and fences come in whole segments: the line may end up to one segment (+ joint) short
    piece = max(longest.lengths) + 0.1 if longest.types[0] in M.LINE_DEVICES else 0.0
    if isinstance(asked, (int, float)) and longest.length + PLACEMENT_TOL + piece < asked:
        out.append(f"work_space #{longest.index}: measured {longest.length:.1f} m, required >= {asked - piece:.1f} m "
                   f"(the work space asked for{', less one barrier segment' if piece else ''}; MUTCD 6C.06)")
    flaggers = {i for c in layout.controls for i in c.prop_ids}  # they stand at their stop lines (check_controls)
    crew = [p for p in layout.props if p.kind in ("work_vehicle", "worker") and p.prop_id not in flaggers]
    if not crew:
        return out
    s, d = frame.project([[p.x, p.y] for p in crew])
    rs, rd = frame.project(layout.route.waypoints)
    o = np.argsort(rs)
    for p, sp, dp in zip(crew, s, d):
        cover = [ln for ln in works if ln.s_first - PLACEMENT_TOL <= sp <= ln.s_last + PLACEMENT_TOL]
        if not cover:
            out.append(f"work_space: {p.kind} {p.prop_id} at s={sp:.1f} stands outside every work space's devices "
                       "(MUTCD 6C.06)")
            continue
        d_route = float(np.interp(sp, rs[o], rd[o]))
        if not any(np.sign(dp - _line_offset(ln, sp)) != np.sign(d_route - _line_offset(ln, sp)) for ln in cover):
            line = min(cover, key=lambda ln: abs(_line_offset(ln, sp) - dp))
            out.append(f"work_space: {p.kind} {p.prop_id} at s={sp:.1f}, d={dp:.1f} stands on the traffic side of "
                       f"work_space #{line.index} (devices at d={_line_offset(line, sp):.1f}, route at "
                       f"d={d_route:.1f}; MUTCD 6C.06)")
    return out


def _line_offset(line: MS.DeviceLine, s: float) -> float:
    """A device line's offset at station s, between its devices (a fork's gore lines curve: no straight fit)."""
    if len(line.s) < 2 or np.ptp(line.s) < 1e-6:
        return float(np.mean(line.d))
    return float(np.interp(s, line.s, line.d))


def check_signs(layout: M.Layout, lines: list[MS.DeviceLine], frame: MS.RoadFrame) -> list[str]:
    """Three advance warning signs upstream of the transition at the A, B, C spacing of the road type, A from the
    transition to the nearest sign (MUTCD 6C.04, Table 6C-1)."""
    rtype = layout.params.get("road_type")  # the road's class (Table 6C-1 column); measured when not recorded
    if rtype not in mutcd.SIGN_SPACING:
        v = MS.road_speed(layout)
        freeway = mutcd.arrow_board_required(MS.is_one_way(layout), MS.forward_lane_count(layout), v)
        rtype = mutcd.road_type(v, freeway, MS.forward_lane_count(layout) >= 2)
    tapers = [ln for ln in lines if ln.kind in TAPER_KINDS] or lines  # no taper (a fork): its first device
    signs = [p for p in layout.props if p.kind == "sign"]
    if not tapers or not signs:
        return [f"advance_sign: {'no signs' if not signs else 'no devices'} to measure (MUTCD 6C.04)"]
    s, _ = frame.project([[p.x, p.y] for p in signs])
    start = min(ln.s_first for ln in tapers)
    up = np.sort(s[s < start - 1.0])[::-1]  # nearest first
    need = mutcd.SIGN_SPACING[rtype]
    # a sign whose place lies upstream of the modelled road's start (station 0) is beyond the map
    on_map = int(sum(start - np.cumsum(need) >= -PLACEMENT_TOL))
    if len(up) < on_map:
        return [f"advance_sign: measured {len(up)} sign(s) upstream of the transition at s={start:.1f}, required "
                f"{on_map} (A, B, C = {', '.join(f'{x:.0f}' for x in need)} m, {rtype}; MUTCD 6C.04 Table 6C-1)"]
    gaps = [start - up[0], up[0] - up[1], up[1] - up[2]][:on_map] if len(up) >= 3 else \
        [start - up[0]] + [float(x) for x in -np.diff(up)][:on_map - 1]
    out = []
    for name, got, req in zip("ABC", gaps, need):
        if got + PLACEMENT_TOL < req:
            out.append(f"advance_sign: distance {name} measured {got:.1f} m, required >= {req:.0f} m ({rtype}; "
                       "MUTCD 6C.04 Table 6C-1)")
    return out


def check_arrow_boards(layout: M.Layout, lines: list[MS.DeviceLine], frame: MS.RoadFrame) -> list[str]:
    """One arrow board per merging taper that closes a travel lane of a freeway (one-way, >= 2 lanes, >= 50 mph),
    within 30 m of the taper, on its closed side (MUTCD 6F.61, TA-33 / TA-37)."""
    v = MS.road_speed(layout)
    if not mutcd.arrow_board_required(MS.is_one_way(layout), MS.forward_lane_count(layout), v):
        return []
    boards = [d for d in layout.devices if d.type == "arrow_board"]
    bs, bd = frame.project([[b.x, b.y] for b in boards]) if boards else (np.zeros(0), np.zeros(0))
    out = []
    for line in lines:
        if line.kind != "merging_taper" or len(line.s) < 2:
            continue
        d_a, d_b = (float(x) for x in line.fit(np.array([line.s_first, line.s_last])))
        _, ids = MS.crossed_width(MS.lanes_at(layout, frame, 0.5 * (line.s_first + line.s_last)), d_a, d_b,
                                  ("travel",))
        if not ids:
            continue
        side = np.sign(d_a - d_b)  # towards the closed side
        near = (bs >= line.s_first - 30.0) & (bs <= line.s_last + 30.0) & (side * (bd - line.fit(bs)) > 0)
        if not near.any():
            out.append(f"{line.kind} #{line.index} (s={line.s_first:.1f}): measured 0 arrow boards, required 1 on a "
                       f"freeway lane closure ({v / mutcd.MPH:.0f} mph; MUTCD 6F.61, TA-33/TA-37)")
    return out


def check_label(layout: M.Layout) -> list[str]:
    placed = sorted({d.type for d in layout.devices})
    if layout.device_type not in placed:
        return [f"device_type: label {layout.device_type!r} but the layout places {', '.join(placed) or 'nothing'} "
                "(the label must be a placed type)"]
    return []


def _clear_widths(centre: np.ndarray, width: float, obs: np.ndarray) -> np.ndarray:
    """Width between the nearest obstacle faces left and right of each corridor point, capped by the lane."""
    if len(obs) == 0:
        return np.full(len(centre), width)
    dist = _distances(centre, obs)
    yaw = headings(centre)
    rel = obs[None, :, :2] - centre[:, None, :]
    cross = np.cos(yaw)[:, None] * rel[..., 1] - np.sin(yaw)[:, None] * rel[..., 0]  # > 0: obstacle on the right
    half = width / 2
    d_right = np.where((cross > 0) & (dist < NEAR), dist, np.inf).min(axis=1)
    d_left = np.where((cross <= 0) & (dist < NEAR), dist, np.inf).min(axis=1)
    return np.minimum(d_left, half) + np.minimum(d_right, half)


def check_corridor(layout: M.Layout, obs: np.ndarray) -> list[str]:
    out = []
    for lane in layout.corridor:
        c = as_points(lane.centre)
        if lane.width < MIN_CORRIDOR_WIDTH:
            out.append(f"corridor {lane.corridor_id} is {lane.width:.2f} m wide (< {MIN_CORRIDOR_WIDTH})")
        gaps = segment_lengths(c)
        if len(gaps) and gaps.max() > 1.5:
            out.append(f"corridor {lane.corridor_id} has a {gaps.max():.1f} m gap between centre points")
        clear = _clear_widths(c, lane.width, obs)
        near = _distances(c, obs).min(axis=1) < NEAR if len(obs) else np.zeros(len(c), bool)
        bad = np.where(near & (clear < mutcd.MIN_OPEN_LANE_WIDTH - 1e-6))[0]
        if len(bad):
            i = bad[np.argmin(clear[bad])]
            out.append(f"corridor {lane.corridor_id}: open width {clear[i]:.2f} m to device faces at "
                       f"({c[i, 0]:.1f}, {c[i, 1]:.1f}) (< {mutcd.MIN_OPEN_LANE_WIDTH})")
        if np.any(clear < MIN_CORRIDOR_WIDTH - 1e-6):
            out.append(f"corridor {lane.corridor_id} narrower than {MIN_CORRIDOR_WIDTH} m")
    return out


def _inside_corridor(points: np.ndarray, layout: M.Layout) -> np.ndarray:
    from wzbench.geometry import project_points

    inside = np.zeros(len(points), bool)
    for lane in layout.corridor:
        if lane.direction < 0:
            continue
        dist, *_ = project_points(as_points(lane.centre), points)
        inside |= dist <= lane.width / 2 + 1e-6
    return inside


def check_options(layout: M.Layout, obs: np.ndarray) -> list[str]:
    out = []
    need = EGO_HALF_WIDTH + MIN_BODY_CLEARANCE
    for opt in layout.trajectory_options:
        pts = as_points(opt.points)
        outside = ~_inside_corridor(pts, layout)
        if outside.any():
            i = int(np.argmax(outside))
            out.append(f"option {opt.option_id} leaves the corridor at ({pts[i, 0]:.1f}, {pts[i, 1]:.1f}) "
                       f"({int(outside.sum())} points)")
        if len(obs):
            dmin = _distances(pts, obs).min(axis=1)
            i = int(np.argmin(dmin))
            if dmin[i] < need - 1e-6:
                out.append(f"option {opt.option_id}: {dmin[i] - EGO_HALF_WIDTH:.2f} m body clearance to a device "
                           f"at ({pts[i, 0]:.1f}, {pts[i, 1]:.1f}) (< {MIN_BODY_CLEARANCE})")
    commands = {o.command for o in layout.trajectory_options}
    if len(layout.trajectory_options) != len(commands):
        out.append("trajectory options must carry distinct route commands")
    if layout.family in ("fork", "exit_ramp") and len(layout.trajectory_options) != 2:
        out.append(f"{layout.family} needs two trajectory options")
    return out


# m: a sanity range; a freeway double closure with its full advance warning area (805 + 457 + 305 m of signs,
# MUTCD Table 6C-1) and the v4 lead-in before them runs to about 3.1 km
ROUTE_LENGTH = (150.0, 4000.0)


def check_route(layout: M.Layout) -> list[str]:
    out = []
    r = layout.route
    wps = as_points(r.waypoints)
    gaps = segment_lengths(wps)
    if not ROUTE_LENGTH[0] <= r.length <= ROUTE_LENGTH[1]:
        out.append(f"route length {r.length:.0f} m outside [{ROUTE_LENGTH[0]:.0f}, {ROUTE_LENGTH[1]:.0f}]")
    if abs(gaps.sum() - r.length) > 0.5:
        out.append(f"route length {r.length:.1f} m does not match its waypoints ({gaps.sum():.1f} m)")
    if gaps.min() < 0.9 or gaps.max() > 1.1:
        out.append(f"waypoint spacing {gaps.min():.2f}-{gaps.max():.2f} m, expected 1 m")
    opt = next((o for o in layout.trajectory_options if o.option_id == r.option_id), None)
    if opt is not None and not np.allclose(as_points(opt.points), wps, atol=1e-3):
        out.append("route waypoints differ from its trajectory option")
    idx = [c[0] for c in r.commands]
    if idx != sorted(idx) or idx[0] != 0 or idx[-1] >= len(wps):
        out.append(f"route commands are not ordered waypoint indices starting at 0: {idx}")
    if np.hypot(*(np.array(r.start[:2]) - wps[0])) > 0.01 or np.hypot(*(np.array(r.end[:2]) - wps[-1])) > 0.01:
        out.append("route start/end do not match its waypoints")
    return out


def check_controls(layout: M.Layout, lines: list[MS.DeviceLine], frame: MS.RoadFrame) -> list[str]:
    """One-lane two-way traffic control (v4): each stop line stands on its lane, at least MUTCD Table 6E-1's
    distance (the stopping sight distance) before the work space for its direction, with nothing of the zone
    between the route direction's line and the taper; the recorded section length matches the lines; a flagger
    stands beside each line; a signal's yellow is 3-6 s (MUTCD 4D.26) and its all-red clears the section
    (ITE: (W + L) / v)."""
    out = []
    if not layout.controls:
        return out
    v_road, v_zone = layout.work_zone.approach_speed, layout.work_zone.speed_limit
    need = mutcd.flagger_station_distance(v_road)
    works = [ln for ln in lines if ln.kind == "work_space"]
    tapers = [ln for ln in lines if ln.kind in TRANSITION_KINDS]
    props = {p.prop_id: p for p in layout.props}
    for c in layout.controls:
        where = f"{c.kind} {c.control_id}"
        by_dir = {ln.direction: ln for ln in c.stop_lines}
        if set(by_dir) != {1, -1}:
            out.append(f"{where}: needs one stop line a direction (+1 and -1), has {sorted(by_dir)}")
            continue
        (s1, s2), (d1, d2) = frame.project([[by_dir[1].x, by_dir[1].y], [by_dir[-1].x, by_dir[-1].y]])
        if works:
            w0, w1 = min(ln.s_first for ln in works), max(ln.s_last for ln in works)
            if w0 - s1 + PLACEMENT_TOL < need:
                out.append(f"{where}: stop line measured {w0 - s1:.1f} m before the work space, required >= "
                           f"{need:.1f} m ({v_road / mutcd.MPH:.0f} mph; MUTCD 6E.08 Table 6E-1)")
            if s2 - w1 + PLACEMENT_TOL < need:
                out.append(f"{where}: oncoming stop line measured {s2 - w1:.1f} m past the work space, required >= "
                           f"{need:.1f} m (MUTCD 6E.08 Table 6E-1)")
        if tapers and s1 > min(ln.s_first for ln in tapers) - 1.0:
            out.append(f"{where}: stop line at s={s1:.1f} stands inside the transition (it starts at "
                       f"s={min(ln.s_first for ln in tapers):.1f}); traffic stops before the taper (MUTCD TA-10)")
        if abs((s2 - s1) - c.section_length) > 1.0:
            out.append(f"{where}: section_length {c.section_length:.1f} m, the stop lines are {s2 - s1:.1f} m apart")
        if c.kind == "flagger":
            for ln in c.stop_lines:
                near = [props[i] for i in c.prop_ids if i in props and props[i].kind == "flagger"
                        and math.hypot(props[i].x - ln.x, props[i].y - ln.y) <= ln.half_width + 6.0]
                if not near:
                    out.append(f"{where}: no flagger stands beside the direction {ln.direction:+d} stop line "
                               "(MUTCD 6E.08: the flagger station is at the stop line)")
        else:
            for ln in c.stop_lines:
                if not any(i in props and props[i].kind == "temporary_signal"
                           and math.hypot(props[i].x - ln.x, props[i].y - ln.y) <= 15.0 for i in c.prop_ids):
                    out.append(f"{where}: no signal head stands beside the direction {ln.direction:+d} stop line "
                               "(MUTCD 6F.84)")
            if not mutcd.YELLOW_RANGE[0] - 1e-6 <= c.yellow <= mutcd.YELLOW_RANGE[1] + 1e-6:
                out.append(f"{where}: yellow {c.yellow:.1f} s, allowed 3-6 s (MUTCD 4D.26)")
        clear = mutcd.red_clearance(s2 - s1, v_zone)
        if c.all_red + 1e-6 < clear - 0.5:
            out.append(f"{where}: all-red {c.all_red:.1f} s does not clear the {s2 - s1:.1f} m section at "
                       f"{v_zone:.1f} m/s (required >= {clear:.1f} s: (W + L) / v, ITE)")
    return out


WALK_ROUTE_CLEAR = 1.5  # m from a walking worker's path to the route: the ego's half width + the worker's + 0.25


def check_walks(layout: M.Layout, frame: MS.RoadFrame) -> list[str]:
    """Walking workers (v4): each walks a worker prop's path inside a work space's span, at a walking speed, and at
    least WALK_ROUTE_CLEAR from the route (they stay in the closed area, however near its device line)."""
    out = []
    if not layout.walks:
        return out
    kinds = {p.prop_id: p.kind for p in layout.props}
    works = [e for e in layout.work_zone.elements if e.kind == "work_space"]
    wps = as_points(layout.route.waypoints)
    for w in layout.walks:
        where = f"walk of prop {w.prop_id}"
        if kinds.get(w.prop_id) != "worker":
            out.append(f"{where}: not a worker ({kinds.get(w.prop_id, 'no such prop')})")
            continue
        pts = as_points(w.points)
        s, _ = frame.project(pts)
        if not any(min(e.s_start, e.s_end) - PLACEMENT_TOL <= s.min() and s.max() <= max(e.s_start, e.s_end)
                   + PLACEMENT_TOL for e in works):
            out.append(f"{where}: walks s={s.min():.1f}-{s.max():.1f}, outside every work space (MUTCD 6C.06)")
        gap = float(np.min(np.hypot(pts[:, None, 0] - wps[None, :, 0], pts[:, None, 1] - wps[None, :, 1])))
        if gap < WALK_ROUTE_CLEAR:
            out.append(f"{where}: passes {gap:.2f} m from the route (required >= {WALK_ROUTE_CLEAR:.2f} m)")
        if not 0.5 <= w.speed <= 2.0:
            out.append(f"{where}: speed {w.speed:.2f} m/s, allowed 0.5-2.0 (walking)")
    return out


SIGN_BESIDE_ROUTE = 25.0  # m: farther from the route than the far shoulder of a 4-lane freeway: not a sign it passes


def check_signs_passed(layout: M.Layout) -> list[str]:
    """A layout built with a route lead-in (params route_lead_in_s, every layout outside the v2 catalogue): each
    advance warning sign stands beside the route, at least lead_in_s of driving at the approach speed after its
    start, so the ego passes every sign meant for it (measured along the route's waypoints)."""
    lead = layout.params.get("route_lead_in_s")
    if lead is None:
        return []
    wps = as_points(layout.route.waypoints)
    along = np.concatenate([[0.0], np.cumsum(segment_lengths(wps))])
    need = float(lead) * layout.work_zone.approach_speed

    def nearest(x: float, y: float) -> tuple[int, float]:
        dist = np.hypot(wps[:, 0] - x, wps[:, 1] - y)
        k = int(np.argmin(dist))
        return k, float(dist[k])

    transition = min((along[nearest(d.x, d.y)[0]] for d in layout.devices), default=along[-1])
    out = []
    for p in (p for p in layout.props if p.kind == "sign"):
        k, dist = nearest(p.x, p.y)
        if along[k] >= transition:
            continue  # downstream of the first device: the END ROAD WORK sign
        if k == 0 and dist > SIGN_BESIDE_ROUTE:
            out.append(f"route: advance sign {p.prop_id} stands {dist:.1f} m before the route start (required: "
                       f">= {need:.1f} m after it, {float(lead):g} s at {layout.work_zone.approach_speed:.1f} m/s)")
        elif dist > SIGN_BESIDE_ROUTE:
            out.append(f"route: advance sign {p.prop_id} stands {dist:.1f} m from the route (allowed: <= "
                       f"{SIGN_BESIDE_ROUTE:.0f} m, a sign the route passes)")
        elif along[k] + PLACEMENT_TOL < need:
            out.append(f"route: advance sign {p.prop_id} measured {along[k]:.1f} m after the route start, required "
                       f">= {need:.1f} m ({float(lead):g} s at {layout.work_zone.approach_speed:.1f} m/s)")
    return out


def validate_layout(layout: M.Layout) -> list[str]:
    """All per-layout rules, measured from the world-frame geometry; returns violations prefixed by the layout id."""
    obs = _obstacles(layout)
    frame = MS.RoadFrame(layout)
    lines = MS.device_lines(layout, frame)
    problems = (check_tapers(layout, lines, frame) + check_spacing(layout, lines) + check_buffer(layout, lines)
                + check_work_space(layout, lines, frame) + check_signs(layout, lines, frame)
                + check_arrow_boards(layout, lines, frame) + check_label(layout) + check_corridor(layout, obs)
                + check_options(layout, obs) + check_route(layout) + check_signs_passed(layout)
                + check_remarking(layout, frame) + check_controls(layout, lines, frame) + check_walks(layout, frame)
                + check_crossovers(layout, lines) + work_vehicle.problems(layout))
    if not layout.devices:
        problems.append("layout has no devices")
    return [f"{layout.layout_id}: {p}" for p in problems]


def check_catalogue(layouts: list[M.Layout], routes: list[RouteEntry] | None, xml_name: str = "routes") -> list[str]:
    out = []
    ids = Counter(lay.layout_id for lay in layouts)
    out += [f"duplicate layout id {k}" for k, n in ids.items() if n > 1]
    dup_idx = [k for k, n in Counter(lay.index for lay in layouts).items() if n > 1]
    out += [f"layout index {k} is used by more than one layout" for k in sorted(dup_idx)]
    if len(layouts) >= 76 and sorted(lay.index for lay in layouts) != list(range(len(layouts))):
        out.append("catalogue layout indices are not 0..N-1")
    types = {d.type for lay in layouts for d in lay.devices}
    missing = [t for t in M.DEVICE_TYPES if t not in types]
    if missing and len(layouts) >= 76:
        out.append(f"device types missing from the catalogue: {', '.join(missing)}")
    if len(layouts) >= 76:
        fam_towns: dict[str, set] = {}
        town_fams: dict[str, set] = {}
        for lay in layouts:
            fam_towns.setdefault(lay.family, set()).add(lay.town)
            town_fams.setdefault(lay.town, set()).add(lay.family)
        out += [f"town {t} has only {len(f)} families (< 4)" for t, f in town_fams.items() if len(f) < 4]
        out += [f"family {f} appears in only {len(t)} town(s) (< 2)" for f, t in fam_towns.items() if len(t) < 2]
    if routes is not None:
        by_id = {lay.layout_id: lay for lay in layouts}
        seen = Counter(r.route_id for r in routes)
        out += [f"{xml_name}: duplicate route id {k}" for k, n in seen.items() if n > 1]
        if len(layouts) >= 76 and len(routes) != 3 * len(layouts):
            out.append(f"{xml_name}: {len(routes)} routes for {len(layouts)} layouts (expected {3 * len(layouts)})")
        routed = {r.layout_id for r in routes}
        out += [f"{xml_name}: layout {lay.layout_id} has no route" for lay in layouts if lay.layout_id not in routed]
        for r in routes:
            lay = by_id.get(r.layout_id)
            if lay is None:
                out.append(f"{xml_name}: route {r.route_id} names unknown layout {r.layout_id}")
                continue
            if r.town != lay.town:
                out.append(f"{xml_name}: route {r.route_id} town {r.town} != layout town {lay.town}")
            if r.route_id != route_id_for(lay.index, r.weather_id):
                out.append(f"{xml_name}: route {r.route_id} should be {route_id_for(lay.index, r.weather_id)}")
            if any(abs(r.weather[k] - v) > 1e-6 for k, v in M.WEATHERS[r.weather_id].items()):
                out.append(f"{xml_name}: route {r.route_id} weather parameters differ from {r.weather_id}")
            dense = as_points(lay.route.waypoints)
            keep = list(range(0, len(dense), WAYPOINT_STEP))
            if keep[-1] != len(dense) - 1:
                keep.append(len(dense) - 1)
            if len(keep) != len(r.waypoints) or not np.allclose(r.waypoints[:, :2], dense[keep], atol=2e-3):
                out.append(f"{xml_name}: route {r.route_id} waypoints are not the layout route's (every "
                           f"{WAYPOINT_STEP} m)")
            if np.hypot(*(r.waypoints[-1, :2] - dense[-1])) > 0.01 or np.hypot(*(r.waypoints[0, :2] - dense[0])) > 0.01:
                out.append(f"{xml_name}: route {r.route_id} does not start/end where the layout route does")
            if np.hypot(r.trigger[0] - lay.route.trigger[0], r.trigger[1] - lay.route.trigger[1]) > 0.01:
                out.append(f"{xml_name}: route {r.route_id} trigger point differs from the layout")
    return out
