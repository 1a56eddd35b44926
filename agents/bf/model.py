"""BoundaryFormer (BF), the paper's first model (Sec. 4, Supplementary S1), in plain PyTorch.

RGB image -> Swin backbone -> stride-16 and stride-32 tokens, each linearly projected to d and concatenated
(with a level embedding and a 2-D sine positional encoding) -> two-layer token encoder (MLP + LayerNorm) ->
S learnable slots read the tokens through multi-head cross-attention, are refined by Transformer decoder
layers (slot self-attention, cross-attention, FFN) and pass through per-slot adapters (a bottleneck MLP with
its own weights for every slot) -> shared heads per slot: type logits, cubic coefficients, forward range,
objectness.

Variants:
- ``integrated`` (BF-IntegratedPlanner): slot types are lane / workzone / trajectory; trajectory options are
  the slots classified as trajectories.
- ``distinct`` (BF-DistinctPlanner): slot types are lane / workzone only; a dedicated trajectory decoder fuses
  the mean-pooled tokens with the objectness-weighted mean of the slot features in an MLP and emits K
  trajectory hypotheses (coefficients, range) with mode probabilities pi_k (softmax).

Curve parameterisation: y = a x^3 + b x^2 + c x + d (vehicle frame, metres, x forward, y right, the
annotation schema). Heads predict the coefficients of y / Y_SCALE as a cubic in t = x / X_SCALE
(``normalise_coefficients`` / ``denormalise_coefficients``) and the range as sigmoid * X_SCALE.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from agents.bf.swin import SwinBackbone

X_SCALE = 100.0
Y_SCALE = 10.0
VARIANTS = ("integrated", "distinct")
SLOT_TYPES = {"integrated": ("lane", "workzone", "trajectory"), "distinct": ("lane", "workzone")}
SCHEMA_TYPES = {"lane": "lane_boundary", "workzone": "workzone_boundary", "trajectory": "driving_center_line"}


@dataclass
class BFConfig:
    name: str = "tiny"
    variant: str = "distinct"
    embed_dim: int = 32
    depths: tuple[int, ...] = (2, 2, 2, 2)
    heads: tuple[int, ...] = (1, 2, 4, 8)
    window: int = 7
    d_model: int = 128
    attn_heads: int = 4
    slot_layers: int = 2
    ffn: int = 512
    dropout: float = 0.1
    n_slots: int = 24
    adapter_dim: int = 32
    n_traj: int = 3  # K hypotheses of the distinct decoder
    image_width: int = 192
    image_height: int = 108
    fov_deg: float = 90.0  # only for the agent's camera spec; BF itself has no camera model
    use_lidar: bool = False  # BF is camera-only (kept for the BF++ agent plumbing)
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "BFConfig":
        d = dict(d)
        for k in ("depths", "heads"):
            if k in d:
                d[k] = tuple(d[k])
        return cls(**d)

    @property
    def types(self) -> tuple[str, ...]:
        return SLOT_TYPES[self.variant]


CONFIGS = {
    "tiny": BFConfig(),
    # the paper's model: Swin-T (27.5M) at the BF++ input size, d = 256, 8 heads
    "full": BFConfig(name="full", embed_dim=96, depths=(2, 2, 6, 2), heads=(3, 6, 12, 24), d_model=256,
                     attn_heads=8, ffn=1024, adapter_dim=64, image_width=768, image_height=432),
}


def make_config(name: str, variant: str = "distinct", **overrides) -> BFConfig:
    if name not in CONFIGS:
        raise ValueError(f"unknown BF config {name!r} (allowed: {', '.join(CONFIGS)})")
    if variant not in VARIANTS:
        raise ValueError(f"unknown BF variant {variant!r} (allowed: {', '.join(VARIANTS)})")
    d = {**CONFIGS[name].to_dict(), "variant": variant, **overrides}
    if "n_slots" not in overrides:
        d["n_slots"] = 24 if variant == "integrated" else 20
    return BFConfig.from_dict(d)


# --------------------------------------------------------------------------- coefficient normalisation
_COEF_SCALE = torch.tensor([X_SCALE**3, X_SCALE**2, X_SCALE, 1.0]) / Y_SCALE


def normalise_coefficients(c: torch.Tensor) -> torch.Tensor:
    """Schema [a, b, c, d] (y in m over x in m) -> the heads' cubic of y / Y_SCALE in t = x / X_SCALE."""
    return c * _COEF_SCALE.to(c)


def denormalise_coefficients(cn: torch.Tensor) -> torch.Tensor:
    return cn / _COEF_SCALE.to(cn)


def eval_normalised(cn: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """y (m) of normalised coefficients (..., 4) at forward positions x (..., S) in metres."""
    t = x / X_SCALE
    a, b, c, d = cn[..., 0:1], cn[..., 1:2], cn[..., 2:3], cn[..., 3:4]
    return (((a * t + b) * t + c) * t + d) * Y_SCALE


# ------------------------------------------------------------------------------------------- parts
def sine_positions(h: int, w: int, d: int) -> torch.Tensor:
    """(h*w, d) 2-D sine/cosine encoding of normalised token centres (half the channels per axis)."""
    ys, xs = torch.meshgrid((torch.arange(h) + 0.5) / h, (torch.arange(w) + 0.5) / w, indexing="ij")
    n = d // 4
    freq = 2 * math.pi * (2.0 ** torch.arange(n, dtype=torch.float32))
    out = []
    for v in (xs.reshape(-1, 1), ys.reshape(-1, 1)):
        out += [torch.sin(v * freq), torch.cos(v * freq)]
    pe = torch.cat(out, dim=-1)
    return F.pad(pe, (0, d - pe.shape[-1]))


class TokenEncoder(nn.Module):
    """Two-layer token encoder projecting the backbone tokens into the shared latent space."""

    def __init__(self, d: int):
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(d, d), nn.Linear(d, d)
        self.norm = nn.LayerNorm(d)

    def forward(self, t):
        return self.norm(t + self.fc2(F.gelu(self.fc1(t))))


class SlotAdapters(nn.Module):
    """Per-slot residual bottleneck adapters: slot s uses its own (d -> r -> d) weights."""

    def __init__(self, n_slots: int, d: int, r: int):
        super().__init__()
        self.norm = nn.LayerNorm(d)
        self.down = nn.Parameter(torch.randn(n_slots, d, r) * (1.0 / math.sqrt(d)))
        self.down_b = nn.Parameter(torch.zeros(n_slots, r))
        self.up = nn.Parameter(torch.zeros(n_slots, r, d))
        self.up_b = nn.Parameter(torch.zeros(n_slots, d))

    def forward(self, s):  # (B, S, d)
        h = F.gelu(torch.einsum("bsd,sdr->bsr", self.norm(s), self.down) + self.down_b)
        return s + torch.einsum("bsr,srd->bsd", h, self.up) + self.up_b


def mlp(d_in: int, d_hidden: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, d_hidden), nn.GELU(), nn.Linear(d_hidden, d_out))


class TrajectoryDecoder(nn.Module):
    """BF-DistinctPlanner's dedicated decoder: [mean-pooled tokens, objectness-weighted slot pool] -> MLP ->
    K hypotheses (4 coefficients + 2 range logits) and K mode logits."""

    def __init__(self, d: int, k: int):
        super().__init__()
        self.k = k
        self.fuse = nn.Sequential(nn.Linear(2 * d, d), nn.GELU(), nn.LayerNorm(d), nn.Linear(d, d), nn.GELU())
        self.out = nn.Linear(d, k * 7)

    def forward(self, tokens, slots, obj_logits):
        g = tokens.mean(dim=1)
        w = torch.sigmoid(obj_logits).unsqueeze(-1)
        s = (w * slots).sum(1) / w.sum(1).clamp(min=1e-3)
        o = self.out(self.fuse(torch.cat([g, s], dim=-1))).view(-1, self.k, 7)
        return o[..., :4], o[..., 4:6], o[..., 6]


# ---------------------------------------------------------------------------------------------- BF
class BF(nn.Module):
    def __init__(self, cfg: BFConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.backbone = SwinBackbone(cfg.embed_dim, cfg.depths, cfg.heads, cfg.window)
        dims = self.backbone.dims
        self.level_proj = nn.ModuleList([nn.Linear(dims[2], d), nn.Linear(dims[3], d)])
        self.level_embed = nn.Parameter(torch.zeros(2, d))
        self.token_encoder = TokenEncoder(d)
        self.slots = nn.Parameter(torch.randn(cfg.n_slots, d) * 0.02)
        self.slot_pos = nn.Parameter(torch.randn(cfg.n_slots, d) * 0.02)
        self.cross_attn = nn.MultiheadAttention(d, cfg.attn_heads, dropout=cfg.dropout, batch_first=True)
        self.cross_norm = nn.LayerNorm(d)
        layer = nn.TransformerDecoderLayer(d, cfg.attn_heads, cfg.ffn, cfg.dropout, activation="gelu",
                                           batch_first=True, norm_first=True)
        self.refine = nn.TransformerDecoder(layer, cfg.slot_layers)
        self.adapters = SlotAdapters(cfg.n_slots, d, cfg.adapter_dim)
        n_types = len(cfg.types)
        self.type_head = mlp(d, d, n_types)
        self.coef_head = mlp(d, d, 4)
        self.range_head = mlp(d, d, 2)
        self.obj_head = mlp(d, d, 1)
        nn.init.constant_(self.obj_head[-1].bias, -2.0)
        with torch.no_grad():  # ranges start as [~5 m, ~60 m]
            self.range_head[-1].bias.copy_(torch.tensor([-3.0, 0.4]))
        self.traj_decoder = TrajectoryDecoder(d, cfg.n_traj) if cfg.variant == "distinct" else None
        if self.traj_decoder is not None:
            with torch.no_grad():
                self.traj_decoder.out.bias.view(cfg.n_traj, 7)[:, 4:6] = torch.tensor([-3.0, -1.0])
        self._pe: dict[tuple, torch.Tensor] = {}

    def backbone_parameters(self):
        return self.backbone.parameters()

    def head_parameters(self):
        ids = {id(p) for p in self.backbone.parameters()}
        return [p for p in self.parameters() if id(p) not in ids]

    def _pos(self, h: int, w: int, device) -> torch.Tensor:
        key = (h, w)
        if key not in self._pe:
            self._pe[key] = sine_positions(h, w, self.cfg.d_model)
        return self._pe[key].to(device)

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        """image (B, 3, H, W) ImageNet-normalised. Returns per slot `type` logits (B, S, T), `coef` normalised
        coefficients (B, S, 4), `range` (B, S, 2) in metres, `obj` logits (B, S); the distinct variant adds
        `traj_coef` (B, K, 4), `traj_range` (B, K, 2) and `traj_logit` (B, K) mode logits."""
        feats = self.backbone(image)
        toks, pos = [], []
        for lvl, f in enumerate(feats[2:]):
            b, c, h, w = f.shape
            toks.append(self.level_proj[lvl](f.flatten(2).transpose(1, 2)) + self.level_embed[lvl])
            pos.append(self._pos(h, w, f.device))
        tokens = self.token_encoder(torch.cat(toks, 1))
        pos_t = torch.cat(pos, 0).unsqueeze(0)
        b = tokens.shape[0]
        q = (self.slots + self.slot_pos).unsqueeze(0).expand(b, -1, -1)
        s, _ = self.cross_attn(q, tokens + pos_t, tokens, need_weights=False)
        s = self.cross_norm(self.slots.unsqueeze(0) + s)
        s = self.refine(s + self.slot_pos, tokens + pos_t)
        s = self.adapters(s)
        out = {"type": self.type_head(s), "coef": self.coef_head(s),
               "range": torch.sigmoid(self.range_head(s)) * X_SCALE, "obj": self.obj_head(s).squeeze(-1)}
        if self.traj_decoder is not None:
            tc, tr, tl = self.traj_decoder(tokens, s, out["obj"])
            out.update(traj_coef=tc, traj_range=torch.sigmoid(tr) * X_SCALE, traj_logit=tl)
        return out


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
