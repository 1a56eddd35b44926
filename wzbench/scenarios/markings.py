"""Where a lane's lines are painted: not across the pavement of a lane it overlaps.

A layout lists each lane with its two line types. Where two lanes overlap (the branches of a one-lane fork
both start on the approach lane's centre; an exit ramp starts on the right lane's centre), the line on the
side facing the other lane would cross that lane's pavement until the two separate. Real roads paint no line
there: the outer edge lines carry on along the branch that keeps them, and the channelizing (gore) lines start
where the two lanes stop overlapping (MUTCD 3B.05, 3B.09). The camera renderer, the annotations, the atlas and
the top-down view all use this one rule, so what is seen is what is labelled.

`PaintRule(layout).painted(lane_index, centre, side)` is False for a centre point of lane `lane_index` whose
`side` line (-1 left, +1 right) faces another non-shoulder lane that overlaps it there: the nearest centre
point of that lane (away from its ends) is nearer than the mean of the two widths less `OVERLAP_MARGIN`, and
lies on that side. Lanes that merely share a boundary (centres one width apart) never overlap.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from wzbench import geometry as G
from wzbench.scenarios import model as M

OVERLAP_MARGIN = 0.25  # m: centres nearer than (w_i + w_j) / 2 - this are lanes overlapping, not neighbours
SIDE_EPS = 0.01  # m: the other lane's centre must be this far to the side (exactly on top: no side yet)
_SPACING = 0.5  # m between the centre points the distance is measured to


class PaintRule:
    """The painted parts of the lines of one layout's lanes (built once per layout)."""

    def __init__(self, layout: M.Layout, margin: float = OVERLAP_MARGIN):
        self.margin = float(margin)
        self._widths = [ln.width for ln in layout.road.lanes]
        self._lanes: list[tuple[int, cKDTree, np.ndarray]] = []
        for i, ln in enumerate(layout.road.lanes):
            if ln.kind == "shoulder" or len(ln.centre) < 2:
                continue
            dense = G.resample(ln.centre, _SPACING)
            if len(dense) >= 3:
                self._lanes.append((i, cKDTree(dense), dense))

    def painted(self, lane_index: int, centre: np.ndarray, side: int) -> np.ndarray:
        """(N,) bool: whether the `side` (-1 left, +1 right) line is painted at each of the lane's centre
        points (N, 2) (any sampling of the lane's centre polyline, in its direction of travel)."""
        c = np.asarray(centre, float).reshape(-1, 2)
        keep = np.ones(len(c), bool)
        if len(c) < 2 or self._widths[lane_index] <= 0 or not self._lanes:
            return keep
        hd = G.headings(c)
        right = np.column_stack([-np.sin(hd), np.cos(hd)])
        for j, tree, dense in self._lanes:
            if j == lane_index:
                continue
            dist, k = tree.query(c)
            reach = 0.5 * (self._widths[lane_index] + self._widths[j]) - self.margin
            lateral = np.einsum("ij,ij->i", dense[k] - c, right)
            overlap = (dist < reach) & (k > 0) & (k < len(dense) - 1)
            keep &= ~(overlap & (side * lateral > SIDE_EPS))
        return keep


def runs(mask: np.ndarray, min_points: int = 2) -> list[tuple[int, int]]:
    """[start, end) index ranges of the True runs of `mask` with at least `min_points` points."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]]).astype(np.int8)
    d = np.diff(m)
    return [(int(a), int(b)) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)) if b - a >= min_points]
