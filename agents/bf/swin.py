"""Swin Transformer backbone in plain PyTorch (no timm / torchvision).

Patch embedding (4x4 conv) -> four stages of Swin blocks (window multi-head self-attention with a learned
relative position bias; every second block shifts the windows by half a window and masks the wrapped regions)
with patch merging (2x2 neighbourhood -> LayerNorm -> linear 4C -> 2C) between stages. Inputs of any size:
each block pads its map to a multiple of the window and each merge to an even size (the detection variant of
Swin), so 192x108 or 768x432 images work without resizing. `forward` returns the normalised stride-4/8/16/32
token maps as (B, C_i, H_i, W_i).

Swin-T (embed 96, depths 2/2/6/2, heads 3/6/12/24, window 7) has 27.52M parameters without its classifier,
the count of the reference implementation.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def window_partition(x: torch.Tensor, ws: int) -> torch.Tensor:
    """(B, H, W, C) with H, W multiples of ws -> (B * nW, ws * ws, C)."""
    b, h, w, c = x.shape
    x = x.view(b, h // ws, ws, w // ws, ws, c).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(-1, ws * ws, c)


def window_reverse(win: torch.Tensor, ws: int, h: int, w: int) -> torch.Tensor:
    """(B * nW, ws * ws, C) -> (B, H, W, C)."""
    c = win.shape[-1]
    b = win.shape[0] // ((h // ws) * (w // ws))
    x = win.view(b, h // ws, w // ws, ws, ws, c).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(b, h, w, c)


def relative_position_index(ws: int) -> torch.Tensor:
    coords = torch.stack(torch.meshgrid(torch.arange(ws), torch.arange(ws), indexing="ij")).flatten(1)  # (2, N)
    rel = (coords[:, :, None] - coords[:, None, :]).permute(1, 2, 0) + (ws - 1)  # (N, N, 2)
    return rel[..., 0] * (2 * ws - 1) + rel[..., 1]


def shift_mask(h: int, w: int, ws: int, shift: int) -> torch.Tensor:
    """(nW, N, N) additive mask (0 / -100) separating the regions a cyclic shift brings into one window."""
    img = torch.zeros(1, h, w, 1)
    cnt = 0
    for hs in (slice(0, -ws), slice(-ws, -shift), slice(-shift, None)):
        for wsl in (slice(0, -ws), slice(-ws, -shift), slice(-shift, None)):
            img[:, hs, wsl, :] = cnt
            cnt += 1
    win = window_partition(img, ws).squeeze(-1)  # (nW, N)
    diff = win[:, None, :] - win[:, :, None]
    return diff.ne(0).float() * -100.0


class WindowAttention(nn.Module):
    def __init__(self, dim: int, ws: int, heads: int):
        super().__init__()
        self.ws, self.heads = ws, heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.rel_table = nn.Parameter(torch.zeros((2 * ws - 1) ** 2, heads))
        nn.init.trunc_normal_(self.rel_table, std=0.02)
        self.register_buffer("rel_index", relative_position_index(ws), persistent=False)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        bw, n, c = x.shape
        qkv = self.qkv(x).reshape(bw, n, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]
        bias = self.rel_table[self.rel_index.reshape(-1)].view(n, n, self.heads).permute(2, 0, 1)  # (h, N, N)
        if mask is None:
            attn_mask = bias.unsqueeze(0)
        else:
            nw = mask.shape[0]
            attn_mask = (bias.unsqueeze(0).unsqueeze(0) + mask.unsqueeze(1).unsqueeze(0)).expand(
                bw // nw, nw, self.heads, n, n).reshape(bw, self.heads, n, n)
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=attn_mask)
        return self.proj(out.transpose(1, 2).reshape(bw, n, c))


class SwinBlock(nn.Module):
    def __init__(self, dim: int, heads: int, ws: int, shift: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.ws, self.shift = ws, shift
        self.norm1 = nn.LayerNorm(dim)
        self.attn = WindowAttention(dim, ws, heads)
        self.norm2 = nn.LayerNorm(dim)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, dim))
        self._masks: dict[tuple[int, int], torch.Tensor] = {}

    def _mask(self, hp: int, wp: int, device) -> torch.Tensor:
        key = (hp, wp)
        if key not in self._masks:
            self._masks[key] = shift_mask(hp, wp, self.ws, self.shift)
        return self._masks[key].to(device)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (B, H, W, C) -> (B, H, W, C)."""
        b, h, w, c = x.shape
        y = self.norm1(x)
        ws = self.ws
        ph, pw = (-h) % ws, (-w) % ws
        if ph or pw:
            y = F.pad(y, (0, 0, 0, pw, 0, ph))
        hp, wp = h + ph, w + pw
        mask = None
        if self.shift:
            y = torch.roll(y, shifts=(-self.shift, -self.shift), dims=(1, 2))
            mask = self._mask(hp, wp, x.device)
        y = window_reverse(self.attn(window_partition(y, ws), mask), ws, hp, wp)
        if self.shift:
            y = torch.roll(y, shifts=(self.shift, self.shift), dims=(1, 2))
        x = x + y[:, :h, :w, :]
        return x + self.mlp(self.norm2(x))


class PatchMerging(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(4 * dim)
        self.reduction = nn.Linear(4 * dim, 2 * dim, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, h, w, c = x.shape
        if h % 2 or w % 2:
            x = F.pad(x, (0, 0, 0, w % 2, 0, h % 2))
        x = torch.cat([x[:, 0::2, 0::2], x[:, 1::2, 0::2], x[:, 0::2, 1::2], x[:, 1::2, 1::2]], dim=-1)
        return self.reduction(self.norm(x))


class SwinBackbone(nn.Module):
    def __init__(self, embed_dim: int = 96, depths=(2, 2, 6, 2), heads=(3, 6, 12, 24), window: int = 7,
                 patch: int = 4, mlp_ratio: float = 4.0):
        super().__init__()
        self.patch_embed = nn.Conv2d(3, embed_dim, patch, stride=patch)
        self.embed_norm = nn.LayerNorm(embed_dim)
        self.dims = tuple(embed_dim * 2**i for i in range(len(depths)))
        self.stages = nn.ModuleList()
        self.merges = nn.ModuleList()
        for i, (dep, hd) in enumerate(zip(depths, heads)):
            dim = self.dims[i]
            self.stages.append(nn.ModuleList([SwinBlock(dim, hd, window, 0 if j % 2 == 0 else window // 2, mlp_ratio)
                                              for j in range(dep)]))
            self.merges.append(PatchMerging(dim) if i < len(depths) - 1 else nn.Identity())
        self.out_norms = nn.ModuleList([nn.LayerNorm(d) for d in self.dims])
        self.apply(self._init)

    @staticmethod
    def _init(m):
        if isinstance(m, nn.Linear):
            nn.init.trunc_normal_(m.weight, std=0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.LayerNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        x = self.embed_norm(self.patch_embed(image).permute(0, 2, 3, 1))  # (B, H, W, C)
        feats = []
        for blocks, merge, norm in zip(self.stages, self.merges, self.out_norms):
            for blk in blocks:
                x = blk(x)
            feats.append(norm(x).permute(0, 3, 1, 2))
            x = merge(x)
        return feats
