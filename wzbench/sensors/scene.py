"""The scene of one World: static ground / road / marking geometry built once from the layout, and instanced
meshes for devices, props and traffic whose per-instance transforms are rewritten each frame.

Ground layers (off-road, shoulders, lanes, markings) all lie in the z = 0 plane; they are drawn first, top layer
first, each with its own depth offset so that a lower layer fails the depth test where an upper one was drawn (no
z-fighting, each pixel shaded once). Each layer's triangles are grouped in CHUNK-sized cells, so a view draws only
the cells it can see. Objects are then drawn with the depth test on.
"""
from __future__ import annotations

import math

import numpy as np

from wzbench import geometry as G
from wzbench.scenarios import model as M
from wzbench.scenarios.markings import PaintRule, runs
from wzbench.sensors import meshes as MS
from wzbench.sensors import semantic

INSTANCE_FLOATS = 10  # x, y, yaw, knocked, sx, sy, sz, tint, height, width
ASPHALT_COL = (0.23, 0.23, 0.24)
SHOULDER_COL = (0.33, 0.32, 0.31)
OFFROAD_COL = {"town01": (0.28, 0.36, 0.18), "town02": (0.30, 0.35, 0.2), "town03": (0.42, 0.41, 0.39),
               "town04": (0.32, 0.38, 0.2), "town05": (0.36, 0.38, 0.3), "town10": (0.45, 0.44, 0.42)}
LINE_WHITE = (0.9, 0.9, 0.88)
LINE_YELLOW = (0.92, 0.68, 0.1)
# a removal scar (v4 lane shifts, wzbench.scenarios.remarking): pavement, not paint (asphalt's material: no
# retroreflection in either weather model, the road's LiDAR reflectivity, semantic road), a little lighter than
# the asphalt, as ground-off lines show ("ghost markings"): a modelling choice, docs/scenarios.md
SCAR_COL = (0.30, 0.30, 0.30)
DASH, GAP = 3.0, 9.0  # m (10 ft line, 30 ft gap)
LINE_W = 0.15
SIMPLIFY_TOL = 0.02  # m
LANE_OVERLAP = 0.05  # m
CHUNK = 25.0  # m: ground triangles are grouped into cells this size, so views draw only the cells they see
OFFROAD_CELL = 100.0  # m: off-road squares near the road (see _offroad)
OFFROAD_NEAR = 300.0  # m beyond the road's bounding box covered by them


def _flat_tris(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, colour, mat, sem) -> np.ndarray:
    """Quads (a, b, c, d) of (N, 2) ground points at z = 0 -> (6N, 11) vertices with an up normal."""
    q = np.stack([a, b, c, a, c, d], axis=1).reshape(-1, 2)
    out = np.zeros((len(q), 11), dtype=np.float32)
    out[:, 0:2] = q
    out[:, 5] = 1.0
    out[:, 6:9] = colour
    out[:, 9] = mat
    out[:, 10] = sem
    return out


def _frame(pts: np.ndarray):
    """Unit right normals (bisectors at inner vertices) and arc length of a polyline."""
    d = np.diff(pts, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    t = np.concatenate([d[:1], d[:-1] + d[1:], d[-1:]])
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    return np.column_stack([-t[:, 1], t[:, 0]]), G.cumulative_length(pts)


def _split_long(pts: np.ndarray, max_len: float) -> np.ndarray:
    """Insert evenly spaced points on polyline segments longer than `max_len`."""
    out = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(1, int(math.ceil(float(np.hypot(*(b - a))) / max_len)))
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.concatenate(out)


def _strip(pts, nrm, d0: float, d1: float, colour, mat, sem) -> np.ndarray:
    left, right = pts + d0 * nrm, pts + d1 * nrm
    return _flat_tris(left[:-1], left[1:], right[1:], right[:-1], colour, mat, sem)


def _dashed(pts, nrm, s, d0, d1, colour, mat, sem) -> np.ndarray:
    out = []
    period = DASH + GAP
    starts = np.arange(0.0, s[-1], period)
    k = np.array([0.0, 1.0])
    for s0 in starts:
        ss = s0 + k * min(DASH, s[-1] - s0)
        if ss[-1] - ss[0] < 0.2:
            continue
        p = np.column_stack([np.interp(ss, s, pts[:, 0]), np.interp(ss, s, pts[:, 1])])
        nn = np.column_stack([np.interp(ss, s, nrm[:, 0]), np.interp(ss, s, nrm[:, 1])])
        nn /= np.linalg.norm(nn, axis=1, keepdims=True)
        out.append(_strip(p, nn, d0, d1, colour, mat, sem))
    return np.concatenate(out) if out else np.zeros((0, 11), np.float32)


def _line(pts, nrm, s, offset: float, kind: str, scar: bool = False) -> np.ndarray:
    """A line of `kind` centred `offset` m right of the polyline; `scar`: the faint scar its removal left (the
    line's pattern in SCAR_COL, the asphalt's material and semantic)."""
    mk, sem = (MS.ASPHALT, semantic.ROAD) if scar else (MS.MARKING, semantic.MARKING)
    white, yellow = (SCAR_COL, SCAR_COL) if scar else (LINE_WHITE, LINE_YELLOW)
    h = LINE_W / 2
    if kind == "solid_white":
        return _strip(pts, nrm, offset - h, offset + h, white, mk, sem)
    if kind == "dashed_white":
        return _dashed(pts, nrm, s, offset - h, offset + h, white, mk, sem)
    if kind == "solid_yellow":
        return _strip(pts, nrm, offset - h, offset + h, yellow, mk, sem)
    if kind == "double_yellow":
        return np.concatenate([_strip(pts, nrm, offset - 0.22, offset - 0.1, yellow, mk, sem),
                               _strip(pts, nrm, offset + 0.1, offset + 0.22, yellow, mk, sem)])
    return np.zeros((0, 11), np.float32)


def _offroad(lo: np.ndarray, hi: np.ndarray, margin: float, colour) -> np.ndarray:
    """Off-road ground from the road's bounding box (lo, hi) out to `margin`: OFFROAD_CELL squares up to
    OFFROAD_NEAR beyond the box, where a camera can stand or look down, and four large quads around them.
    One huge quad instead loses the depth test to the lanes near the camera (its interpolated depth is off by
    more than the layer offset when it is clipped at the near plane)."""
    a = np.floor((lo - OFFROAD_NEAR) / OFFROAD_CELL) * OFFROAD_CELL
    b = np.ceil((hi + OFFROAD_NEAR) / OFFROAD_CELL) * OFFROAD_CELL
    xs = np.arange(a[0], b[0] + 1e-6, OFFROAD_CELL)
    ys = np.arange(a[1], b[1] + 1e-6, OFFROAD_CELL)
    gx, gy = np.meshgrid(xs[:-1], ys[:-1], indexing="ij")
    x0, y0 = gx.ravel(), gy.ravel()
    x1, y1 = x0 + OFFROAD_CELL, y0 + OFFROAD_CELL
    L, H = lo - margin, hi + margin  # the frame: below, above, left and right of the cells
    fx0 = np.array([L[0], L[0], L[0], b[0]])
    fx1 = np.array([H[0], H[0], a[0], H[0]])
    fy0 = np.array([L[1], b[1], a[1], a[1]])
    fy1 = np.array([a[1], H[1], b[1], b[1]])
    x0, x1 = np.concatenate([x0, fx0]), np.concatenate([x1, fx1])
    y0, y1 = np.concatenate([y0, fy0]), np.concatenate([y1, fy1])
    return _flat_tris(np.column_stack([x0, y0]), np.column_stack([x1, y0]), np.column_stack([x1, y1]),
                      np.column_stack([x0, y1]), colour, MS.GRASS, semantic.OFFROAD)


def ground_geometry(layout: M.Layout, margin: float = 3000.0) -> np.ndarray:
    """(V, 11) triangles of the z = 0 layers in drawing order: off-road, shoulders, lanes, scars, markings."""
    return np.concatenate(ground_parts(layout, margin)).astype(np.float32)


def ground_parts(layout: M.Layout, margin: float = 3000.0) -> list[np.ndarray]:
    """The z = 0 layers (off-road, shoulders, lanes, removal scars, markings), each (V_k, 11) float32; the scars
    (v4 re-marked lane shifts) are empty for every other layout."""
    allpts = np.concatenate([G.as_points(ln.centre) for ln in layout.road.lanes])
    ground = _offroad(allpts.min(axis=0), allpts.max(axis=0), margin,
                      OFFROAD_COL.get(layout.town, OFFROAD_COL["town01"]))
    shoulders, lanes, lines, scars = [], [], [], []
    paint = PaintRule(layout)
    for index, ln in enumerate(layout.road.lanes):
        dense = G.resample(ln.centre, 1.0)
        if len(dense) < 2:
            continue
        pts = G.simplify(dense, SIMPLIFY_TOL)  # straight runs -> one quad; curves keep ~2 cm chords
        pts = _split_long(pts, CHUNK)  # ... but no quad longer than a chunk (collinear points: same surface)
        nrm, s = _frame(pts)
        hw = ln.width / 2
        ov = LANE_OVERLAP  # neighbours overlap a little: no seams from independently simplified edges
        if ln.kind == "shoulder":
            shoulders.append(_strip(pts, nrm, -hw - ov, hw + ov, SHOULDER_COL, MS.ASPHALT, semantic.SHOULDER))
        else:
            lanes.append(_strip(pts, nrm, -hw - ov, hw + ov, ASPHALT_COL, MS.ASPHALT, semantic.ROAD))
        # centred on the lane edge, so the lines of two lanes sharing a boundary coincide
        for side, kind in ((-1, ln.left_line), (1, ln.right_line)):
            off = side * hw
            keep = paint.painted(index, dense, side)
            if keep.all():
                lines.append(_line(pts, nrm, s, off, kind))
                continue
            for a, b in runs(keep):  # not painted across another lane's pavement (scenarios.markings)
                part = _split_long(G.simplify(dense[a:b], SIMPLIFY_TOL), CHUNK)
                lines.append(_line(part, *_frame(part), off, kind))
            if paint.remarked:  # a v4 re-marked layout: where a removed line left its scar
                for a, b in runs(paint.scarred(index, dense, side)):
                    part = _split_long(G.simplify(dense[a:b], SIMPLIFY_TOL), CHUNK)
                    scars.append(_line(part, *_frame(part), off, kind, scar=True))
    for kind, pts in paint.temporary:  # temporary lines (scenarios.remarking): painted like the map's lines
        part = _split_long(G.simplify(G.resample(pts, 1.0), SIMPLIFY_TOL), CHUNK)
        lines.append(_line(part, *_frame(part), 0.0, kind))
    empty = np.zeros((0, 11), np.float32)
    return [ground, *(np.concatenate(x).astype(np.float32) if x else empty for x in (shoulders, lanes, scars, lines))]


class GroundChunks:
    """Triangles of one ground layer grouped by cell: `first` / `count` vertex ranges, cell centre `xy` and the
    `radius` that bounds every vertex of the cell's triangles."""

    def __init__(self, first: np.ndarray, count: np.ndarray, xy: np.ndarray, radius: np.ndarray):
        self.first, self.count, self.xy, self.radius = first, count, xy, radius


def _chunked(layer: np.ndarray, start: int) -> tuple[np.ndarray, GroundChunks]:
    """Sort a layer's triangles by the cell of their centroid; return them and the cells' ranges."""
    tri = layer.reshape(-1, 3, layer.shape[1])
    if not len(tri):
        empty = np.zeros(0, np.int64)
        return layer, GroundChunks(empty, empty, np.zeros((0, 2)), np.zeros(0))
    cen = tri[:, :, 0:2].mean(axis=1)
    cell = np.floor(cen / CHUNK).astype(np.int64)
    key = (cell[:, 0] - cell[:, 0].min()) * (cell[:, 1].max() - cell[:, 1].min() + 1) + cell[:, 1] - cell[:, 1].min()
    order = np.argsort(key, kind="stable")
    tri, key = tri[order], key[order]
    bounds = np.flatnonzero(np.diff(key)) + 1
    firsts = np.concatenate([[0], bounds])
    counts = np.diff(np.concatenate([firsts, [len(tri)]]))
    xy = np.zeros((len(firsts), 2))
    rad = np.zeros(len(firsts))
    for k, (f, c) in enumerate(zip(firsts, counts)):
        v = tri[f:f + c, :, 0:2].reshape(-1, 2).astype(np.float64)
        lo, hi = v.min(axis=0), v.max(axis=0)
        xy[k] = (lo + hi) / 2
        rad[k] = float(np.hypot(*(v - xy[k]).T).max())
    chunks = GroundChunks((start + 3 * firsts).astype(np.int64), (3 * counts).astype(np.int64), xy, rad)
    return tri.reshape(-1, layer.shape[1]), chunks


def ground_layers(layout: M.Layout) -> tuple[np.ndarray, list[tuple[int, int]], list[GroundChunks]]:
    """Ground triangles, the (first vertex, count) of the off-road, shoulder, lane, scar and marking layers, and
    each layer's cells (triangles sorted by cell inside their layer)."""
    spans, chunks, parts, start = [], [], [], 0
    for layer in ground_parts(layout):
        n = len(layer)
        tris, ch = _chunked(layer.astype(np.float32), start)
        parts.append(tris)
        spans.append((start, n))
        chunks.append(ch)
        start += n
    return np.concatenate(parts), spans, chunks


class Group:
    """One instanced mesh kind and the rows of the world table (devices or props) it draws."""

    def __init__(self, name: str, mesh: np.ndarray, nominal, rows: np.ndarray | None = None):
        self.name = name
        self.mesh = mesh
        self.nominal = np.asarray(nominal, dtype=np.float32)  # length, width, height
        self.rows = rows  # indices into world.devices / world.props (None: traffic)
        self.data = np.zeros((0, INSTANCE_FLOATS), dtype=np.float32)
        self.radius = float(0.5 * math.hypot(nominal[0], nominal[1]))


class Scene:
    """Built once per World from its layout; :meth:`update` takes the world's current object states."""

    def __init__(self, layout: M.Layout):
        self.layout = layout
        self.ground, self.ground_spans, self.ground_chunks = ground_layers(layout)
        self.groups: list[Group] = []
        dev_types = np.array([d.type for d in layout.devices], dtype=object)
        self._dev_groups: list[Group] = []
        for t in M.DEVICE_TYPES:
            rows = np.flatnonzero(dev_types == t)
            if len(rows):
                g = Group("device:" + t, MS.DEVICE_MESHES[t](), MS.nominal_size(t), rows)
                # nominal (layout) sizes, not the live height that drops when knocked over
                g.size = np.array([[layout.devices[i].length, layout.devices[i].width, layout.devices[i].height]
                                   for i in rows], dtype=np.float32)
                g.tint = np.array([layout.devices[i].device_id % 2 for i in rows], dtype=np.float32)
                self._dev_groups.append(g)
        prop_kinds = np.array([p.kind for p in layout.props], dtype=object)
        self._prop_groups: list[Group] = []
        for kind in M.PROP_KINDS:
            rows = np.flatnonzero(prop_kinds == kind)
            if len(rows):
                g = Group("prop:" + kind, MS.PROP_MESHES[kind](), MS.nominal_size(kind), rows)
                g.size = np.array([[layout.props[i].length, layout.props[i].width, layout.props[i].height]
                                   for i in rows], dtype=np.float32)
                g.tint = np.array([(layout.props[i].prop_id * 7) % 6 for i in rows], dtype=np.float32)
                if kind in M.CONTROL_PROPS:
                    g.tint[:] = 0.0  # STOP / red until a world says otherwise
                self._prop_groups.append(g)
        # v4: the flaggers' paddles and the temporary signals' lenses show their control's state (the tint)
        where = {p.prop_id: i for i, p in enumerate(layout.props)}
        self._control_props = []  # (group, position in it, control index, direction)
        for ci, c in enumerate(layout.controls):
            for direction, pid in zip((1, -1), c.prop_ids):
                for g in self._prop_groups:
                    hit = np.flatnonzero(g.rows == where.get(pid, -1))
                    if len(hit) and g.name[5:] in M.CONTROL_PROPS:
                        self._control_props.append((g, int(hit[0]), ci, direction))
        self.traffic_group = Group("traffic", MS.car(), MS.nominal_size("car"))
        # v4: a work vehicle pulling out of the work space is traffic drawn as the work vehicle it is
        self.work_traffic_group = (Group("traffic:work_vehicle", MS.work_vehicle(), MS.nominal_size("work_vehicle"))
                                   if any(t.kind == "work_vehicle" for t in layout.traffic) else None)
        self.traffic_state = np.zeros((0, 6))  # x, y, yaw, speed, length, width per traffic vehicle (update)
        self.max_traffic = max(1, len(layout.traffic))
        self.groups = self._dev_groups + self._prop_groups + [self.traffic_group] + (
            [self.work_traffic_group] if self.work_traffic_group else [])
        self.version = 0

    @staticmethod
    def _fill(g: Group, xy, yaw, knocked) -> None:
        n = len(g.rows)
        d = np.empty((n, INSTANCE_FLOATS), dtype=np.float32)
        d[:, 0:2] = xy[g.rows]
        d[:, 2] = yaw[g.rows]
        d[:, 3] = knocked[g.rows] if knocked is not None else 0.0
        d[:, 4:7] = g.size / g.nominal
        d[:, 7] = g.tint
        d[:, 8] = g.size[:, 2]
        d[:, 9] = g.size[:, 1]
        g.data = d

    def update(self, devices=None, props=None, traffic=None) -> None:
        """Take current poses: DeviceArrays-like `devices` / `props` (xy, yaw, knocked) and a traffic list."""
        if devices is not None:
            for g in self._dev_groups:
                self._fill(g, devices.xy, devices.yaw, devices.knocked)
        if props is not None:
            for g in self._prop_groups:
                self._fill(g, props.xy, props.yaw, None)
        tr = list(traffic or [])
        work = self.work_traffic_group
        is_work = [work is not None and getattr(v, "kind", "") == "work_vehicle" for v in tr]
        for g, mine in ((self.traffic_group, False), (work, True)):
            if g is None:
                continue
            vs = [v for v, w in zip(tr, is_work) if w == mine]
            d = np.zeros((len(vs), INSTANCE_FLOATS), dtype=np.float32)
            for k, v in enumerate(vs):
                d[k] = (v.x, v.y, v.yaw, 0.0, v.length / g.nominal[0], v.width / g.nominal[1], 1.0,
                        (v.vehicle_id * 5) % 6, g.nominal[2], v.width)
            g.data = d
        # the physical camera's spray, traffic lamps and glare read the traffic's speeds (weather_effects)
        self.traffic_state = np.array([(v.x, v.y, v.yaw, float(getattr(v, "speed", 0.0)), v.length, v.width)
                                       for v in tr], dtype=np.float64).reshape(-1, 6)
        self.version += 1

    def update_from_world(self, world) -> None:
        self.update(world.devices, world.props, world.traffic)
        if self._control_props:
            self.show_controls([{d: mc.state(d) for d in (1, -1)} for mc in world.controls])

    STATE_TINT = {"stop": 0.0, "yellow": 1.0, "go": 2.0}

    def show_controls(self, states: list[dict]) -> None:
        """Each control's paddles and lenses to its states ({direction: "stop" | "yellow" | "go"})."""
        for g, pos, ci, direction in self._control_props:
            if len(g.data) > pos:
                g.data[pos, 7] = self.STATE_TINT[states[ci][direction]]

    def triangle_count(self) -> int:
        return (len(self.ground) + sum(len(g.mesh) * len(g.data) for g in self.groups)) // 3


# --------------------------------------------------------------------------------------------- GPU side
LAYER_OFFSETS = (256.0, 0.0, -32.0, -48.0, -64.0)  # off-road, shoulders, lanes, scars, markings (depth units)
IDENTITY = np.array([[0, 0, 0, 0, 1, 1, 1, 0, 1, 1]], dtype=np.float32)


def indexed_mesh(mesh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A triangle list (3 rows per triangle) as its distinct vertex rows and uint32 indices in the original
    order: the same triangles (bit for bit), each shared vertex shaded once."""
    verts, first, inverse = np.unique(mesh, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # vertices in order of first use (keeps the buffer close to the list's order)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return np.ascontiguousarray(verts[order]), rank[inverse.ravel()].astype(np.uint32)


class GPUScene:
    """The scene's buffers in one GL context; per-view instance buffers so views can cull independently."""

    VERT = (("in_pos", 3), ("in_nrm", 3), ("in_col", 3), ("in_mat", 1), ("in_sem", 1))
    INST = (("i_pose", 4), ("i_scale", 4), ("i_dims", 2))
    INST_VIEWS = INST + (("i_view", 1),)  # multi-view draws (shaders.multiview): the viewport index per instance
    GROUND = (("in_pos", 3), ("in_col", 3), ("in_mat", 1), ("in_sem", 1))

    @staticmethod
    def _fmt(prog, attrs, suffix=""):
        """Buffer format naming only the attributes the program kept (the compiler drops unused ones)."""
        parts, names = [], []
        for name, n in attrs:
            if name in prog:
                parts.append(f"{n}f")
                names.append(name)
            else:
                parts.append(f"{4 * n}x")
        return (" ".join(parts) + suffix, *names)

    def __init__(self, ctx, scene: Scene):
        self.ctx = ctx
        self.scene = scene
        g = scene.ground
        self.ground_vbo = ctx.buffer(np.ascontiguousarray(np.concatenate([g[:, 0:3], g[:, 6:11]], axis=1)).tobytes())
        self.ground_n = len(scene.ground)
        self.ident = ctx.buffer(IDENTITY.tobytes())
        self.mesh_vbo, self.mesh_ibo = {}, {}
        for g in scene.groups:  # each mesh's distinct vertices once, drawn through an index buffer
            verts, index = indexed_mesh(g.mesh)
            self.mesh_vbo[g.name] = ctx.buffer(verts.tobytes())
            self.mesh_ibo[g.name] = ctx.buffer(index.tobytes())
        self.inst: dict[tuple, object] = {}  # (group, view) -> buffer
        self.cap: dict[tuple, int] = {}
        self.vaos: dict[tuple, object] = {}

    def _vao(self, prog, key, vbo, inst, inst_attrs=None, ibo=None):
        k = (id(prog), key)
        vao = self.vaos.get(k)
        if vao is None:
            vao = self.ctx.vertex_array(prog, [(vbo, *self._fmt(prog, self.VERT)),
                                               (inst, *self._fmt(prog, inst_attrs or self.INST, "/i"))],
                                        index_buffer=ibo, index_element_size=4)
            self.vaos[k] = vao
        return vao

    def draw_ground(self, prog, cull=None) -> None:
        """The z = 0 layers, top layer first, each pulled towards the viewer by a depth offset so that later
        (lower) layers fail the depth test where an upper one was drawn: every pixel is shaded once.
        `cull(xy (N, 2), radius (N,)) -> bool mask` keeps the ground cells the view can see (one indirect
        multi-draw per layer)."""
        k = (id(prog), "ground")
        vao = self.vaos.get(k)
        if vao is None:
            vao = self.vaos[k] = self.ctx.vertex_array(prog, [(self.ground_vbo, *self._fmt(prog, self.GROUND))])
        ctx = self.ctx
        ctx.enable(ctx.DEPTH_TEST)
        ctx.depth_func = "<"
        # constant offsets (a slope factor would lift the far road over objects); the huge off-road quad is pushed
        # away, the others pulled forward, with margins above the depth interpolation error of long triangles
        for level in reversed(range(len(self.scene.ground_spans))):
            first, n = self.scene.ground_spans[level]
            if not n:
                continue
            ctx.polygon_offset = (0.0, LAYER_OFFSETS[level])
            if cull is None:
                vao.render(vertices=n, first=first)
                continue
            ch = self.scene.ground_chunks[level]
            vis = np.flatnonzero(cull(ch.xy, ch.radius))
            if not len(vis):
                continue
            # DrawArraysIndirectCommand (count, instances, first, base instance); moderngl strides commands by 20
            # bytes, the DrawElements size, so each row carries one padding word
            cmd = np.zeros((len(vis), 5), dtype=np.uint32)
            cmd[:, 0], cmd[:, 1], cmd[:, 2] = ch.count[vis], 1, ch.first[vis]
            vao.render_indirect(self._indirect(cmd), count=len(vis))
        ctx.polygon_offset = (0.0, 0.0)

    def release(self) -> None:
        """Free every GL object this scene made (buffers, vertex arrays, the LiDAR ground map)."""
        for vao in self.vaos.values():
            vao.release()
        bufs = [self.ground_vbo, self.ident, *self.mesh_vbo.values(), *self.mesh_ibo.values(), *self.inst.values()]
        if getattr(self, "_cmd_buf", None) is not None:
            bufs.append(self._cmd_buf)
        for b in bufs:
            b.release()
        self.vaos, self.inst, self.cap, self.mesh_vbo, self.mesh_ibo, self._cmd_buf = {}, {}, {}, {}, {}, None
        m = getattr(self, "_ground_tag_map", None)
        if m is not None:
            m.release()
            self._ground_tag_map = None

    def _indirect(self, cmd: np.ndarray):
        data = cmd.tobytes()
        buf = getattr(self, "_cmd_buf", None)
        if buf is None or buf.size < len(data):
            if buf is not None:
                buf.release()
            buf = self._cmd_buf = self.ctx.buffer(reserve=max(len(data), 4096), dynamic=True)
        buf.write(data)
        return buf

    def _instances(self, g: Group, view, data: np.ndarray):
        key = (g.name, view)
        n = len(data)
        buf = self.inst.get(key)
        if buf is None or self.cap[key] < n:
            cap = max(n, 16, 2 * self.cap.get(key, 0))
            if buf is not None:
                buf.release()
                for k in [k for k in self.vaos if k[1] == key]:
                    self.vaos.pop(k).release()
            buf = self.ctx.buffer(reserve=cap * data.shape[1] * 4, dynamic=True)
            self.inst[key], self.cap[key] = buf, cap
        if n:
            buf.write(np.ascontiguousarray(data).tobytes())
        return buf

    def _draw_groups(self, prog, key, select, inst_attrs=None) -> int:
        """One instanced draw per group of the instance rows `select(data, cull_radius)` returns."""
        drawn = 0
        for g in self.scene.groups:
            data = g.data
            if not len(data):
                continue
            data = select(data, g.radius * float(max(data[:, 4:7].max(), 1.0)))
            if not len(data):
                continue
            buf = self._instances(g, key, data)
            self._vao(prog, (g.name, key), self.mesh_vbo[g.name], buf, inst_attrs,
                      self.mesh_ibo[g.name]).render(instances=len(data))
            drawn += len(data)
        return drawn

    def draw_objects(self, prog, view, cull=None) -> int:
        """Draw every group's instances; `cull(xy (N, 2), radius) -> bool mask` keeps the visible ones."""
        if cull is None:
            return self._draw_groups(prog, view, lambda data, radius: data)
        return self._draw_groups(prog, view, lambda data, radius: data[cull(data[:, 0:2], radius)])

    def draw_objects_views(self, prog, key, cull_views) -> int:
        """Every group's instances for several views in one draw per group (multi-view program): the visible
        instances of each view, view-major, each tagged with its viewport index; `cull_views(xy (N, 2),
        radius) -> (views (V,), instances (V,))` index pairs of what each view sees."""
        def tagged(data, radius):
            vi, oi = cull_views(data[:, 0:2], radius)
            inst = np.empty((len(oi), INSTANCE_FLOATS + 1), dtype=np.float32)
            inst[:, :INSTANCE_FLOATS] = data[oi]
            inst[:, INSTANCE_FLOATS] = vi
            return inst

        return self._draw_groups(prog, key, tagged, self.INST_VIEWS)
