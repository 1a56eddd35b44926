"""Rule-based stack: LiDAR clustering on a synthetic sweep, chain grouping vs the convex-hull failure mode,
corridor centreline, lane-line tracking, mode switch."""
from __future__ import annotations

import numpy as np
import pytest

from agents.rules import (MARGIN, RoadFrame, RulesAgent, classify, cluster, corridor_centreline, detect,
                          group_chain, group_hull, lane_centre)
from agents.tfpp.bev import lidar_to_vehicle

MOUNT_Z = 1.7


def _box(x, y, lx, ly, h, n=40, rng=None):
    """Returns on the surface of an axis-aligned box in the LiDAR frame (vehicle x - 1.6, z - 1.7)."""
    rng = rng or np.random.default_rng(0)
    p = np.column_stack([x + rng.uniform(-lx / 2, lx / 2, n), y + rng.uniform(-ly / 2, ly / 2, n),
                         rng.uniform(0.25, h, n), np.full(n, 0.9)])
    p[:, 0] -= 1.6
    p[:, 2] -= MOUNT_Z
    return p


def _ground(rng, markings=()):
    g = np.column_stack([rng.uniform(0, 40, 4000), rng.uniform(-10, 10, 4000), np.zeros(4000), np.full(4000, 0.06)])
    lines = [np.column_stack([rng.uniform(2, 35, 300), y + rng.uniform(-0.07, 0.07, 300), np.zeros(300),
                              np.full(300, 0.35)]) for y in markings]
    p = np.vstack([g, *lines]) if lines else g
    p[:, 0] -= 1.6
    p[:, 2] -= MOUNT_Z
    return p


def corridor_sweep(seed=0):
    """Cones on both sides of a 4.4 m corridor (y = -2.2 and +2.2, every 5 m from 8 to 43 m), a parked car."""
    rng = np.random.default_rng(seed)
    cones = [_box(x, y, 0.35, 0.35, 0.7, rng=rng) for x in np.arange(8.0, 45.0, 5.0) for y in (-2.2, 2.2)]
    car = _box(30.0, -7.0, 4.6, 1.9, 1.5, n=400, rng=rng)
    return np.vstack([_ground(rng)] + cones + [car]).astype(np.float32)


def _straight_frame():
    return RoadFrame(np.column_stack([np.arange(-10.0, 70.0, 1.0), np.zeros(80)]))


def test_clustering_finds_each_cone_and_the_car_without_semantic_tags():
    sweep = corridor_sweep()
    clusters = cluster(lidar_to_vehicle(sweep))
    elements, vehicles = classify(clusters)
    assert len(vehicles) == 1 and abs(vehicles[0][:, 0].mean() - 30.0) < 0.5
    assert len(elements) == 16
    xs = sorted(round(float(e.pts[0, 0])) for e in elements)
    assert xs == sorted([int(x) for x in np.arange(8, 45, 5)] * 2)
    assert all(e.height < 1.0 for e in elements)
    assert detect(sweep)[0][0].pts.shape == (1, 2)


def test_a_barrier_run_is_one_line_element_with_points_every_metre():
    rng = np.random.default_rng(1)
    run = _box(25.0, 3.0, 20.0, 0.6, 0.8, n=800, rng=rng)
    elements, vehicles = detect(np.vstack([_ground(rng), run]).astype(np.float32))
    assert not vehicles and len(elements) == 1
    pts = elements[0].pts
    assert len(pts) >= 18 and np.allclose(pts[:, 1], 3.0, atol=0.3)


def test_chain_grouping_keeps_the_two_sides_apart_and_the_corridor_open():
    frame = _straight_frame()
    elements, _ = detect(corridor_sweep())
    el_sd = [frame.to_sd(e.pts) for e in elements]
    groups = group_chain(el_sd)
    assert len(groups) == 2
    sides = sorted(float(np.mean(g[:, 1])) for g in groups)
    assert sides == pytest.approx([-2.2, 2.2], abs=0.2)
    c = corridor_centreline(groups, d_start=0.3)
    assert np.all(np.abs(c[:, 1]) < 0.5)


def test_convex_hull_grouping_merges_both_sides_and_blocks_the_corridor():
    """The failure mode of modular stacks that hull all detected devices into one obstacle."""
    frame = _straight_frame()
    elements, _ = detect(corridor_sweep())
    el_sd = [frame.to_sd(e.pts) for e in elements]
    groups = group_hull(el_sd)
    assert len(groups) == 1
    c = corridor_centreline(groups, solid=True, d_start=0.3)
    inside = (c[:, 0] > 9.0) & (c[:, 0] < 42.0)
    # the planned path leaves the corridor: beyond a cone row plus the margin, i.e. through the devices' side
    assert np.all(np.abs(c[inside, 1]) > 2.2 + MARGIN - 0.3)


def test_single_taper_pushes_the_centreline_into_the_open_lane():
    # a closure taper from the right shoulder (d = +3) across the ego lane to d = -0.5 over 8-40 m
    xs = np.arange(8.0, 41.0, 4.0)
    ds = np.interp(xs, [8.0, 40.0], [3.0, -0.5])
    groups = group_chain([np.array([[x, d]]) for x, d in zip(xs, ds)])
    assert len(groups) == 1
    c = corridor_centreline(groups, d_start=0.0)
    sel = (c[:, 0] >= 12.0) & (c[:, 0] <= 40.0)
    wall = np.interp(c[sel, 0], [8.0, 40.0], [3.0, -0.5])
    assert np.all(c[sel, 1] <= np.minimum(0.0, wall - 0.3 - MARGIN) + 0.35)  # left of the taper, with the margin
    assert c[-1, 0] > 40 and c[c[:, 0] > 38.0, 1].min() < -2.0


def test_lane_lines_are_tracked_from_bright_ground_returns():
    rng = np.random.default_rng(2)
    sweep = _ground(rng, markings=(-1.9, 1.6)).astype(np.float32)
    pv = np.column_stack([lidar_to_vehicle(sweep), sweep[:, 3]])
    c = lane_centre(pv, _straight_frame())
    assert c is not None and np.allclose(c[:, 1], -0.15, atol=0.15)
    assert lane_centre(np.column_stack([lidar_to_vehicle(_ground(rng)), np.full(4000, 0.06)]), _straight_frame()) is None


def test_agent_switches_modes():
    agent = RulesAgent()
    ref = np.column_stack([np.arange(-10.0, 70.0, 1.0), np.zeros(80)])
    _, mode = agent.plan_centreline(corridor_sweep(), ref)
    assert mode == "workzone"
    rng = np.random.default_rng(3)
    _, mode = agent.plan_centreline(_ground(rng, markings=(-1.75, 1.75)).astype(np.float32), ref)
    assert mode == "lane"
    centre, mode = agent.plan_centreline(_ground(rng).astype(np.float32), ref)
    assert mode == "map" and centre is ref
    with pytest.raises(ValueError):
        RulesAgent().setup(type("P", (), {"xy": ref[:3]})(), {"grouping": "nope"})
