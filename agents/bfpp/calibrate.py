"""Decoding thresholds per entity type, chosen on the training split (never the benchmark or validation).

The decoder keeps a lane or work-zone curve when its objectness is above a threshold, and outputs a trajectory
option as a curve when its confidence is (0.5 by default). A model
trained for a few epochs on this CPU is under-confident on work-zone curves (their queries are matched in ~20 %
of the frames, so objectness sits near that prior); `wzbench-train calibrate` scores F1@0.5 on a spread subset
of the training frames over a grid of thresholds, per type (matching is within type, so the types are
independent), and with `--write` stores the best in the weights file as `decode_thresholds`. `predict` and the
closed-loop agent then decode with them; the agent's "detected work zone" (lane-snapping suppression) uses the
same work-zone threshold. (The agent's option choice reads both options' confidences, not the trajectory
threshold, which only decides which options the open-loop output lists.)

With `--merge-workzone R` the thresholds are chosen for decoding that first fuses work-zone curves within R m
of each other (agents.bfpp.decode.merge_duplicates), and R is stored beside them as `decode_merge`; `predict`
and the agent then decode the same way. Files without it decode without merging.
"""
from __future__ import annotations

from pathlib import Path

import torch
from torch.utils.data import DataLoader

from agents.bfpp.decode import ANCHORS, DECODED_OUTPUTS, DEFAULT_THRESHOLDS, decode, keep_above, to_boundaries
from agents.bfpp.train import load_model, spread_dataset
from agents.training import atomic_save, normalise
from wzbench.errors import InputError
from wzbench.wave.dataset import WaveDataset, collate

GRID = tuple(round(0.1 + 0.05 * i, 2) for i in range(13))  # 0.10 .. 0.70
F1_TAU = "0.5"
TYPE_KEYS = {"lane": "lane_boundary", "workzone": "workzone_boundary", "trajectory": "driving_center_line"}


def merge_of(ck: dict) -> dict[str, float]:
    """The duplicate-merge radii ({type: m}) a checkpoint carries; {} (no merging) where it carries none."""
    return {k: float(v) for k, v in (ck.get("decode_merge") or {}).items() if float(v) > 0}


def thresholds_of(ck: dict) -> dict[str, float]:
    """The decoding thresholds a checkpoint carries (the defaults where it carries none)."""
    return {**DEFAULT_THRESHOLDS, **{k: float(v) for k, v in (ck.get("decode_thresholds") or {}).items()
                                     if k in DEFAULT_THRESHOLDS}}


@torch.no_grad()
def collect_outputs(model, ds: WaveDataset, batch_size: int = 16) -> tuple[list[dict], list[dict]]:
    """Model outputs per batch (only what decoding reads) and the frames' annotations."""

    outs, annotations = [], []
    for batch in DataLoader(ds, batch_size=batch_size, collate_fn=collate):
        res = model(normalise(batch["image"]), batch.get("raster") if model.cfg.use_lidar else None)
        outs.append({k: res[k] for k in DECODED_OUTPUTS})
        annotations.extend(batch["annotation"])
    return outs, annotations


def f1_by_threshold(outs: list[dict], annotations: list[dict], grid=GRID,
                    merge: dict[str, float] | None = None) -> dict[str, dict[float, float]]:
    """{type: {threshold: F1@0.5}} per type (objectness for lane and work-zone curves, option confidence for
    the trajectory), decoding with `merge` (see decode)."""
    from wzbench.openloop.metrics import evaluate_frames

    table: dict[str, dict[float, float]] = {t: {} for t in TYPE_KEYS}
    # decoded (and merged) once; each threshold only filters
    every = [decode(out, b, obj_threshold=0.0, merge=merge) for out in outs for b in range(out["y"].shape[0])]
    for th in grid:
        preds = [{"boundaries": to_boundaries(keep_above(ents, th), traj_threshold=th)} for ents in every]
        summary = evaluate_frames(zip(preds, annotations), anchors=ANCHORS)
        for t, key in TYPE_KEYS.items():
            table[t][th] = float(summary["per_type"][key][F1_TAU]["f1"] or 0.0)
    return table


def best_thresholds(table: dict[str, dict[float, float]]) -> dict[str, float]:
    """Per type, the threshold of the highest F1 (the one nearest 0.5 among ties)."""
    return {t: max(scores, key=lambda th: (scores[th], -abs(th - 0.5))) for t, scores in table.items()}


def calibrate(weights: str | Path, data: str | Path, split: str = "train", limit: int | None = 2000,
              write: bool = False, merge_workzone: float | None = None) -> dict:
    """Score the grid on `limit` spread frames of `split`; with `write`, store the chosen thresholds (and the
    table, and the work-zone merge radius, None: no merging) in the weights file, atomically."""

    if merge_workzone is not None and not merge_workzone > 0:
        raise InputError("--merge-workzone", str(merge_workzone), "a radius in metres > 0")
    if split != "train":
        raise InputError("--split", str(split), "calibrate on the training split: train (val and ood are for "
                                                "reporting)")
    model, ck = load_model(weights)
    ds = spread_dataset(data, split, limit, model.cfg)
    outs, annotations = collect_outputs(model, ds)
    merge = {"workzone": float(merge_workzone)} if merge_workzone else {}
    table = f1_by_threshold(outs, annotations, merge=merge)
    chosen = best_thresholds(table)
    report = {"split": split, "frames": len(ds), "f1_at_0.5": {t: {f"{k:g}": v for k, v in s.items()}
                                                                   for t, s in table.items()},
              "thresholds": chosen, "merge": merge}
    if write:
        ck["decode_thresholds"] = chosen
        ck["decode_merge"] = merge
        ck["decode_calibration"] = report
        atomic_save(ck, weights)
    return report


def format_report(report: dict) -> str:
    grid = list(next(iter(report["f1_at_0.5"].values())))
    lines = [f"F1@0.5 on {report['frames']} {report['split']} frames by objectness threshold",
             "type      " + " ".join(f"{g:>5}" for g in grid)]
    for t, scores in report["f1_at_0.5"].items():
        lines.append(f"{t:<9} " + " ".join(f"{scores[g]:5.3f}" for g in grid))
    lines.append("chosen: " + ", ".join(f"{t} {v:g}" for t, v in report["thresholds"].items())
                 + "".join(f"; {t} curves within {r:g} m merged" for t, r in report.get("merge", {}).items()))
    return "\n".join(lines)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("calibrate", help="choose BF++ decoding thresholds per type on the training split")
    p.add_argument("--weights", required=True, help="checkpoint or shipped weights file")
    p.add_argument("--data", required=True, help="dataset folder written by `wzbench wave generate`")
    p.add_argument("--split", default="train", help="train (the only split allowed: val and ood are for reporting)")
    p.add_argument("--limit", type=int, default=2000, help="an evenly spread subset of N frames")
    p.add_argument("--write", action="store_true", help="store the chosen thresholds in the weights file")
    p.add_argument("--merge-workzone", type=float, default=None, metavar="R",
                   help="decode with work-zone curves within R m fused into one (noisy-or score); stored too")
    p.set_defaults(func=lambda a: print(format_report(calibrate(a.weights, a.data, a.split, a.limit, a.write,
                                                                a.merge_workzone))) or 0)
