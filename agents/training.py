"""What the three models' training loops share (BF++, BF, TF++): image normalisation and noise, target tensors,
the cosine schedule, the epoch's frame order and the mid-epoch checkpoint state that makes a resumed run end
where the uninterrupted one ends, atomic checkpoint saves and the stripped weights export. docs/bfpp.md and
docs/baselines.md describe the loops."""
from __future__ import annotations

import math
import os
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader, WeightedRandomSampler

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


def cosine_lr(base: float, step: int, total_steps: int) -> float:
    """The learning rate at `step` of a cosine decay from `base` to 0 over `total_steps` (the whole run)."""
    return base * 0.5 * (1 + math.cos(math.pi * min(1.0, step / max(1, total_steps))))


def epoch_order(n: int, batch_size: int, generator: torch.Generator, weights: torch.Tensor | None = None
                ) -> list[int]:
    """The frame order of one epoch, exactly as a shuffling DataLoader (or, with `weights`, a weighted sampler
    with replacement) driven by `generator` yields it; computed on indices, so no image is read. A run resumed
    mid-epoch continues this list where its checkpoint stopped."""
    if weights is None:
        loader = DataLoader(range(n), batch_size=batch_size, shuffle=True, generator=generator, collate_fn=list)
    else:
        sampler = WeightedRandomSampler(weights, num_samples=n, replacement=True, generator=generator)
        loader = DataLoader(range(n), batch_size=batch_size, sampler=sampler, collate_fn=list,
                            generator=torch.Generator().manual_seed(0))  # not the global RNG (see the loops)
    return [int(i) for b in loader for i in b]


class EpochProgress:
    """One epoch's running sums, frames and batches; ``state()`` goes into a mid-epoch checkpoint as its
    ``partial`` entry and ``resumed()`` picks it up again (same epoch only)."""

    def __init__(self, epoch: int, partial: dict | None = None):
        self.epoch = epoch
        self.batches, self.seen, self.sums, self.t0 = 0, 0, {}, time.time()
        if partial is not None and partial["epoch"] == epoch:
            self.batches, self.seen, self.sums = partial["batches"], partial["seen"], dict(partial["sums"])
            self.t0 -= partial["seconds"]

    def add(self, logs: dict, frames: int) -> None:
        self.batches += 1
        self.seen += frames
        for k, v in logs.items():
            self.sums[k] = self.sums.get(k, 0.0) + v * frames

    def means(self) -> dict:
        return {k: v / max(self.seen, 1) for k, v in self.sums.items()}

    def seconds(self) -> float:
        return time.time() - self.t0

    def state(self) -> dict:
        return {"epoch": self.epoch, "batches": self.batches, "sums": self.sums, "seen": self.seen,
                "seconds": self.seconds()}


def order_loader(dataset, order: list[int], start_batch: int, batch_size: int, collate, seed: int) -> DataLoader:
    """The epoch's remaining batches of `order` from batch `start_batch`; the loader has its own generator, so
    iterating it never draws from the global RNG (noise, dropout) and a resumed run draws as the uninterrupted
    one."""
    return DataLoader(dataset, batch_size=batch_size, sampler=order[start_batch * batch_size:], collate_fn=collate,
                      num_workers=0, generator=torch.Generator().manual_seed(seed))
