"""`wzbench-train predict`: BF++ predictions in the paper's schema, one JSON per frame, for `wzbench openloop eval`."""
from __future__ import annotations

import json
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from agents.bfpp.calibrate import merge_of, thresholds_of
from agents.bfpp.decode import DECODED_OUTPUTS, decode, to_boundaries
from agents.bfpp.quantize import checked_int8, graph_inputs
from agents.bfpp.train import load_model, spread_dataset
from agents.onnx_backend import onnx_model
from agents.training import normalise
from wzbench.errors import InputError
from wzbench.scenarios.layout_io import atomic_write_text
from wzbench.wave.dataset import collate


@torch.no_grad()
def predict_dir(weights: str | Path, data: str | Path, split: str | None, out: str | Path,
                limit: int | None = None, backend: str = "torch") -> int:
    """Write one prediction JSON per frame (paper schema, with scores and anchors) for `wzbench openloop eval`.

    `backend` torch runs eager batches of 16; onnx / onnx_int8 run the closed-loop agent's graph frame by frame."""
    model, ck = load_model(weights)
    thresholds, merge = thresholds_of(ck), merge_of(ck)
    ds = spread_dataset(data, split, limit, model.cfg)
    graph = None if backend == "torch" else agent_graph(Path(weights), model, backend)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    loader = DataLoader(ds, batch_size=16 if graph is None else 1, collate_fn=collate)
    n = 0
    for batch in loader:
        image, raster = normalise(batch["image"]), batch.get("raster") if model.cfg.use_lidar else None
        if graph is None:
            res = model(image, raster)
        else:
            arrays = graph(image.numpy(), *([raster.numpy()] if raster is not None else []))
            res = {k: torch.from_numpy(a) for k, a in zip(DECODED_OUTPUTS, arrays)}
        for b, name in enumerate(batch["name"]):
            ents = decode(res, b, obj_threshold=thresholds, merge=merge)
            doc = {"image_name": f"{name}.png",
                   "boundaries": to_boundaries(ents, traj_threshold=thresholds["trajectory"])}
            doc["total_boundaries"] = len(doc["boundaries"])
            atomic_write_text(out / f"{name}.json", json.dumps(doc))
            n += 1
    return n


def agent_graph(weights: Path, model, backend: str):
    """The ONNX Runtime graph the closed-loop agent runs for `weights` under `backend` (onnx or onnx_int8)."""
    if backend not in ("onnx", "onnx_int8"):
        raise InputError("--backend", backend, "allowed: torch, onnx, onnx_int8")
    names, example = graph_inputs(model.cfg)
    return onnx_model(backend, weights, model, example, names, DECODED_OUTPUTS, int8=checked_int8(weights, backend))


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("predict", help="write BF++ predictions in the paper's schema for openloop eval")
    p.add_argument("--weights", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--split", default=None, help="train / val / ood (default: all frames)")
    p.add_argument("--out", required=True)
    p.add_argument("--limit", type=int, default=None, help="an evenly spread subset of N frames")
    p.add_argument("--backend", default="torch", choices=("torch", "onnx", "onnx_int8"),
                   help="eager torch (default) or the closed-loop agent's ONNX Runtime graph, fp32 or int8")
    p.set_defaults(func=lambda a: print(f"wrote {predict_dir(a.weights, a.data, a.split, a.out, a.limit, a.backend)}"
                                        f" predictions to {a.out}") or 0)
