"""Criteria of protocol wzbench-v2 driven with hand-made trajectories (no simulator)."""
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wzbench.runner import criteria as C
from wzbench.runner.status import Failure
from wzbench.runner.route import ClosedArea, LaneIndex, RouteGeometry
from wzbench.runner.scoring import INFRACTION_KEYS

ROOT = Path(__file__).resolve().parents[1]


def straight_route(length=100, limit=10.0):
    pts = np.column_stack([np.arange(length + 1, dtype=float), np.zeros(length + 1)])
    return RouteGeometry.build(pts, np.full(len(pts), limit), np.zeros(len(pts), bool))


def one_lane(length=100, width=3.5):
    centre = np.column_stack([np.arange(0, length + 1, 2.0), np.zeros(length // 2 + 1)])
    return LaneIndex([(centre, width)])


@dataclass
class Ev:
    other_id: int
    other_class: str = "static"
    other_type: str = "traffic_cone"
    blueprint: str = "static.prop.trafficcone"
    ego_speed: float = 5.0


class AllInside:
    def inside(self, x, y, yaw):
        return True


# ---------------------------------------------------------------------------------------- route completion
def test_route_completion_advances_only_past_points_and_at_most_three_per_tick():
    rc = C.RouteCompletion(straight_route())
    assert rc.update(0.5, 0.0) == 0.0  # point 1 (x=1) not yet passed
    assert rc.index == 0
    rc.update(10.5, 3.0)  # far ahead: the window only reaches 3 points
    assert rc.index == 3
    assert rc.percentage == 3.0
    rc.update(2.0, 0.0)  # driving back never lowers the index
    assert rc.index == 3


def test_route_completed_needs_99_percent_and_10_m_from_the_end():
    route = straight_route()
    rc = C.RouteCompletion(route)
    for x in np.arange(0.5, 99.6, 0.5):
        rc.update(float(x), 0.0)
    assert rc.index == 99 and not rc.completed  # 99.00 % is not > 99 %
    rc.update(100.2, 0.0)
    assert rc.completed and rc.percentage == 100.0


def test_route_not_completed_when_far_from_the_last_point():
    rc = C.RouteCompletion(straight_route())
    for x in np.arange(0.5, 101, 0.5):
        rc.update(float(x), 12.0)  # parallel, 12 m to the side: points are passed, the target is not reached
    assert rc.index == 100 and not rc.completed
    assert rc.percentage == 100.0  # every point passed, yet the target was not reached


def test_points_are_not_passed_from_15_m_or_more_away():
    """A parallel wrong branch (a fork taken the wrong way) earns no completion once 15 m from the route."""
    rc = C.RouteCompletion(straight_route())
    for x in np.arange(0.5, 101, 0.5):
        rc.update(float(x), 15.0)
    assert rc.index == 0 and rc.percentage == 0.0
    rc = C.RouteCompletion(straight_route())
    for x in np.arange(0.5, 101, 0.5):
        rc.update(float(x), 0.0 if x <= 40.5 else 20.0)  # on the route past x = 40, then on a branch 20 m away
    assert rc.index == 40 and rc.percentage == 40.0


# ---------------------------------------------------------------------------------------- outside route lanes
@pytest.mark.parametrize("y,yaw_deg,inside", [
    (0.0, 0.0, True), (2.2, 0.0, True), (-2.24, 0.0, True), (2.3, 0.0, False), (-2.3, 0.0, False),
    (0.0, 119.0, True), (0.0, 121.0, False), (0.0, 180.0, False), (0.0, -119.0, True),
])
def test_lane_index_half_width_plus_half_metre_and_wrong_way(y, yaw_deg, inside):
    assert one_lane().inside(50.3, y, math.radians(yaw_deg)) is inside


def test_lane_index_handles_lanes_in_both_directions():
    fwd = np.column_stack([np.arange(0, 101, 2.0), np.zeros(51)])
    back = np.column_stack([np.arange(100, -1, -2.0), np.full(51, -3.5)])
    idx = LaneIndex([(fwd, 3.5), (back, 3.5)])
    assert idx.inside(40.0, -3.5, math.pi)  # oncoming lane, driven its way
    assert not idx.inside(40.0, -3.5, 0.0)  # oncoming lane against its direction, too far from the forward lane
    assert idx.inside(40.0, -1.6, 0.0)  # still within the forward lane's allowance


def test_outside_route_lanes_counts_only_route_passed_and_formats_like_carla():
    crit = C.OutsideRouteLanes(one_lane())
    crit.update(10.0, 0.0, 0.0, 7.0)
    crit.update(11.0, 5.0, 0.0, 3.0)  # outside for 3 m of passed route
    crit.update(12.0, 5.0, 0.0, 0.0)  # no route passed: nothing added
    assert crit.wrong == 3.0 and crit.passed == 10.0
    assert crit.percentage == pytest.approx(30.0)
    assert crit.messages() == ["Agent went outside its route lanes for about 3.000 meters "
                               "(30.00% of the completed route)"]
    assert crit.penalty() == pytest.approx(0.7)
    # Bench2Drive's global record parses word 8 of the message as metres
    assert float(crit.messages()[0].split(" ")[8]) == 3.0


def test_outside_route_lanes_without_infraction_has_no_message():
    crit = C.OutsideRouteLanes(one_lane())
    crit.update(10.0, 0.0, 0.0, 5.0)
    assert crit.messages() == [] and crit.penalty() == 1.0


# ---------------------------------------------------------------------------------------- collisions
def test_collision_dedup_same_id_within_5_s_distance_5_m_and_slow_ego():
    col = C.Collisions()
    assert col.update([Ev(7)], 1.0, 0.0, 0.0, 5.0) == 1
    assert col.update([Ev(7)], 5.9, 20.0, 0.0, 5.0) == 0  # same id within 5 s (even far away)
    assert col.update([Ev(8)], 6.0, 4.0, 0.0, 5.0) == 0  # other id, but within 5 m of the last counted
    assert col.update([Ev(9, ego_speed=0.05)], 6.0, 30.0, 0.0, 0.05) == 0  # ego slower than 0.1 m/s
    assert col.update([Ev(7)], 6.1, 40.0, 0.0, 5.0) == 1  # same id after 5 s and far away
    assert col.update([Ev(10, "vehicle", "vehicle", "vehicle.lincoln.mkz_2020"), Ev(11)], 7.0, 60.0, 0.0, 5.0) == 1
    assert len(col.lists["collisions_layout"]) == 2
    assert len(col.lists["collisions_vehicle"]) == 1
    assert col.lists["collisions_layout"][0] == \
        "Agent collided against object with type=static.prop.trafficcone and id=7 at (x=0.0, y=0.0, z=0.0)"


def test_collision_speed_rule_uses_speed_when_contact_began():
    # a crash stop sets the ego speed to 0 after the tick; the contact still counts
    col = C.Collisions()
    assert col.update([Ev(3, ego_speed=12.0)], 1.0, 0.0, 0.0, 0.0) == 1


def test_collision_classes_map_to_bench2drive_keys():
    col = C.Collisions()
    col.update([Ev(1, "pedestrian", "worker", "walker.pedestrian.worker")], 0.0, 0.0, 0.0, 3.0)
    assert len(col.lists["collisions_pedestrian"]) == 1


# ---------------------------------------------------------------------------------------- deviation, blocked, timeout
def test_route_deviation_hard_limit():
    dev = C.RouteDeviation(straight_route())
    assert not dev.update(5.0, 29.9, 0, 1.0)
    assert dev.update(5.0, 30.0, 0, 1.0)
    assert dev.message == "Agent deviated from the route at (x=5.0, y=30.0, z=0.0)"


def test_route_deviation_soft_band_accumulates_beyond_30_percent():
    dev = C.RouteDeviation(straight_route())  # 100 m: 30 m allowed in the 15-30 m band
    ended = [dev.update(2.0, 20.0, 0, 1.0) for _ in range(30)]
    assert not any(ended)
    assert dev.update(2.0, 20.0, 0, 0.5)


def test_route_deviation_looks_at_next_six_points_only():
    dev = C.RouteDeviation(straight_route())
    assert not dev.update(55.0, 0.0, 50, 1.0)  # on the route near index 50
    assert dev.update(10.0, 0.0, 50, 1.0)  # 35 m behind the window [50, 55]


def test_agent_blocked_after_more_than_60_s():
    b = C.AgentBlocked()
    assert not b.update(0.0, 0.0, 1.0, 2.0)
    assert not b.update(60.0, 0.05, 1.0, 2.0)
    assert b.update(60.05, 0.0, 1.0, 2.0)
    assert b.message == "Agent got blocked at (x=1.0, y=2.0, z=0.0)"
    b2 = C.AgentBlocked()
    b2.update(0.0, 0.0, 0.0, 0.0)
    b2.update(30.0, 0.5, 0.0, 0.0)  # moving resets the clock
    assert not b2.update(80.0, 0.0, 0.0, 0.0)
    assert not b2.update(140.0, 0.0, 0.0, 0.0)
    assert b2.update(140.1, 0.0, 0.0, 0.0)


def test_route_timeout_budget_grows_with_passed_route():
    t = C.RouteTimeout(straight_route(limit=10.0))
    assert t.budget == 300.0
    assert not t.update(299.0, 0)
    t.update(0.0, 20)  # 20 m at 10 m/s: 20 / (0.1 * 10) = 20 s more
    assert t.budget == pytest.approx(320.0)
    assert not t.update(320.0, 20)
    assert t.update(320.01, 20)
    assert t.message == "Route timeout."


def test_tick_cap():
    cap = C.TickCap(10)
    assert not cap.update(9) and cap.update(10)


# ---------------------------------------------------------------------------------------- evaluator
def test_evaluator_completion_wins_over_a_deviation_on_the_same_tick():
    ev = C.Evaluator(straight_route(), AllInside(), tick_cap=10_000)
    for k, x in enumerate(np.arange(0.5, 99.6, 0.5)):
        assert not ev.step(k, k * 0.05, float(x), 0.0, 0.0, 10.0, [])
    assert ev.step(999, 50.0, 100.2, 0.0, 0.0, 10.0, [])
    assert ev.completion.completed and ev.failure is None


def test_evaluator_failure_order_and_infraction_lists():
    ev = C.Evaluator(straight_route(), AllInside(), tick_cap=1)
    assert ev.step(1, 0.05, 0.0, 40.0, 0.0, 0.0, [])  # deviated and tick cap on one tick
    assert ev.failure == Failure.DEVIATED
    inf = ev.infractions()
    assert tuple(inf) == INFRACTION_KEYS
    assert inf["route_dev"] and not inf["route_timeout"] and not inf["vehicle_blocked"]


def test_evaluator_tick_runtime():
    ev = C.Evaluator(straight_route(), AllInside(), tick_cap=3)
    results = [ev.step(k, k * 0.05, 0.2, 0.0, 0.0, 1.0, []) for k in (1, 2, 3)]
    assert results == [False, False, True] and ev.failure == Failure.TICK_RUNTIME


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(min_value=-0.2, max_value=1.5), min_size=1, max_size=200))
def test_route_completion_is_monotone_and_bounded(steps):
    route = straight_route()
    rc = C.RouteCompletion(route)
    x, last = 0.0, 0.0
    for dx in steps:
        x += dx
        rc.update(x, 0.3)
        assert rc.percentage >= last
        assert 0.0 <= rc.percentage <= 100.0
        assert rc.index <= max(0, math.ceil(x))  # never ahead of the ego
        last = rc.percentage


def test_closed_area_even_odd_with_joined_rings():
    a = [[0, 0], [10, 0], [10, 10], [0, 10]]
    b = [[20, 0], [30, 0], [30, 10], [20, 10]]
    joined = a + [a[0]] + b + [b[0]] + [a[0]]  # rings joined through their first vertices
    area = ClosedArea(joined)
    assert area.contains(5, 5) and area.contains(25, 5)
    assert not area.contains(15, 5) and not area.contains(50, 5)


@settings(max_examples=80, deadline=None)
@given(st.floats(-8, 8), st.floats(-8, 8), st.floats(-3.2, 3.2), st.floats(-3.2, 3.2), st.floats(0.2, 4.0),
       st.floats(0.2, 2.0))
def test_rect_gap_matches_the_vectorised_corner_distances(bx, by, ayaw, byaw, blen, bwid):
    from wzbench.geometry import point_rect_distance, rect_corners, rect_gap

    a = (0.0, 0.0, ayaw, 4.9, 2.1)
    b = (bx, by, byaw, blen, bwid)
    ca, cb = rect_corners(*a), rect_corners(*b)
    ref = min(point_rect_distance(ca[:, 0], ca[:, 1], *b).min(), point_rect_distance(cb[:, 0], cb[:, 1], *a).min())
    assert rect_gap(*a, *b) == pytest.approx(float(ref), abs=1e-9)


def test_closed_area_agrees_with_points_in_polygon_on_a_catalogue_layout():
    import json
    from pathlib import Path

    from wzbench.geometry import points_in_polygon

    root = Path(__file__).resolve().parents[1]
    poly = np.asarray(json.loads((root / "scenarios" / "layouts" / "town03_lane_closure_merge_01.json").read_text())
                      ["work_zone"]["closed_area"])
    area = ClosedArea(poly)
    rng = np.random.default_rng(1)
    lo, hi = poly.min(0) - 5, poly.max(0) + 5
    q = lo + (hi - lo) * rng.random((3000, 2))
    ref = points_in_polygon(q, poly)
    assert ref.any() and not ref.all()
    assert [area.contains(float(x), float(y)) for x, y in q] == ref.tolist()


@pytest.mark.parametrize("layout_id", ["town03_fork_01", "town04_exit_ramp_01"])
def test_the_other_branch_of_a_fork_or_exit_is_not_a_route_lane(layout_id):
    """Lanes tagged only for the other trajectory option are not route lanes; untagged open lanes stay so."""
    from wzbench.scenarios.layout_io import load_layout

    layout = load_layout(ROOT / "scenarios" / "layouts" / f"{layout_id}.json")
    idx = LaneIndex.from_layout(layout)
    own = [c for c in layout.corridor if layout.route.option_id in c.option_ids]
    other = [c for c in layout.corridor if c.option_ids and layout.route.option_id not in c.option_ids]
    assert own and other
    for lanes, expect in ((own, True), (other, False)):
        c = np.asarray(lanes[0].centre, float)
        k = len(c) - 5  # past the split, where the branches are apart
        d = c[k + 1] - c[k]
        assert idx.inside(float(c[k, 0]), float(c[k, 1]), math.atan2(d[1], d[0])) is expect
