"""A tiny WAVE-layout dataset on disk for training-loop tests: flat grey images and the given annotations."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image


def write_tiny_dataset(root: Path, annotations: list[dict], size: tuple[int, int], n_train: int) -> Path:
    """images/fNNN.png (size = (width, height)) + annotations/fNNN.json; the first n_train frames train, the
    rest val (splits.json)."""
    (root / "images").mkdir(parents=True)
    (root / "annotations").mkdir()
    names = []
    for i, ann in enumerate(annotations):
        name = f"f{i:03d}"
        Image.fromarray(np.full((size[1], size[0], 3), (20 * i) % 256, np.uint8)).save(root / "images" / f"{name}.png")
        (root / "annotations" / f"{name}.json").write_text(json.dumps({**ann, "image_name": f"{name}.png"}))
        names.append(name)
    (root / "splits.json").write_text(json.dumps({"frames": {"train": names[:n_train], "val": names[n_train:]}}))
    return root


def die_once(unit: tuple[str, int]) -> int:
    """Pool-worker function for the worker-death test: the first call for unit (dir, 3) kills its process
    (leaving a marker file); every other call returns the unit's number squared."""
    import os

    marker = Path(unit[0]) / "died"
    if unit[1] == 3 and not marker.exists():
        marker.write_text("1")
        os._exit(1)
    return unit[1] ** 2


def always_die(unit) -> int:
    import os

    os._exit(1)


class StopTraining(Exception):
    """Raised by :func:`stop_after_epoch_0` to interrupt a training run from its log callback."""


def stop_after_epoch_0(msg: str) -> None:
    """A training loop's `log`: stops the run after epoch 0's validation, before its end-of-epoch checkpoint, so
    the run folder keeps the last mid-epoch checkpoint (resume tests)."""
    if msg.startswith("epoch 0:"):
        raise StopTraining
