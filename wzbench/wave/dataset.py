"""PyTorch Dataset over WAVE frames: ours (`wzbench wave generate`) or the paper's released layout.

Both layouts keep an ``images/`` and an ``annotations/`` directory; an annotation's ``image_name`` names its
image. Ours adds ``raster/`` (LiDAR raster PNGs), ``lidar/`` (npz sweeps) and ``splits.json`` (fixed
train / val / ood frame lists). Without splits.json, ``split="train"|"val"`` is a fixed 90/10 split by a hash
of the frame name (the paper's random 90/10 split, made reproducible); ``split=None`` takes every frame.

    ds = WaveDataset("data/wave", split="train", resolution=(192, 108), raster=True)
    loader = torch.utils.data.DataLoader(ds, batch_size=12, collate_fn=collate, shuffle=True)

An item is a dict: ``image`` float32 (3, H, W) (in [0, 1], or ImageNet-normalised with ``normalize=True``),
``raster`` float32 (3, H, W) (when asked: depth/60, (h+1)/4, hit), ``targets`` (BF++ targets per type:
``y`` (N, 38), ``vis`` (N, 38), ``range`` (N, 2) as tensors; wzbench.wave.anchors), ``command`` (int, the route
command's CARLA id, -1 when unknown), ``name`` and ``annotation`` (the raw JSON dict). No torchvision.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import torch

from wzbench.errors import InputError
from wzbench.scenarios.model import COMMANDS
from wzbench.wave.anchors import targets_from_annotation

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def hash_split(name: str, val_every: int = 10) -> str:
    h = int(hashlib.sha1(name.encode()).hexdigest()[:8], 16)
    return "val" if h % val_every == 0 else "train"


def _load_rgb(path: Path, size: tuple[int, int] | None) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        im = im.convert("RGB")
        if size is not None and im.size != tuple(size):
            im = im.resize(tuple(size), Image.BILINEAR)
        return np.asarray(im)


def spread_indices(n: int, limit: int | None) -> list[int]:
    """Indices of an evenly spread subset of `limit` of n items (all of them when limit is None or >= n): the
    one subset rule of every `--limit` option (training, validation, prediction)."""
    if limit is None or limit >= n:
        return list(range(n))
    limit = max(1, int(limit))
    return [int(i * n / limit) for i in range(limit)]


class WaveDataset(torch.utils.data.Dataset):
    def __init__(self, root: str | Path, split: str | None = None, resolution: tuple[int, int] | None = None,
                 raster: bool = False, normalize: bool = False, names: list[str] | None = None,
                 require_images: bool = True):
        self.root = Path(root)
        self.ann_dir = self.root / "annotations"
        self.img_dir = self.root / "images"
        if not self.ann_dir.is_dir():
            raise InputError(str(self.root), "annotations", "no annotations/ directory (expected images/ + annotations/)")
        self.resolution = None if resolution is None else (int(resolution[0]), int(resolution[1]))
        self.raster = raster
        self.normalize = normalize
        self.require_images = require_images
        if names is None:
            names = self._split_names(split)
        self.names = list(names)
        if not self.names:
            raise InputError(str(self.root), "split", f"no frames for split {split!r}")

    def _split_names(self, split: str | None) -> list[str]:
        all_names = sorted(p.stem for p in self.ann_dir.glob("*.json"))
        if split is None:
            return all_names
        sp = self.root / "splits.json"
        if sp.exists():
            frames = json.loads(sp.read_text()).get("frames", {})
            if split not in frames:
                raise InputError(str(sp), "split", f"unknown {split!r} (allowed: {', '.join(frames)})")
            have = set(all_names)
            return [n for n in frames[split] if n in have]
        if split not in ("train", "val"):
            raise InputError(str(self.root), "split", f"{split!r}: without splits.json only train / val exist")
        return [n for n in all_names if hash_split(n) == split]

    def __len__(self) -> int:
        return len(self.names)

    def annotation(self, i: int) -> dict:
        return json.loads((self.ann_dir / f"{self.names[i]}.json").read_text())

    def __getitem__(self, i: int) -> dict:
        name = self.names[i]
        doc = self.annotation(i)
        md = doc.get("metadata") or {}
        item: dict = {"name": name, "annotation": doc}
        img_path = self.img_dir / doc.get("image_name", f"{name}.png")
        if not img_path.exists():
            img_path = self.img_dir / f"{name}.png"
        if img_path.exists():
            rgb = _load_rgb(img_path, self.resolution)
            img = torch.from_numpy(rgb.copy()).permute(2, 0, 1).float().div_(255.0)
            if self.normalize:
                img = (img - torch.tensor(IMAGENET_MEAN)[:, None, None]) / torch.tensor(IMAGENET_STD)[:, None, None]
            item["image"] = img
        elif self.require_images:
            raise InputError(str(img_path), "image", "missing image for annotation " + name)
        if self.raster:
            rp = self.root / "raster" / f"{name}.png"
            if not rp.exists():
                raise InputError(str(rp), "raster", "missing LiDAR raster (generate with sensors)")
            r = _load_rgb(rp, self.resolution)
            ras = torch.from_numpy(r.copy()).permute(2, 0, 1).float().div_(255.0)
            ras[2] = (ras[2] > 0.5).float()
            item["raster"] = ras
        item["targets"] = {k: {kk: torch.from_numpy(vv) for kk, vv in v.items()}
                           for k, v in targets_from_annotation(doc).items()}
        item["command"] = int(COMMANDS.get(str(md.get("route_command", "VOID")).upper(), -1))
        return item


def collate(batch: list[dict]) -> dict:
    """Stack images / rasters / commands; targets, names and annotations stay lists (variable counts)."""
    out: dict = {"name": [b["name"] for b in batch], "annotation": [b["annotation"] for b in batch],
                 "targets": [b["targets"] for b in batch],
                 "command": torch.tensor([b["command"] for b in batch], dtype=torch.long)}
    for key in ("image", "raster"):
        if all(key in b for b in batch):
            out[key] = torch.stack([b[key] for b in batch])
    return out


class ConcatWave(torch.utils.data.ConcatDataset):
    """Several WaveDatasets read as one (``names``, ``annotation(i)`` and items as a single WaveDataset's);
    for training on a replay dataset plus frames from other sources (e.g. `wzbench wave dagger`)."""

    def __init__(self, parts: list[WaveDataset]):
        super().__init__(parts)
        self.parts = list(parts)
        self.names = [n for part in self.parts for n in part.names]

    def annotation(self, i: int) -> dict:
        import bisect

        k = bisect.bisect_right(self.cumulative_sizes, i)
        return self.parts[k].annotation(i - (self.cumulative_sizes[k - 1] if k else 0))
