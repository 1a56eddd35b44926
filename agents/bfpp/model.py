"""BF++ (BoundaryFormer++) in plain PyTorch: ConvNeXt trunk, metric ground-plane positional encoding,
17 typed queries with 38 forward anchors, two-stage image-space curve refinement, gated LiDAR branch.

Frames: vehicle frame x forward, y right, z up; curves are lateral offsets y at fixed forward anchors.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

N_ANCHORS = 38
ANCHOR_MIN, ANCHOR_MAX = 1.5, 100.0
RANGE_SCALE = ANCHOR_MAX
TYPES = ("trajectory", "lane", "workzone")


def anchor_distances(n: int = N_ANCHORS) -> torch.Tensor:
    """Forward anchors over 1.5-100 m, denser near the vehicle (quadratic spacing)."""
    t = torch.linspace(0.0, 1.0, n)
    return ANCHOR_MIN + (ANCHOR_MAX - ANCHOR_MIN) * (0.35 * t + 0.65 * t**2)


# query layout (docs/bfpp.md): type, prior lateral offset, residual scale
QUERIES: list[tuple[str, float, float]] = (
    [("trajectory", 0.0, 9.0)]
    + [("lane", o, 2.5) for o in (-6.0, -2.0, 2.0, 6.0)]
    + [("lane", o, 9.0) for o in (-9.0, -4.5, 0.0, 4.5, 9.0, 0.0)]
    + [("workzone", o, 9.0) for o in (-1.0, 1.0, -3.0, 3.0, -5.0, 5.0)]
)
N_TRAJ_OPTIONS = 2


@dataclass
class BFPPConfig:
    name: str = "tiny"
    dims: tuple[int, ...] = (32, 64, 128, 256)
    depths: tuple[int, ...] = (2, 2, 4, 2)
    d_model: int = 128
    decoder_layers: int = 3
    heads: int = 4
    ffn: int = 512
    dropout: float = 0.1
    refine_hidden: int = 128
    refine_channels: int = 32  # stride-4/8/16 maps are projected to this width before curve sampling
    refine_stages: int = 2
    lidar_widths: tuple[int, ...] = (16, 32, 64, 128)
    image_width: int = 192
    image_height: int = 108
    fov_deg: float = 90.0
    cam_height: float = 1.7
    cam_pitch_deg: float = -15.0
    cam_x: float = 1.6
    use_lidar: bool = False
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "BFPPConfig":
        d = dict(d)
        for k in ("dims", "depths", "lidar_widths"):
            if k in d:
                d[k] = tuple(d[k])
        return cls(**d)


CONFIGS = {
    "tiny": BFPPConfig(),
    "full": BFPPConfig(name="full", dims=(96, 192, 384, 768), depths=(3, 3, 9, 3), d_model=256, heads=8,
                       ffn=1024, refine_hidden=846, refine_channels=96, lidar_widths=(48, 96, 192, 256), image_width=768,
                       image_height=432),
}


def make_config(name: str, use_lidar: bool = False, **overrides) -> BFPPConfig:
    if name not in CONFIGS:
        raise ValueError(f"unknown BF++ config {name!r} (allowed: {', '.join(CONFIGS)})")
    cfg = BFPPConfig.from_dict({**CONFIGS[name].to_dict(), "use_lidar": use_lidar, **overrides})
    return cfg


# ------------------------------------------------------------------------------------------ ConvNeXt
class LayerNorm2d(nn.Module):
    """LayerNorm over channels of an NCHW tensor."""

    def __init__(self, c: int, eps: float = 1e-6):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(c))
        self.bias = nn.Parameter(torch.zeros(c))
        self.eps = eps

    def forward(self, x):
        x = x.permute(0, 2, 3, 1)
        x = F.layer_norm(x, (x.shape[-1],), self.weight, self.bias, self.eps)
        return x.permute(0, 3, 1, 2)


class ConvNeXtBlock(nn.Module):
    def __init__(self, c: int, layer_scale: float = 1e-6):
        super().__init__()
        self.dw = nn.Conv2d(c, c, 7, padding=3, groups=c)
        self.norm = nn.LayerNorm(c, eps=1e-6)
        self.pw1 = nn.Linear(c, 4 * c)
        self.pw2 = nn.Linear(4 * c, c)
        self.gamma = nn.Parameter(layer_scale * torch.ones(c))

    def forward(self, x):
        y = self.dw(x).permute(0, 2, 3, 1)
        y = self.pw2(F.gelu(self.pw1(self.norm(y))))
        return x + (self.gamma * y).permute(0, 3, 1, 2)


class ConvNeXt(nn.Module):
    """ConvNeXt trunk returning the stride-4/8/16/32 maps (Tiny: dims 96/192/384/768, depths 3/3/9/3)."""

    def __init__(self, dims, depths):
        super().__init__()
        self.downsample = nn.ModuleList([nn.Sequential(nn.Conv2d(3, dims[0], 4, stride=4), LayerNorm2d(dims[0]))])
        for i in range(3):
            self.downsample.append(nn.Sequential(LayerNorm2d(dims[i]), nn.Conv2d(dims[i], dims[i + 1], 2, stride=2)))
        self.stages = nn.ModuleList([nn.Sequential(*[ConvNeXtBlock(dims[i]) for _ in range(depths[i])])
                                     for i in range(4)])

    def forward(self, x):
        feats = []
        for down, stage in zip(self.downsample, self.stages):
            x = stage(down(x))
            feats.append(x)
        return feats


# -------------------------------------------------------------------------------------- LiDAR branch
class LidarEncoder(nn.Module):
    """Four stride-2 3x3 conv-GroupNorm-GELU blocks and a 3x3 head (1.24M parameters at full size)."""

    def __init__(self, widths, d_model: int):
        super().__init__()
        layers, c = [], 3
        for w in widths:
            layers += [nn.Conv2d(c, w, 3, stride=2, padding=1), nn.GroupNorm(8 if w % 8 == 0 else 1, w), nn.GELU()]
            c = w
        self.body = nn.Sequential(*layers)
        self.head = nn.Conv2d(c, d_model, 3, padding=1)

    def forward(self, r):
        return self.head(self.body(r))


# ------------------------------------------------------------------------------------ camera geometry
def intrinsics(width: int, height: int, fov_deg: float) -> tuple[float, float, float, float]:
    f = width / (2 * math.tan(math.radians(fov_deg) / 2))
    return f, f, width / 2, height / 2


def ground_coordinates(cfg: BFPPConfig, h: int, w: int) -> torch.Tensor:
    """(h*w, 4) metric positional inputs for token centres: forward/100, lateral/20, valid, row fraction.

    Rays that do not meet the ground ahead (above the horizon) get valid = 0 and a far clamp.
    """
    fx, fy, cx, cy = intrinsics(cfg.image_width, cfg.image_height, cfg.fov_deg)
    sx, sy = cfg.image_width / w, cfg.image_height / h
    v, u = torch.meshgrid((torch.arange(h) + 0.5) * sy, (torch.arange(w) + 0.5) * sx, indexing="ij")
    # camera frame: x right, y down, z forward; pitch -15 deg looks down
    xc, yc = (u - cx) / fx, (v - cy) / fy
    p = math.radians(-cfg.cam_pitch_deg)
    # ray in the vehicle frame: forward cos p - yc sin p, lateral xc, downward sin p + yc cos p
    fwd = math.cos(p) - yc * math.sin(p)
    down = math.sin(p) + yc * math.cos(p)
    valid = down > 1e-3
    t = torch.where(valid, cfg.cam_height / down.clamp(min=1e-3), torch.full_like(down, 1e3))
    x = (t * fwd + cfg.cam_x).clamp(0.0, 150.0)
    y = (t * xc).clamp(-40.0, 40.0)
    return torch.stack([x / 100.0, y / 20.0, valid.float(), v / cfg.image_height], dim=-1).reshape(-1, 4)


def project_to_image(cfg: BFPPConfig, x: torch.Tensor, y: torch.Tensor, z: float) -> torch.Tensor:
    """Vehicle-frame points (forward x, right y, height z above ground) -> normalised [-1, 1] image coords."""
    fx, fy, cx, cy = intrinsics(cfg.image_width, cfg.image_height, cfg.fov_deg)
    p = math.radians(-cfg.cam_pitch_deg)
    dx = x - cfg.cam_x
    dz = cfg.cam_height - z  # how far below the camera
    zc = dx * math.cos(p) + dz * math.sin(p)
    yc = -dx * math.sin(p) + dz * math.cos(p)
    zc = zc.clamp(min=0.5)
    u = fx * y / zc + cx
    v = fy * yc / zc + cy
    return torch.stack([u / cfg.image_width * 2 - 1, v / cfg.image_height * 2 - 1], dim=-1)


# --------------------------------------------------------------------------------------------- heads
class CurveHead(nn.Module):
    """Per query: 38 lateral residuals, 38 visibility logits, objectness, forward range (start, end)."""

    def __init__(self, d: int, n_curves: int = 1):
        super().__init__()
        self.n = n_curves
        self.mlp = nn.Sequential(nn.Linear(d, d), nn.GELU(), nn.Linear(d, n_curves * (2 * N_ANCHORS + 3)))

    def forward(self, q):
        out = self.mlp(q).reshape(*q.shape[:-1], self.n, 2 * N_ANCHORS + 3)
        return out[..., :N_ANCHORS], out[..., N_ANCHORS:2 * N_ANCHORS], out[..., 2 * N_ANCHORS], out[..., -2:]


class Refiner(nn.Module):
    """Samples stride-4/8/16 features along the projected curve at heights 0, 0.5, 1.0 m and regresses
    lateral and visibility corrections per anchor."""

    HEIGHTS = (0.0, 0.5, 1.0)

    def __init__(self, cfg: BFPPConfig):
        super().__init__()
        self.cfg = cfg
        c_in = 3 * cfg.refine_channels * len(self.HEIGHTS) + cfg.d_model
        self.mlp = nn.Sequential(nn.Linear(c_in, cfg.refine_hidden), nn.GELU(), nn.Linear(cfg.refine_hidden, 2))

    def forward(self, feats, y, qctx, anchors):
        # y: (B, Q, 38) lateral offsets; qctx: (B, Q, d)
        b, q, n = y.shape
        x = anchors.view(1, 1, n).expand(b, q, n)
        samples = []
        for z in self.HEIGHTS:
            grid = project_to_image(self.cfg, x, y, z).view(b, q * n, 1, 2)
            for f in feats[:3]:
                s = F.grid_sample(f, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
                samples.append(s.view(b, f.shape[1], q, n).permute(0, 2, 3, 1))
        # the first layer on [samples, query context] split in two: the context half once per query, broadcast
        # over its anchors (the same function as the concatenated layer, without Q x 38 copies of the context)
        first, act, last = self.mlp
        c_s = first.in_features - qctx.shape[-1]
        h = F.linear(torch.cat(samples, dim=-1), first.weight[:, :c_s], first.bias)
        h = h + F.linear(qctx, first.weight[:, c_s:]).unsqueeze(2)
        delta = last(act(h))
        return delta[..., 0], delta[..., 1]


# --------------------------------------------------------------------------------------------- BF++
class BFPP(nn.Module):
    def __init__(self, cfg: BFPPConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.trunk = ConvNeXt(cfg.dims, cfg.depths)
        self.proj16 = nn.Sequential(nn.Conv2d(cfg.dims[2], d, 1), nn.GroupNorm(32 if d % 32 == 0 else 8, d))
        self.proj32 = nn.Sequential(nn.Conv2d(cfg.dims[3], d, 1), nn.GroupNorm(32 if d % 32 == 0 else 8, d))
        self.pos = nn.Sequential(nn.Linear(4, d), nn.GELU(), nn.Linear(d, d))
        types = [t for t, _, _ in QUERIES]
        self.register_buffer("q_prior", torch.tensor([o for _, o, _ in QUERIES]), persistent=False)
        self.register_buffer("q_scale", torch.tensor([s for _, _, s in QUERIES]), persistent=False)
        self.register_buffer("q_type", torch.tensor([TYPES.index(t) for t in types]), persistent=False)
        self.register_buffer("anchors", anchor_distances(), persistent=False)
        self.query_embed = nn.Embedding(len(QUERIES), d)
        self.type_embed = nn.Embedding(len(TYPES), d)
        self.prior_embed = nn.Linear(1, d)
        layer = nn.TransformerDecoderLayer(d, cfg.heads, cfg.ffn, cfg.dropout, activation="gelu", batch_first=True,
                                           norm_first=True)
        self.decoder = nn.TransformerDecoder(layer, cfg.decoder_layers)
        self.boundary_head = CurveHead(d, 1)
        self.traj_head = CurveHead(d, N_TRAJ_OPTIONS)
        self.refine_proj = nn.ModuleList([nn.Conv2d(cfg.dims[i], cfg.refine_channels, 1) for i in range(3)])
        self.refiners = nn.ModuleList([Refiner(cfg) for _ in range(cfg.refine_stages)])
        # curves that exist: both trajectory options, option 0 of every boundary query
        real = [0, 1] + [N_TRAJ_OPTIONS * q for q in range(1, len(QUERIES))]
        self.register_buffer("real_curves", torch.tensor(real), persistent=False)
        if cfg.use_lidar:
            self.lidar = LidarEncoder(cfg.lidar_widths, d)
            self.gate = nn.Parameter(torch.zeros(d))
        self._pos_cache: dict[tuple[int, int], torch.Tensor] = {}

    def _pos_inputs(self, h: int, w: int, device) -> torch.Tensor:
        key = (h, w)
        if key not in self._pos_cache:
            self._pos_cache[key] = ground_coordinates(self.cfg, h, w)
        return self._pos_cache[key].to(device)

    def forward(self, image: torch.Tensor, lidar: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """image (B, 3, H, W) normalised; lidar raster (B, 3, H, W) in [0, 1] (camera+LiDAR only).

        Returns per-query tensors: `y` (B, Q, C, 38) lateral offsets (C = 2 options for the trajectory query,
        1 otherwise, padded), `vis` logits, `obj` logits (B, Q, C), `range` (B, Q, C, 2) in metres, and the
        same before refinement under `y0`.
        """
        feats = self.trunk(image)
        f16 = self.proj16(feats[2])
        f32 = F.interpolate(self.proj32(feats[3]), size=f16.shape[-2:], mode="bilinear", align_corners=False)
        f = f16 + f32
        if self.cfg.use_lidar and lidar is not None:
            e = self.lidar(lidar)
            e = F.interpolate(e, size=f.shape[-2:], mode="bilinear", align_corners=False)
            f = f + self.gate.view(1, -1, 1, 1) * e
        b, d, h, w = f.shape
        mem = f.flatten(2).transpose(1, 2) + self.pos(self._pos_inputs(h, w, f.device)).unsqueeze(0)
        q = (self.query_embed.weight + self.type_embed(self.q_type) + self.prior_embed(self.q_prior[:, None] / 10.0))
        q = self.decoder(q.unsqueeze(0).expand(b, -1, -1), mem)
        # boundary queries: 1 curve each; trajectory query: 2 options
        ty, tv, to, tr = self.traj_head(q[:, :1])  # (B, 1, 2, 38)...
        by, bv, bo, br = self.boundary_head(q[:, 1:])  # (B, 16, 1, 38)
        prior, scale = self.q_prior.view(1, -1, 1, 1), self.q_scale.view(1, -1, 1, 1)
        traj_y = prior[:, :1] + scale[:, :1] * ty
        bound_y = prior[:, 1:] + scale[:, 1:] * by
        y0 = torch.cat([traj_y, F.pad(bound_y, (0, 0, 0, 1))], dim=1)  # (B, 17, 2, 38)
        vis = torch.cat([tv, F.pad(bv, (0, 0, 0, 1))], dim=1)
        obj = torch.cat([to, F.pad(bo, (0, 1), value=-20.0)], dim=1)
        rng = torch.cat([tr, F.pad(br, (0, 0, 0, 1))], dim=1)
        rng = torch.sigmoid(rng) * RANGE_SCALE
        # refinement on the real curves only, with features sampled from projected stride-4/8/16 maps
        pf = [proj(f_) for proj, f_ in zip(self.refine_proj, feats[:3])]
        idx = self.real_curves
        y_all = y0.reshape(b, -1, N_ANCHORS)
        v_all = vis.reshape(b, -1, N_ANCHORS)
        y_cur, v_cur = y_all[:, idx], v_all[:, idx]
        ctx = q.repeat_interleave(N_TRAJ_OPTIONS, dim=1)[:, idx]
        stages = []
        for ref in self.refiners:
            dy, dv = ref(pf, y_cur, ctx, self.anchors)
            y_cur = y_cur + dy
            v_cur = v_cur + dv
            stages.append(y_all.index_copy(1, idx, y_cur).reshape(b, -1, N_TRAJ_OPTIONS, N_ANCHORS))
        v_flat = v_all.index_copy(1, idx, v_cur)
        return {"y": stages[-1] if stages else y0, "y0": y0, "y_stages": stages,
                "vis": v_flat.reshape(b, -1, N_TRAJ_OPTIONS, N_ANCHORS), "obj": obj, "range": rng}


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def lidar_parameter_count(model: BFPP) -> int:
    if not model.cfg.use_lidar:
        return 0
    return parameter_count(model.lidar) + model.gate.numel()
