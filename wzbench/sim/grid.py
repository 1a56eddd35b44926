"""Uniform spatial hash of object centres: the broad phase of the tick.

A query returns every object whose centre lies in the cells overlapping a box; callers widen the box by the
largest object radius and then apply their exact test, so a query can only drop objects the exact test would
reject. ``AllPairs`` is the straightforward twin (every object is a candidate) used to prove that culling
never changes a trajectory.
"""
from __future__ import annotations

import math

import numpy as np


class Grid:
    def __init__(self, xy: np.ndarray, cell: float = 8.0):
        self.cell = float(cell)
        self.cells: dict[tuple[int, int], list[int]] = {}
        self.key: list[tuple[int, int]] = []
        for i, (x, y) in enumerate(np.asarray(xy, dtype=float).reshape(-1, 2)):
            k = self._key(x, y)
            self.key.append(k)
            self.cells.setdefault(k, []).append(i)
        self.n = len(self.key)

    def _key(self, x: float, y: float) -> tuple[int, int]:
        return (math.floor(x / self.cell), math.floor(y / self.cell))

    def move(self, i: int, x: float, y: float) -> None:
        k = self._key(x, y)
        old = self.key[i]
        if k != old:
            self.cells[old].remove(i)
            self.cells.setdefault(k, []).append(i)
            self.key[i] = k

    def query(self, xmin: float, ymin: float, xmax: float, ymax: float) -> np.ndarray:
        """Sorted indices of objects whose centre cell overlaps the box."""
        c = self.cell
        i0, i1 = math.floor(xmin / c), math.floor(xmax / c)
        j0, j1 = math.floor(ymin / c), math.floor(ymax / c)
        out: list[int] = []
        cells = self.cells
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                lst = cells.get((i, j))
                if lst:
                    out.extend(lst)
        if not out:
            return np.zeros(0, dtype=np.intp)
        out.sort()
        return np.array(out, dtype=np.intp)


class AllPairs:
    """Same interface as Grid; every object is always a candidate."""

    def __init__(self, xy: np.ndarray, cell: float = 8.0):
        self.n = len(np.asarray(xy).reshape(-1, 2))
        self._all = np.arange(self.n, dtype=np.intp)

    def move(self, i: int, x: float, y: float) -> None:
        pass

    def query(self, xmin: float, ymin: float, xmax: float, ymax: float) -> np.ndarray:
        return self._all
