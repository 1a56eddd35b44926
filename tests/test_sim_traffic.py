"""Traffic: IDM vehicles follow their polyline, merge out of the closed lane (also from a standstill),
pass the closure without deadlock, and never drive into the ego."""
import math

import numpy as np

from tests.sim_fixtures import closure_layout, traffic_layout
from wzbench.control import Control
from wzbench import geometry as G
from wzbench.sim import compile


def _max_overlap(vehicles):
    worst = -math.inf
    for i, a in enumerate(vehicles):
        for b in vehicles[i + 1:]:
            d = G.obb_overlap_depth(a.x, a.y, math.cos(a.yaw), math.sin(a.yaw), a.length / 2, a.width / 2,
                                    np.array([b.x]), np.array([b.y]), np.array([math.cos(b.yaw)]),
                                    np.array([math.sin(b.yaw)]), np.array([b.length / 2]), np.array([b.width / 2]))
            worst = max(worst, float(d[0]))
    return worst


def _park_ego(w, x=5.0, y=-30.0):
    w.ego.x, w.ego.y = x, y  # off the road, out of everyone's way


def test_closed_lane_vehicle_merges_and_passes_the_closure():
    w = compile(traffic_layout([("slow", "lane:L3", 60.0, 12.0)]), seed=1)
    _park_ego(w)
    tv = w._traffic[0]
    lane_end = tv.path.lane_end
    assert 195.0 < lane_end < 205.0  # where the lane strip enters the closed area (taper starts at x 200)
    max_y_in_zone = -math.inf
    for _ in range(1600):
        w.step(Control(brake=1.0))
        if tv.active and 210.0 < tv.x < 590.0:
            max_y_in_zone = max(max_y_in_zone, tv.y + 0.5 * tv.width)
    assert tv.merged and tv.path.name == "corridor:c2"
    assert not tv.active  # it drove to the end of its path and left
    assert max_y_in_zone < 7.2  # stayed left of the cone line through the work space


def test_merge_from_standstill_when_the_target_lane_is_busy():
    platoon = [("adjacent", "corridor:c2", s, 7.0) for s in (150.0, 160.0, 170.0, 180.0, 190.0)]
    w = compile(traffic_layout(platoon + [("slow", "lane:L3", 180.0, 8.0)]), seed=0)
    _park_ego(w)
    tv = w._traffic[-1]
    min_speed_near_end, t_merge, worst = math.inf, None, -math.inf
    for k in range(1800):
        w.step(Control(brake=1.0))
        worst = max(worst, _max_overlap(w.traffic))
        if not tv.merged:
            min_speed_near_end = min(min_speed_near_end, tv.speed)
        elif t_merge is None:
            t_merge = k
    assert min_speed_near_end < 0.1  # it had to wait at the lane end
    assert t_merge is not None and t_merge > 20  # ... and merged once the platoon had passed
    assert tv.x > 600.0 or not tv.active  # then went through the whole zone (it ends at x 590)
    assert worst < 0.0  # no two traffic vehicles ever overlapped


def test_traffic_stops_behind_a_stopped_ego_without_collision():
    w = compile(traffic_layout([("lead", "lane:L2", 20.0, 14.0)]), seed=0)
    w.ego.x, w.ego.y, w.ego.yaw = 150.0, 5.4, 0.0
    events = []
    for _ in range(600):
        events += w.step(Control(brake=1.0))
    tv = w.traffic[0]
    assert events == []
    assert tv.speed < 0.05
    gap = (w.ego.x - w.ego.length / 2) - (tv.x + tv.length / 2)
    assert 1.0 < gap < 6.0


def test_default_catalogue_style_traffic_runs_without_deadlock():
    w = compile(closure_layout(n_traffic=5), seed=2)
    _park_ego(w)
    for _ in range(2400):
        w.step(Control(brake=1.0))
    assert w.traffic == []  # all five reached the end of their paths


def test_catalogue_closed_lanes_are_passable_by_traffic():
    import copy
    import glob
    from pathlib import Path

    from wzbench.scenarios import model as M
    from wzbench.scenarios.layout_io import load_layout

    files = sorted(glob.glob(str(Path(__file__).resolve().parents[1] / "scenarios" / "layouts" / "*.json")))
    if not files:
        import pytest

        pytest.skip("no generated catalogue")
    checked = 0
    for f in files[::5]:
        lay = load_layout(f)
        w0 = compile(lay, seed=0, traffic=False)
        for ln in lay.road.lanes:
            p = w0.paths[f"lane:{ln.lane_id}"]
            if not math.isfinite(p.lane_end) or w0._merge_target(p) is None:
                continue
            lay2 = copy.deepcopy(lay)
            lay2.traffic = [M.TrafficSpec("slow", p.name, max(0.0, p.lane_end - 120.0), 10.0)]
            w = compile(lay2, seed=0)
            _park_ego(w, x=-5000.0, y=-5000.0)
            tv = w._traffic[0]
            for _ in range(4000):
                w.step(Control(brake=1.0))
                if not tv.active:
                    break
            assert tv.merged and not tv.active, (f, ln.lane_id, tv.s, tv.speed)
            checked += 1
    assert checked >= 5
