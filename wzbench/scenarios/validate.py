"""The layout validator: MUTCD rules, corridor and trajectory checks, XML/JSON consistency.

`validate_layout(layout)` returns a list of violation strings (empty = valid). `validate_catalogue`
adds catalogue-wide checks (ids, coverage, XML). Every check recomputes its rule from wzbench.scenarios.mutcd
and the world-frame objects rather than trusting the numbers a recipe recorded.
"""
from __future__ import annotations

from collections import Counter

import numpy as np

from wzbench.geometry import as_points, headings, point_rect_distance, segment_lengths
from wzbench.scenarios import model as M
from wzbench.scenarios import mutcd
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


def check_tapers(layout: M.Layout) -> list[str]:
    out = []
    v = layout.work_zone.approach_speed
    for el in layout.work_zone.elements:
        if el.kind not in TAPER_KINDS:
            continue
        length = el.s_end - el.s_start
        offset = abs(el.d_end - el.d_start)
        if offset < 1e-6:
            out.append(f"{el.kind} at s={el.s_start:.1f} has no lateral offset")
            continue
        need = max(el.length_min, mutcd.min_taper_length(el.kind, offset, v))
        if length + 1e-6 < need:
            out.append(f"{el.kind} at s={el.s_start:.1f} is {length:.1f} m, MUTCD minimum {need:.1f} m "
                       f"(W={offset:.2f} m, v={v:.1f} m/s)")
    return out


def check_spacing(layout: M.Layout) -> list[str]:
    out = []
    by_id = {d.device_id: d for d in layout.devices}
    for el in layout.work_zone.elements:
        devs = [by_id[i] for i in el.device_ids if i in by_id]
        if len(devs) < 2:
            continue
        xy = np.array([[d.x, d.y] for d in devs])
        gaps = segment_lengths(xy)
        if devs[0].type in M.LINE_DEVICES:
            limit = max(d.length for d in devs) + LINE_JOINT_TOL
        elif el.spacing_max > 0:
            limit = el.spacing_max
        else:
            continue
        i = int(np.argmax(gaps))
        if gaps[i] > limit + 1e-6:
            out.append(f"{el.kind} at s={el.s_start:.1f}: device spacing {gaps[i]:.2f} m > limit {limit:.2f} m "
                       f"(devices {devs[i].device_id}-{devs[i + 1].device_id})")
    return out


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


def check_route(layout: M.Layout) -> list[str]:
    out = []
    r = layout.route
    wps = as_points(r.waypoints)
    gaps = segment_lengths(wps)
    if not 150.0 <= r.length <= 3000.0:
        out.append(f"route length {r.length:.0f} m outside [150, 3000]")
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


def validate_layout(layout: M.Layout) -> list[str]:
    """All per-layout rules; returns violations prefixed by the layout id."""
    obs = _obstacles(layout)
    problems = (check_tapers(layout) + check_spacing(layout) + check_corridor(layout, obs)
                + check_options(layout, obs) + check_route(layout))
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
