"""A small hand-built layout (a straight 3-lane road with a right-lane closure), built with the model dataclasses.

Used by the tests, the benchmark and the gymnasium env when the generated catalogue is not available. It is
not a catalogue layout: its geometry is simple on purpose (lanes along +x, reference line at y = 0).
"""
from __future__ import annotations

import numpy as np

from wzbench.scenarios import model as M


def _line(x0: float, x1: float, y: float, spacing: float = 2.0) -> list[list[float]]:
    n = max(1, int(round((x1 - x0) / spacing)))
    return [[float(x), float(y)] for x in np.linspace(x0, x1, n + 1)]


def _points_between(p0, p1, spacing):
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    n = max(1, int(round(np.hypot(*(p1 - p0)) / spacing)))
    return [p0 + (p1 - p0) * k / n for k in range(n + 1)]


def _merge_option(y_from: float, y_to: float, x0: float, x1: float, x_end: float, start: float = 0.0):
    """1 m polyline along y_from, a smooth (cosine) transition to y_to over [x0, x1], then along y_to."""
    pts = []
    for x in np.arange(start, x_end + 0.5, 1.0):
        if x <= x0:
            y = y_from
        elif x >= x1:
            y = y_to
        else:
            u = (x - x0) / (x1 - x0)
            y = y_from + (y_to - y_from) * (0.5 - 0.5 * np.cos(np.pi * u))
        pts.append([float(x), float(y)])
    return pts


def closure_layout(n_traffic: int = 4, spacing: float = 2.0, with_barrier: bool = True,
                   layout_id: str = "synthetic_closure") -> M.Layout:
    """Straight 3-lane one-way road along +x (lanes 3.6 m; centres y = 1.8, 5.4, 9.0), right lane closed.

    Merging taper x 200..260 from the right edge (y 10.8) to the lane line (y 7.2), cones along the lane line to
    x 560, downstream taper to x 590; jersey barriers along the right edge in the work space; a work vehicle,
    two workers and three signs. About 150 cones. The route starts in the closed lane and merges left.
    """
    length = 800.0
    w = 3.6
    centres = {"L1": 1.8, "L2": 5.4, "L3": 9.0}
    lines = {"L1": ("solid_yellow", "dashed_white"), "L2": ("dashed_white", "dashed_white"),
             "L3": ("dashed_white", "solid_white")}
    lanes = [
        M.Lane(lane_id=lid, kind="travel", direction=1, width=w, offset=y, left_line=lines[lid][0],
               right_line=lines[lid][1], speed_limit=20.0, geometry={"kind": "straight"},
               centre=_line(0.0, length, y), closed=[[200.0, 590.0]] if lid == "L3" else [],
               s_start=0.0, s_end=length)
        for lid, y in centres.items()
    ]
    road = M.Road(reference=[M.RefSegment("straight", length)], lanes=lanes, speed_limit=20.0, two_way=False,
                  shoulder_left=0.5, shoulder_right=2.0)

    devices: list[M.Device] = []

    def add(kind, x, y, yaw_deg, element):
        h, wd, ln = M.DEVICE_SIZES[kind]
        devices.append(M.Device(device_id=len(devices), type=kind, x=float(x), y=float(y), yaw_deg=float(yaw_deg),
                                length=ln, width=wd, height=h, element=element))

    taper = _points_between((200.0, 10.8), (260.0, 7.2), spacing)
    yaw_t = float(np.degrees(np.arctan2(7.2 - 10.8, 60.0)))
    for p in taper:
        add("traffic_cone", p[0], p[1], yaw_t, "merging_taper")
    for p in _points_between((260.0, 7.2), (560.0, 7.2), spacing * 1.6)[1:]:
        add("traffic_cone", p[0], p[1], 0.0, "work_space")
    yaw_d = float(np.degrees(np.arctan2(10.8 - 7.2, 30.0)))
    for p in _points_between((560.0, 7.2), (590.0, 10.8), spacing)[1:]:
        add("traffic_cone", p[0], p[1], yaw_d, "downstream_taper")
    if with_barrier:
        for k in range(8):
            add("jersey_barrier", 330.0 + 3.81 * k, 11.2, 0.0, "work_space")
    for x in (140.0, 170.0):
        add("drum", x, 11.6, 0.0, "advance_sign")

    props = [
        M.Prop(1000 - 10, "work_vehicle", 400.0, 9.2, 0.0, 6.5, 2.4, 3.0),
        M.Prop(1000 - 9, "worker", 380.0, 8.6, 90.0, 0.5, 0.5, 1.8),
        M.Prop(1000 - 8, "worker", 420.0, 9.6, 0.0, 0.5, 0.5, 1.8),
        M.Prop(1000 - 7, "sign", 60.0, 12.0, 0.0, 0.3, 1.2, 2.1),
        M.Prop(1000 - 6, "sign", 110.0, 12.0, 0.0, 0.3, 1.2, 2.1),
        M.Prop(1000 - 5, "sign", 620.0, 12.0, 0.0, 0.3, 1.2, 2.1),
    ]
    closed_area = [[200.0, 10.8], [260.0, 7.2], [560.0, 7.2], [590.0, 10.8], [590.0, 12.8], [200.0, 12.8]]
    zone = M.WorkZone(speed_limit=15.0, approach_speed=20.0, side="right", offset=3.6, closed_lane_ids=["L3"],
                      elements=[M.ZoneElement("merging_taper", 200.0, 260.0, 10.8, 7.2),
                                M.ZoneElement("work_space", 260.0, 560.0, 7.2, 7.2),
                                M.ZoneElement("downstream_taper", 560.0, 590.0, 7.2, 10.8)],
                      closed_area=closed_area)
    corridor = [
        M.CorridorLane("c1", 1, w, _line(0.0, length, 1.8), ["merge"]),
        M.CorridorLane("c2", 1, w, _line(0.0, length, 5.4), ["merge"]),
    ]
    merge = _merge_option(9.0, 5.4, 120.0, 190.0, 760.0, start=10.0)
    options = [M.TrajectoryOption("merge", "LANEFOLLOW", merge)]
    route = M.Route(option_id="merge", start=[merge[0][0], merge[0][1], 0.0], end=[merge[-1][0], merge[-1][1], 0.0],
                    waypoints=merge, commands=[[0, "LANEFOLLOW"]], trigger=[150.0, 9.0, 0.0],
                    length=float(len(merge) - 1))
    specs = [
        M.TrafficSpec("lead", "option:merge", 45.0, 12.0),
        M.TrafficSpec("slow", "lane:L3", 120.0, 10.0),
        M.TrafficSpec("adjacent", "corridor:c2", 20.0, 14.0),
        M.TrafficSpec("adjacent", "corridor:c1", 70.0, 15.0),
        M.TrafficSpec("slow", "lane:L3", 160.0, 8.0),
    ][:n_traffic]
    return M.Layout(schema_version=M.SCHEMA_VERSION, layout_id=layout_id, index=0, town="town04",
                    family="lane_closure_merge", seed=0, device_type="traffic_cone", road=road, work_zone=zone,
                    devices=devices, props=props, corridor=corridor, trajectory_options=options, route=route,
                    traffic=specs, params={"synthetic": True})


def curved_layout() -> M.Layout:
    """Two lanes on a left arc (circular geometry) and one poly lane, no work zone devices: for network tests."""
    base = closure_layout(n_traffic=0, with_barrier=False, layout_id="synthetic_curve")
    r, cx, cy = 200.0, 0.0, -200.0  # arc from (0, 0) heading +x turning left (towards -y)
    lanes = []
    for lid, off in (("A1", 1.8), ("A2", 5.4)):
        rad = r + off
        phases = np.linspace(np.pi / 2, np.pi / 2 - 0.8, 60)
        pts = [[float(cx + rad * np.cos(p)), float(cy + rad * np.sin(p))] for p in phases]
        lanes.append(M.Lane(lid, "travel", 1, 3.6, off, "solid_white", "dashed_white", 15.0,
                            {"kind": "circular"}, pts, [], 0.0, 0.8 * r))
    xs = np.linspace(0.0, 150.0, 76)
    poly = [[float(x), float(12.0 + 3.0 * np.sin(x / 25.0))] for x in xs]
    lanes.append(M.Lane("P1", "shoulder", 1, 3.0, 12.0, "solid_white", "none", 10.0, {"kind": "poly"}, poly, [],
                        0.0, 150.0))
    base.road.lanes = lanes
    base.devices = []
    base.props = []
    base.traffic = []
    return base
