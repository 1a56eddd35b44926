"""TF++-style model in plain torch: a ConvNeXt camera trunk and a ConvNeXt LiDAR bird's-eye trunk (blocks from
agents/bfpp/model.py), stride-16 and -32 tokens of both fused by a transformer encoder (learned positional and
modality embeddings), then a transformer decoder with 10 path-checkpoint queries and one target-speed query,
all conditioned on the route command. Outputs: `path` (B, 10, 2) vehicle-frame checkpoints (x forward, y right)
and `speed_logits` (B, 4) over SPEED_CLASSES. About BF++-tiny's budget (3.0M parameters).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

from agents.bfpp.model import ConvNeXt, parameter_count  # noqa: F401  (parameter_count re-exported)
from agents.tfpp.bev import BEV_H, BEV_W
from agents.tfpp.data import CHECKPOINT_SPACING, MODEL_COMMANDS, N_CHECKPOINTS, SPEED_CLASSES


@dataclass
class TFPPConfig:
    name: str = "tiny"
    image_dims: tuple[int, ...] = (32, 64, 128, 256)
    image_depths: tuple[int, ...] = (2, 2, 3, 2)
    bev_dims: tuple[int, ...] = (16, 32, 64, 128)
    bev_depths: tuple[int, ...] = (1, 1, 2, 1)
    d_model: int = 128
    heads: int = 4
    ffn: int = 512
    encoder_layers: int = 2
    decoder_layers: int = 2
    dropout: float = 0.1
    image_width: int = 192
    image_height: int = 108
    fov_deg: float = 90.0
    bev_height: int = BEV_H
    bev_width: int = BEV_W

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TFPPConfig":
        d = dict(d)
        for k in ("image_dims", "image_depths", "bev_dims", "bev_depths"):
            if k in d:
                d[k] = tuple(d[k])
        return cls(**d)


def _grid(h: int, w: int, s: int) -> tuple[int, int]:
    """Feature-map size after the ConvNeXt stem (stride 4, kernel 4) and stride-2 downsamplings to stride s."""
    h, w = h // 4, w // 4
    k = 4
    while k < s:
        h, w, k = h // 2, w // 2, k * 2
    return h, w


class Tokens(nn.Module):
    """Stride-16 map + the upsampled stride-32 map, projected to d, flattened, plus a learned position map."""

    def __init__(self, dims, d: int, hw16: tuple[int, int]):
        super().__init__()
        self.p16 = nn.Conv2d(dims[2], d, 1)
        self.p32 = nn.Conv2d(dims[3], d, 1)
        self.pos = nn.Parameter(0.02 * torch.randn(1, d, *hw16))

    def forward(self, feats):
        f16 = self.p16(feats[2])
        f = f16 + F.interpolate(self.p32(feats[3]), size=f16.shape[-2:], mode="bilinear", align_corners=False)
        pos = self.pos if self.pos.shape[-2:] == f.shape[-2:] else F.interpolate(
            self.pos, size=f.shape[-2:], mode="bilinear", align_corners=False)
        return (f + pos).flatten(2).transpose(1, 2)


class TFPP(nn.Module):
    def __init__(self, cfg: TFPPConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.image_trunk = ConvNeXt(cfg.image_dims, cfg.image_depths)
        self.bev_trunk = ConvNeXt(cfg.bev_dims, cfg.bev_depths)  # 3 input channels (bev.py)
        self.image_tokens = Tokens(cfg.image_dims, d, _grid(cfg.image_height, cfg.image_width, 16))
        self.bev_tokens = Tokens(cfg.bev_dims, d, _grid(cfg.bev_height, cfg.bev_width, 16))
        self.modality = nn.Embedding(2, d)
        enc = nn.TransformerEncoderLayer(d, cfg.heads, cfg.ffn, cfg.dropout, activation="gelu", batch_first=True,
                                         norm_first=True)
        self.fusion = nn.TransformerEncoder(enc, cfg.encoder_layers, enable_nested_tensor=False)
        dec = nn.TransformerDecoderLayer(d, cfg.heads, cfg.ffn, cfg.dropout, activation="gelu", batch_first=True,
                                         norm_first=True)
        self.decoder = nn.TransformerDecoder(dec, cfg.decoder_layers)
        self.queries = nn.Embedding(N_CHECKPOINTS + 1, d)
        self.command = nn.Embedding(len(MODEL_COMMANDS), d)
        self.path_head = nn.Sequential(nn.Linear(d, d), nn.GELU(), nn.Linear(d, 2))
        self.speed_head = nn.Sequential(nn.Linear(d, d), nn.GELU(), nn.Linear(d, len(SPEED_CLASSES)))
        self.register_buffer("ck_prior", torch.stack(
            [CHECKPOINT_SPACING * torch.arange(1, N_CHECKPOINTS + 1, dtype=torch.float32),
             torch.zeros(N_CHECKPOINTS)], dim=-1), persistent=False)
        self.register_buffer("speed_values", torch.tensor(SPEED_CLASSES, dtype=torch.float32), persistent=False)

    def forward(self, image: torch.Tensor, bev: torch.Tensor, command: torch.Tensor) -> dict[str, torch.Tensor]:
        """image (B, 3, H, W) ImageNet-normalised RGB; bev (B, 3, 128, 128) (bev.py); command (B,) indices into
        MODEL_COMMANDS. Returns `path` (B, 10, 2) m, `speed_logits` (B, 4) and `speed` (B,) expected m/s."""
        ti = self.image_tokens(self.image_trunk(image)) + self.modality.weight[0]
        tb = self.bev_tokens(self.bev_trunk(bev)) + self.modality.weight[1]
        mem = self.fusion(torch.cat([ti, tb], dim=1))
        b = image.shape[0]
        q = self.queries.weight.unsqueeze(0).expand(b, -1, -1) + self.command(command).unsqueeze(1)
        q = self.decoder(q, mem)
        path = self.ck_prior + self.path_head(q[:, :N_CHECKPOINTS]) * torch.tensor([1.0, 4.0], device=q.device)
        logits = self.speed_head(q[:, N_CHECKPOINTS])
        speed = (logits.softmax(-1) * self.speed_values).sum(-1)
        return {"path": path, "speed_logits": logits, "speed": speed}


def tfpp_loss(out: dict, batch: dict, speed_weight: float = 1.0) -> tuple[torch.Tensor, dict]:
    """L1 on the valid checkpoints + cross-entropy on the (two-hot) speed label (TF++'s losses, no aux heads)."""
    valid = batch["path_valid"].unsqueeze(-1)
    l_path = ((out["path"] - batch["path"]).abs() * valid).sum() / valid.sum().clamp(min=1.0) / 2
    l_speed = -(batch["speed_label"] * out["speed_logits"].log_softmax(-1)).sum(-1).mean()
    total = l_path + speed_weight * l_speed
    return total, {"total": total.item(), "path_l1": l_path.item(), "speed_ce": l_speed.item()}
