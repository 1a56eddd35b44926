"""Top-down atlas picture of a layout (matplotlib, Agg): lanes, devices by type, corridor, options, route."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection, PolyCollection  # noqa: E402

from wzbench.geometry import as_points, rect_corners  # noqa: E402
from wzbench.scenarios import model as M  # noqa: E402
from wzbench.scenarios import work_vehicle  # noqa: E402
from wzbench.scenarios.markings import PaintRule  # noqa: E402

_HEX = {k: "#%02x%02x%02x" % rgb for k, rgb in M.OBJECT_COLOURS.items()}
DEVICE_COLOURS = {t: _HEX[t] for t in M.DEVICE_TYPES}
PROP_COLOURS = {k: _HEX[k] for k in M.PROP_KINDS}
LINE_STYLES = {"dashed_white": ("white", (0, (3, 4))), "solid_white": ("white", "-"),
               "solid_yellow": ("#f5c400", "-"), "double_yellow": ("#f5c400", "-")}
SCAR_COLOUR = "#585858"  # a removed line's scar (v4 lane shifts, scenarios.remarking): faint, on #3a3a3a asphalt


def _edges(centre: np.ndarray, width: float):
    d = np.gradient(centre, axis=0)
    n = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
    return centre - n * width / 2, centre + n * width / 2  # left, right (n points to the left for +x travel)


def _lane_lines(layout: M.Layout):
    """(lane index, lane, side -1 left / +1 right, line type, (N, 2) edge points, (N, 2) centre) of every drawn
    line of the map's lanes."""
    for i, lane in enumerate(layout.road.lanes):
        centre = as_points(lane.centre)
        left, right = _edges(centre, lane.width)
        for side, line, pts in ((-1, lane.left_line, left), (1, lane.right_line, right)):
            if line in LINE_STYLES:
                yield i, lane, side, line, pts, centre


def _painted_lines(layout: M.Layout):
    """(lane, line type, side offset, (N, 2) edge points, (N,) painted mask) per drawn line (scenarios.markings)."""
    paint = PaintRule(layout)
    for i, lane, side, line, pts, centre in _lane_lines(layout):
        yield lane, line, side * lane.width / 2, pts, paint.painted(i, centre, side)


def _remark_lines(layout: M.Layout):
    """(line type, (N, 2) points, colour or None) of a v4 re-marked layout's scars (colour SCAR_COLOUR) and
    temporary lines (None: the line type's own); nothing for every other layout (scenarios.remarking)."""
    zone = layout.work_zone
    if not (zone.temporary_lines or zone.removed_lines):
        return
    paint = PaintRule(layout)
    for i, _lane, side, line, pts, centre in _lane_lines(layout):
        scar = paint.scarred(i, centre, side)
        if scar.any():
            yield line, _gapped(pts, scar), SCAR_COLOUR
    for line, pts in paint.temporary:
        yield line, pts, None


def _gapped(values: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """`values` with NaN where a line is not painted (matplotlib leaves a gap there)."""
    out = np.array(values, float)
    out[~keep] = np.nan
    return out


class _Straighten:
    """World -> road frame (station s, offset d) through the layout's reference line."""

    def __init__(self, layout: M.Layout):
        from scipy.spatial import cKDTree

        from wzbench.scenarios.frenet import ReferenceLine

        ref = ReferenceLine(layout.road.reference, layout.road.origin)
        self.s = np.arange(0.0, ref.length, 0.25)
        x, y, self.yaw = ref.pose(self.s)
        self.xy = np.column_stack([x, y])
        self.tree = cKDTree(self.xy)

    def __call__(self, pts) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(pts, dtype=float))[:, :2]
        _, i = self.tree.query(pts)
        rel = pts - self.xy[i]
        c, sn = np.cos(self.yaw[i]), np.sin(self.yaw[i])
        return np.column_stack([self.s[i] + rel[:, 0] * c + rel[:, 1] * sn, -rel[:, 0] * sn + rel[:, 1] * c])


def _straight_panel(ax, layout: M.Layout) -> None:
    """The zone in road coordinates, lateral scale exaggerated, so tapers and spacing can be read."""
    to_sd = _Straighten(layout)
    for lane in layout.road.lanes:
        sd = to_sd(lane.centre)
        ax.fill_between(sd[:, 0], sd[:, 1] - lane.width / 2, sd[:, 1] + lane.width / 2,
                        color="#5a5a5a" if lane.kind == "shoulder" else "#3a3a3a", linewidth=0, zorder=1)
    for lane, line, off, _, keep in _painted_lines(layout):
        sd = to_sd(lane.centre)
        colour, ls = LINE_STYLES[line]
        sign = 1 if lane.direction > 0 else -1
        ax.plot(sd[:, 0], _gapped(sd[:, 1] + sign * off, keep), color=colour, linestyle=ls, linewidth=0.6, zorder=2)
    for line, pts, colour in _remark_lines(layout):
        sd = to_sd(np.nan_to_num(pts, nan=0.0))
        sd[np.isnan(pts).any(axis=1)] = np.nan
        ax.plot(sd[:, 0], sd[:, 1], color=colour or LINE_STYLES[line][0], linestyle=LINE_STYLES[line][1],
                linewidth=0.6, zorder=2)
    ca = to_sd(layout.work_zone.closed_area)
    ax.fill(ca[:, 0], ca[:, 1], color="#ff8c00", alpha=0.25, zorder=2)
    colours = ["#00e5ff", "#ff4da6"]
    for k, opt in enumerate(layout.trajectory_options):
        sd = to_sd(opt.points)
        ax.plot(sd[:, 0], sd[:, 1], color=colours[k % 2], linewidth=1.0, linestyle="--", zorder=4)
    for d in layout.devices:
        (s, dd), = to_sd([[d.x, d.y]])
        board = d.type == "arrow_board"  # drawn large: one board marks a whole taper
        ax.plot(s, dd, ">" if board else "s", color=DEVICE_COLOURS[d.type], markersize=7 if board else 2.2,
                markeredgewidth=0.6 if board else 0.2, markeredgecolor="black", zorder=8 if board else 7)
    for p in layout.props:
        (s, dd), = to_sd([[p.x, p.y]])
        ax.plot(s, dd, "o" if p.kind == "worker" else "s", color=PROP_COLOURS[p.kind], markersize=3, zorder=7)
    for k, (_t, poses) in enumerate(_work_vehicles(layout)):  # v4: where it waits and its pull-out, dashed
        sd = to_sd(poses[:, :2])
        ax.plot(sd[:1, 0], sd[:1, 1], "s", color=PROP_COLOURS["work_vehicle"], markersize=5, markeredgewidth=0.8,
                markeredgecolor="white", zorder=8)
        ax.plot(sd[:, 0], sd[:, 1], color=PROP_COLOURS["work_vehicle"], linewidth=1.0, linestyle="--", zorder=8)
    for el in layout.work_zone.elements:
        if el.kind in ("advance_sign", "end_sign"):
            continue
        ax.axvline(el.s_start, color="white", linewidth=0.3, alpha=0.4, zorder=3)
    rs = to_sd(layout.route.waypoints)
    ax.set_xlim(rs[0, 0] - 10, rs[-1, 0] + 10)
    lo = min(rs[:, 1].min(), min(to_sd(lane.centre)[:, 1].min() for lane in layout.road.lanes)) - 3
    hi = max(rs[:, 1].max(), max(to_sd(lane.centre)[:, 1].max() for lane in layout.road.lanes)) + 3
    ax.set_ylim(hi, lo)
    ax.set_facecolor("#6b8e4e")
    ax.set_xlabel("station s along the road (m)", fontsize=7)
    ax.set_ylabel("offset d (m, right +)", fontsize=7)
    ax.set_title("road frame (lateral scale exaggerated): tapers, buffer, work space", fontsize=8)
    ax.tick_params(labelsize=7)


CONTROL_COLOURS = {"flagger": "#ff3030", "signal": "#30ff60"}  # stop lines by kind (v4 one-lane operations)


def _controls_and_movers(ax, layout: M.Layout) -> None:
    """v4 layouts: each traffic control's stop lines (a bar across its lane, labelled with the kind, its timing
    and the direction it stops), the oncoming platoon's start positions, and the walking workers' paths; nothing
    is drawn for a layout without them (the v2 pictures stay as they are)."""
    for c in layout.controls:
        for ln in c.stop_lines:
            a = np.radians(ln.yaw_deg)
            nx, ny = -np.sin(a), np.cos(a)
            xs = [ln.x - nx * ln.half_width, ln.x + nx * ln.half_width]
            ys = [ln.y - ny * ln.half_width, ln.y + ny * ln.half_width]
            ax.plot(xs, ys, color=CONTROL_COLOURS[c.kind], linewidth=2.5, zorder=8, solid_capstyle="butt")
            timing = f"green {c.green:.0f} s" + (f", yellow {c.yellow:.1f} s" if c.yellow else "") + \
                f", all-red {c.all_red:.1f} s"
            ax.annotate(f"{c.kind} stop ({'route' if ln.direction > 0 else 'oncoming'})\n{timing}", (ln.x, ln.y),
                        xytext=(6, -10 if ln.direction > 0 else 10), textcoords="offset points", fontsize=6,
                        color="white", zorder=9)
        ax.plot([], [], "-", color=CONTROL_COLOURS[c.kind], linewidth=2.5,
                label=f"{c.kind} stop lines (section {c.section_length:.0f} m)")
    for k, w in enumerate(layout.walks):
        pts = as_points(w.points)
        ax.plot(pts[:, 0], pts[:, 1], color=PROP_COLOURS["worker"], linewidth=0.9, linestyle=":", zorder=8,
                label="walking workers" if k == 0 else None)
    for k, (t, poses) in enumerate(_work_vehicles(layout)):
        box = rect_corners(poses[0, 0], poses[0, 1], poses[0, 2], t.length, t.width)
        ax.fill(box[:, 0], box[:, 1], facecolor=PROP_COLOURS["work_vehicle"], edgecolor="white", linewidth=0.6,
                zorder=8, label="work vehicle pulling out" if k == 0 else None)
        ax.plot(poses[:, 0], poses[:, 1], color=PROP_COLOURS["work_vehicle"], linewidth=1.0, linestyle="--", zorder=8)


def _work_vehicles(layout: M.Layout) -> list:
    """(traffic spec, its pull-out poses) of each work vehicle that leaves the work space (v4)."""
    centres = {f"corridor:{c.corridor_id}": c.centre for c in layout.corridor}
    return [(t, work_vehicle.pull_out_poses(centres[t.path], t.s0, t.offset, t.pull_out))
            for t in layout.traffic if t.kind == work_vehicle.KIND and t.path in centres]


def render_atlas(layout: M.Layout, path: str | Path, dpi: int = 110) -> None:
    route = as_points(layout.route.waypoints)
    lo, hi = route.min(axis=0) - 30, route.max(axis=0) + 30
    span = hi - lo
    aspect = span[1] / max(span[0], 1e-6)
    width_in = 14.0
    height_in = float(np.clip(width_in * aspect, 3.0, 9.0))
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(width_in, height_in + 4.5),
                                  gridspec_kw={"height_ratios": [height_in, 3.5]})
    _straight_panel(ax2, layout)
    ax.set_facecolor("#6b8e4e")
    polys = []
    for lane in layout.road.lanes:
        c = as_points(lane.centre)
        left, right = _edges(c, lane.width)
        polys.append(np.vstack([left, right[::-1]]))
    ax.add_collection(PolyCollection(polys, facecolors="#3a3a3a", edgecolors="none", zorder=1))
    shoulders = [np.vstack([*_edges(as_points(lane.centre), lane.width)[0:1],
                            _edges(as_points(lane.centre), lane.width)[1][::-1]])
                 for lane in layout.road.lanes if lane.kind == "shoulder"]
    ax.add_collection(PolyCollection(shoulders, facecolors="#5a5a5a", edgecolors="none", zorder=1))
    for _, line, _, pts, keep in _painted_lines(layout):
        colour, ls = LINE_STYLES[line]
        ax.plot(pts[:, 0], _gapped(pts[:, 1], keep), color=colour, linestyle=ls, linewidth=0.8, zorder=2)
    for line, pts, colour in _remark_lines(layout):  # scars, then temporary lines (v4 lane shifts)
        ax.plot(pts[:, 0], pts[:, 1], color=colour or LINE_STYLES[line][0], linestyle=LINE_STYLES[line][1],
                linewidth=0.8, zorder=2)
    closed = as_points(layout.work_zone.closed_area)
    ax.fill(closed[:, 0], closed[:, 1], color="#ff8c00", alpha=0.18, zorder=2, label="closed area")
    for lane in layout.corridor:
        if lane.direction < 0:
            continue
        c = as_points(lane.centre)
        left, right = _edges(c, lane.width)
        ax.add_collection(PolyCollection([np.vstack([left, right[::-1]])], facecolors="#00bfff", alpha=0.12,
                                         edgecolors="none", zorder=2))
    colours = ["#00e5ff", "#ff4da6"]
    for k, opt in enumerate(layout.trajectory_options):
        p = as_points(opt.points)
        ax.plot(p[:, 0], p[:, 1], color=colours[k % 2], linewidth=1.2, linestyle="--", zorder=4,
                label=f"option {opt.option_id} ({opt.command})")
    ax.plot(route[:, 0], route[:, 1], color="white", linewidth=0.6, zorder=5, alpha=0.9, label="route")
    ax.plot(*route[0], marker="o", color="white", zorder=6)
    ax.plot(*route[-1], marker="*", color="white", markersize=10, zorder=6)
    by_type: dict[str, list] = {}
    for d in layout.devices:
        by_type.setdefault(d.type, []).append(d)
    for dtype, devs in by_type.items():
        corners = rect_corners([d.x for d in devs], [d.y for d in devs], np.radians([d.yaw_deg for d in devs]),
                               [max(d.length, 0.6) for d in devs], [max(d.width, 0.6) for d in devs])
        ax.add_collection(PolyCollection(list(corners), facecolors=DEVICE_COLOURS[dtype], edgecolors="black",
                                         linewidths=0.2, zorder=7))
        ax.plot([], [], "s", color=DEVICE_COLOURS[dtype], label=f"{dtype} ({len(devs)})")
    for kind in M.PROP_KINDS:
        props = [p for p in layout.props if p.kind == kind]
        if not props:
            continue
        corners = rect_corners([p.x for p in props], [p.y for p in props], np.radians([p.yaw_deg for p in props]),
                               [p.length for p in props], [p.width for p in props])
        ax.add_collection(PolyCollection(list(corners), facecolors=PROP_COLOURS[kind], edgecolors="black",
                                         linewidths=0.3, zorder=7))
        ax.plot([], [], "s", color=PROP_COLOURS[kind], label=f"{kind} ({len(props)})")
    _controls_and_movers(ax, layout)
    ax.add_collection(LineCollection([], zorder=1))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(hi[1], lo[1])  # y grows to the right of +x travel: draw it downwards like highway-env
    ax.set_aspect("equal")
    v = layout.work_zone.speed_limit
    mph = layout.params.get("zone_speed_mph", round(v / 0.44704))  # the layout was specified in mph
    ax.set_title(f"{layout.layout_id}  ({layout.family}, {layout.town}, device {layout.device_type}, "
                 f"route {layout.route.length:.0f} m, work-zone limit {v:.1f} m/s ({mph:.0f} mph))", fontsize=10)
    ax.legend(loc="upper left", fontsize=6, ncol=4, framealpha=0.8)
    ax.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi, metadata={"Software": None})
    plt.close(fig)
