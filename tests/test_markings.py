"""Lane lines are not painted across the pavement of an overlapping lane (scenarios.markings): the rule, and
the camera's ground geometry and the lane annotations that use it."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from wzbench import geometry as G
from wzbench.scenarios.layout_io import load_layout
from wzbench.scenarios.markings import OVERLAP_MARGIN, PaintRule, runs
from wzbench.sensors import semantic as S
from wzbench.sensors.scene import ground_geometry
from wzbench.wave.annotate import lane_chains

LAYOUTS = Path(__file__).resolve().parents[1] / "scenarios" / "layouts"


def _layout(layout_id):
    return load_layout(LAYOUTS / f"{layout_id}.json")


def _lane(layout, lane_id):
    i = [ln.lane_id for ln in layout.road.lanes].index(lane_id)
    return i, layout.road.lanes[i]


def depth_inside(layout, pts: np.ndarray) -> np.ndarray:
    """How far each point lies inside the pavement of the lane it is deepest in (< 0: on no lane's inside)."""
    best = np.full(len(pts), -np.inf)
    for ln in layout.road.lanes:
        if ln.kind == "shoulder":
            continue
        dense = G.resample(ln.centre, 0.25)
        dist, k = cKDTree(dense).query(pts)
        depth = np.where((k > 0) & (k < len(dense) - 1), ln.width / 2 - dist, -np.inf)
        best = np.maximum(best, depth)
    return best


def test_one_lane_fork_inner_lines_start_where_the_branches_separate():
    layout = _layout("town01_fork_01")
    rule = PaintRule(layout)
    (il, left), (ir, right) = _lane(layout, "L0"), _lane(layout, "R0")
    cl, cr = G.resample(left.centre, 1.0), G.resample(right.centre, 1.0)
    assert rule.painted(il, cl, -1).all() and rule.painted(ir, cr, 1).all()  # outer edges carry on
    inner_l, inner_r = rule.painted(il, cl, 1), rule.painted(ir, cr, -1)
    for inner, c, other in ((inner_l, cl, cr), (inner_r, cr, cl)):
        gaps = runs(~inner, 1)
        assert len(gaps) == 1 and gaps[0][1] - gaps[0][0] >= 10  # one unpainted stretch, over the overlap
        first = gaps[0][1]  # the gore line's first painted point: the branches are a lane width apart there
        sep = cKDTree(other).query(c[first])[0]
        assert left.width - OVERLAP_MARGIN - 0.6 <= sep <= left.width + 0.6
        assert inner[first:].all()


def test_exit_ramp_opening_has_no_line_across_it():
    layout = _layout("town04_exit_ramp_01")
    rule = PaintRule(layout)
    ir, ramp = _lane(layout, "ramp")
    cr = G.resample(ramp.centre, 1.0)
    assert rule.painted(ir, cr, 1).all()  # the ramp's right edge continues the road's edge line
    assert len(runs(~rule.painted(ir, cr, -1), 1)) == 1  # its left (gore) line starts after the overlap
    gaps = []
    for i, ln in enumerate(layout.road.lanes):
        if ln.kind == "travel":
            for side in (-1, 1):
                gaps += [(ln.lane_id, side, b - a) for a, b in runs(~rule.painted(i, G.resample(ln.centre, 1.0),
                                                                                   side), 1)]
    assert len(gaps) == 1 and gaps[0][1] == 1 and gaps[0][2] >= 10  # the right lane's edge, at the opening


@pytest.mark.parametrize("layout_id", ["town01_fork_01", "town04_exit_ramp_01", "town04_lane_closure_merge_02"])
def test_no_painted_line_lies_inside_a_lane(layout_id):
    layout = _layout(layout_id)
    tri = ground_geometry(layout)
    marks = tri[tri[:, 10] == S.MARKING][:, 0:2].astype(np.float64)
    assert len(marks) > 100
    assert depth_inside(layout, marks).max() < 0.3  # lines sit on lane edges (0.075 m half width)
    chains = np.vstack([c.points for c in lane_chains(layout)])
    assert depth_inside(layout, chains).max() < 0.3
    if "fork" in layout_id or "exit" in layout_id:  # the lanes' raw edges do cross a lane: the rule matters
        edges = []
        for ln in layout.road.lanes:
            if ln.kind == "shoulder":
                continue
            c = G.resample(ln.centre, 1.0)
            hd = G.headings(c)
            nrm = np.column_stack([-np.sin(hd), np.cos(hd)])
            edges += [c - ln.width / 2 * nrm, c + ln.width / 2 * nrm]
        assert depth_inside(layout, np.vstack(edges)).max() > 1.0


def test_lanes_that_only_share_edges_are_painted_in_full():
    checked = 0
    for path in sorted(LAYOUTS.glob("*.json")):
        if "fork" in path.stem or "exit" in path.stem:
            continue
        layout = load_layout(path)
        rule = PaintRule(layout)
        for i, ln in enumerate(layout.road.lanes):
            c = G.resample(ln.centre, 1.0)
            for side in (-1, 1):
                assert rule.painted(i, c, side).all(), (path.stem, ln.lane_id, side)
                checked += 1
    assert checked > 300
