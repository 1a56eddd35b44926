"""Bird's-eye grid from a perception LiDAR sweep (TF++ style point histograms).

Vehicle frame x forward, y right, z up; the sweep is in the LiDAR frame (mount (1.6, 0, 1.7) level by default),
so a point's height above the road is z + mount z. Grid: x in [X_MIN, X_MAX), y in [-Y_HALF, Y_HALF) at
CELL m; row 0 is the far edge (x = X_MAX), column 0 the left edge (y = -Y_HALF), like a top-down picture.
Channels (each count clipped at HIST_MAX and divided by it):
  0  ground returns         h <  GROUND_H
  1  above-ground returns   GROUND_H <= h < TOP_H
  2  mean intensity of the ground returns of a cell (retroreflective markings stand out)
"""
from __future__ import annotations

import numpy as np

X_MIN, X_MAX = -8.0, 56.0
Y_HALF = 32.0
CELL = 0.5
GROUND_H = 0.2
TOP_H = 3.0
HIST_MAX = 5.0
LIDAR_MOUNT = (1.6, 0.0, 1.7)
BEV_H = int(round((X_MAX - X_MIN) / CELL))  # 128 rows
BEV_W = int(round(2 * Y_HALF / CELL))  # 128 columns


def lidar_to_vehicle(points, mount=LIDAR_MOUNT) -> np.ndarray:
    """(N, >=3) LiDAR-frame points of a level LiDAR -> (N, 3) vehicle frame, z = height above the road."""
    p = np.asarray(points, dtype=np.float32)
    out = p[:, :3].copy()
    out[:, 0] += mount[0]
    out[:, 1] += mount[1]
    out[:, 2] += mount[2]
    return out


def cell_of(x, y) -> tuple[np.ndarray, np.ndarray]:
    """Vehicle-frame (x, y) -> (row, column) indices (may fall outside the grid)."""
    row = np.floor((X_MAX - np.asarray(x)) / CELL).astype(np.int64)
    col = np.floor((np.asarray(y) + Y_HALF) / CELL).astype(np.int64)
    return row, col


def bev_grid(points, mount=LIDAR_MOUNT) -> np.ndarray:
    """(N, 4) LiDAR sweep -> float32 (3, BEV_H, BEV_W) grid (see the module docstring)."""
    p = np.asarray(points, dtype=np.float32)
    if p.ndim != 2:
        p = p.reshape(-1, 4)
    grid = np.zeros((3, BEV_H, BEV_W), dtype=np.float32)
    if len(p) == 0:
        return grid
    v = lidar_to_vehicle(p, mount)
    row, col = cell_of(v[:, 0], v[:, 1])
    ok = (row >= 0) & (row < BEV_H) & (col >= 0) & (col < BEV_W) & (v[:, 2] < TOP_H)
    row, col, h = row[ok], col[ok], v[ok, 2]
    inten = p[ok, 3] if p.shape[1] > 3 else np.zeros(len(h), np.float32)
    flat = row * BEV_W + col
    ground = h < GROUND_H
    n = BEV_H * BEV_W
    g = np.bincount(flat[ground], minlength=n).astype(np.float32)
    a = np.bincount(flat[~ground], minlength=n).astype(np.float32)
    gi = np.bincount(flat[ground], weights=inten[ground], minlength=n).astype(np.float32)
    grid[0] = (np.minimum(g, HIST_MAX) / HIST_MAX).reshape(BEV_H, BEV_W)
    grid[1] = (np.minimum(a, HIST_MAX) / HIST_MAX).reshape(BEV_H, BEV_W)
    grid[2] = np.clip(gi / np.maximum(g, 1.0), 0.0, 1.0).reshape(BEV_H, BEV_W)
    return grid
