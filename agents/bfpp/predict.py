"""`wzbench-train predict`: BF++ predictions in the paper's schema, one JSON per frame, for `wzbench openloop eval`."""
from __future__ import annotations

import json
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from agents.bfpp.calibrate import merge_of, thresholds_of
from agents.bfpp.decode import decode, to_boundaries
from agents.bfpp.train import load_model, spread_dataset
from agents.training import normalise
from wzbench.scenarios.layout_io import atomic_write_text
from wzbench.wave.dataset import collate


@torch.no_grad()
def predict_dir(weights: str | Path, data: str | Path, split: str | None, out: str | Path,
                limit: int | None = None) -> int:
    """Write one prediction JSON per frame (paper schema, with scores and anchors) for `wzbench openloop eval`."""
    model, ck = load_model(weights)
    thresholds, merge = thresholds_of(ck), merge_of(ck)
    ds = spread_dataset(data, split, limit, model.cfg)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    loader = DataLoader(ds, batch_size=16, collate_fn=collate)
    n = 0
    for batch in loader:
        res = model(normalise(batch["image"]), batch.get("raster") if model.cfg.use_lidar else None)
        for b, name in enumerate(batch["name"]):
            ents = decode(res, b, obj_threshold=thresholds, merge=merge)
            doc = {"image_name": f"{name}.png",
                   "boundaries": to_boundaries(ents, traj_threshold=thresholds["trajectory"])}
            doc["total_boundaries"] = len(doc["boundaries"])
            atomic_write_text(out / f"{name}.json", json.dumps(doc))
            n += 1
    return n


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("predict", help="write BF++ predictions in the paper's schema for openloop eval")
    p.add_argument("--weights", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--split", default=None, help="train / val / ood (default: all frames)")
    p.add_argument("--out", required=True)
    p.add_argument("--limit", type=int, default=None, help="an evenly spread subset of N frames")
    p.set_defaults(func=lambda a: print(f"wrote {predict_dir(a.weights, a.data, a.split, a.out, a.limit)} "
                                        f"predictions to {a.out}") or 0)
