"""What the three models' training loops share (BF++, BF, TF++): image normalisation and noise, target tensors,
atomic checkpoint saves and the stripped weights export. docs/bfpp.md and docs/baselines.md describe the loops."""
from __future__ import annotations

import os
from pathlib import Path

import torch

IMAGENET_MEAN = torch.tensor([0.485, 0.456, 0.406]).view(3, 1, 1)
IMAGENET_STD = torch.tensor([0.229, 0.224, 0.225]).view(3, 1, 1)
IMAGE_NOISE = 0.02  # std of the Gaussian noise added to training images (in [0, 1] units)


def normalise(image01: torch.Tensor) -> torch.Tensor:
    """An image in [0, 1] -> ImageNet-normalised (the trunks' pretraining statistics)."""
    return (image01 - IMAGENET_MEAN.to(image01)) / IMAGENET_STD.to(image01)


def to_torch_targets(t: dict) -> dict:
    """A frame's nested target dict of arrays -> float32 tensors."""
    return {k: {kk: torch.as_tensor(vv, dtype=torch.float32) for kk, vv in v.items()} for k, v in t.items()}


def atomic_save(obj: dict, path: str | Path) -> None:
    """torch.save through a temporary file beside `path`: a reader never sees a half-written checkpoint."""
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def export_weights(ckpt: str | Path, dest: str | Path) -> None:
    """Strip the optimizer: a small file with config, weights and history for `agents/weights/`."""
    ck = torch.load(ckpt, map_location="cpu", weights_only=False)
    torch.save({"config": ck["config"], "model": ck["model"], "epoch": ck["epoch"], "history": ck["history"],
                **{k: ck[k] for k in ("decode_thresholds", "decode_calibration") if k in ck}}, dest)
