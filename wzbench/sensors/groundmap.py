"""Top-down semantic map of the z = 0 ground layers (road, marking, shoulder, off-road), for the LiDAR's
analytic ground returns: a beam's ground hit is computed exactly (ray / plane), its tag is looked up here.

The ground is cut into TILE-metre cells; a cell that holds any shoulder, lane or marking triangle is rendered
once, on first use, by GL (orthographic, top-down, the same layer order and depth offsets as the camera's
ground) into a RES-metre uint8 raster; cells with only off-road ground are never rendered. One map per
GPUScene, shared by every LiDAR on it; the ground is static, so a rendered cell is kept for the World's life.
"""
from __future__ import annotations

import math

import numpy as np

from wzbench.sensors import semantic

TILE = 25.0  # m per cell side
RES = 0.04  # m per map pixel (markings are 0.12-0.15 m wide)


class GroundTagMap:
    """`lookup(x, y)`: the ground's semantic id (uint8) at world points (x, y: float arrays of one shape)."""

    def __init__(self, gpu_scene, tile: float = TILE, res: float = RES):
        from wzbench.sensors.camera import programs

        self.gpu = gpu_scene
        self.ctx = gpu_scene.ctx
        self.tile = float(tile)
        self.px = int(round(self.tile / res))
        self.res = self.tile / self.px
        self.prog = programs(self.ctx)["ground_tag"]  # compiled once per context (a map is built per route)
        size = (self.px, self.px)
        self.rb = self.ctx.renderbuffer(size, 1, dtype="f1")
        self.zbuf = self.ctx.depth_renderbuffer(size)
        self.fbo = self.ctx.framebuffer([self.rb], self.zbuf)
        # cells that any non-off-road ground triangle reaches: -1 = to render, k = pool slot (slot 0: off-road)
        chunks = gpu_scene.scene.ground_chunks[1:]
        xy = np.concatenate([c.xy for c in chunks]) if chunks else np.zeros((0, 2))
        rad = np.concatenate([c.radius for c in chunks]) if chunks else np.zeros(0)
        if len(xy):
            lo = np.floor((xy - rad[:, None]).min(axis=0) / self.tile).astype(int) - 2
            hi = np.floor((xy + rad[:, None]).max(axis=0) / self.tile).astype(int) + 2
        else:
            lo = hi = np.zeros(2, int)
        self.origin = lo
        self.grid = np.zeros(tuple(hi - lo + 1), dtype=np.int64)
        c0 = np.floor((xy - rad[:, None] - 0.5) / self.tile).astype(int) - lo
        c1 = np.floor((xy + rad[:, None] + 0.5) / self.tile).astype(int) - lo
        for (i0, j0), (i1, j1) in zip(c0, c1):  # each cell bounding a chunk's circle (a conservative square)
            self.grid[i0:i1 + 1, j0:j1 + 1] = -1
        self.pool = np.full((8, self.px, self.px), semantic.OFFROAD, dtype=np.uint8)
        self.used = 1
        self.inv_res = 1.0 / self.res

    @classmethod
    def of(cls, gpu_scene) -> "GroundTagMap":
        """The map of a GPUScene (built on first use)."""
        m = getattr(gpu_scene, "_ground_tag_map", None)
        if m is None:
            m = gpu_scene._ground_tag_map = cls(gpu_scene)
        return m

    def _render(self, i: int, j: int) -> int:
        """Rasterise grid cell (i, j) into a new pool slot; return the slot."""
        x0, y0 = (np.array([i, j]) + self.origin) * self.tile
        cx, cy, h = x0 + self.tile / 2, y0 + self.tile / 2, self.tile / 2
        vp = np.array([[1 / h, 0, 0, -cx / h], [0, 1 / h, 0, -cy / h], [0, 0, 1, 0], [0, 0, 0, 1]])
        self.prog["u_vp"].write(vp.T.astype("f4").tobytes())
        ctx = self.ctx
        self.fbo.use()
        ctx.viewport = (0, 0, self.px, self.px)
        self.fbo.clear(semantic.OFFROAD / 255.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.disable(ctx.CULL_FACE | ctx.BLEND)
        reach = self.tile * math.sqrt(0.5) + 0.5
        self.gpu.draw_ground(self.prog, lambda xy, rad: np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) < rad + reach)
        img = np.frombuffer(self.fbo.read(components=1, dtype="f1"), np.uint8).reshape(self.px, self.px)
        if self.used == len(self.pool):
            grown = np.zeros((2 * len(self.pool), self.px, self.px), dtype=np.uint8)
            grown[:self.used] = self.pool[:self.used]
            self.pool = grown
        self.pool[self.used] = img  # row r = y0 + (r + 0.5) res, column c = x0 + (c + 0.5) res
        self.used += 1
        return self.used - 1

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        ix = np.floor(np.asarray(x, dtype=np.float64) * self.inv_res).astype(np.int64)
        iy = np.floor(np.asarray(y, dtype=np.float64) * self.inv_res).astype(np.int64)
        ci, cj = ix // self.px, iy // self.px
        col, row = ix - ci * self.px, iy - cj * self.px
        # points beyond the grid land in its border cells, which are off-road
        nx, ny = self.grid.shape
        cell = np.clip(ci - self.origin[0], 0, nx - 1) * ny + np.clip(cj - self.origin[1], 0, ny - 1)
        flat = self.grid.reshape(-1)
        slot = np.take(flat, cell)
        if slot.size and slot.min() < 0:
            for c in np.unique(cell[slot < 0]):
                flat[c] = self._render(int(c) // ny, int(c) % ny)
            slot = np.take(flat, cell)
        return np.take(self.pool.reshape(-1), (slot * self.px + row) * self.px + col)

    def release(self) -> None:
        for r in (self.fbo, self.rb, self.zbuf):
            r.release()
        self.pool = None
