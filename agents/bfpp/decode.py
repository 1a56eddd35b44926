"""Model outputs -> curves: per-type entities with anchors, confidences, and annotation-schema cubics."""
from __future__ import annotations

import numpy as np
import torch

from agents.bfpp.model import N_TRAJ_OPTIONS, QUERIES, anchor_distances

ANCHORS = anchor_distances().numpy()
BOUNDARY_TYPES = {"lane": "lane_boundary", "workzone": "workzone_boundary", "trajectory": "driving_center_line"}


def decode(out: dict, b: int = 0, obj_threshold: float = 0.5, vis_threshold: float = 0.5) -> list[dict]:
    """Entities of sample b: {"type", "query", "option", "y" (38), "vis" (38 bool), "score", "range"}.

    Trajectory options are always returned (both), with their confidence as `score`; boundaries only
    above the objectness threshold.
    """
    y = out["y"][b].detach().cpu().numpy()
    vis = torch.sigmoid(out["vis"][b]).detach().cpu().numpy()
    obj = torch.sigmoid(out["obj"][b]).detach().cpu().numpy()
    rng = out["range"][b].detach().cpu().numpy()
    ents = []
    for qi, (qtype, _, _) in enumerate(QUERIES):
        n_opt = N_TRAJ_OPTIONS if qtype == "trajectory" else 1
        for k in range(n_opt):
            score = float(obj[qi, k])
            if qtype != "trajectory" and score < obj_threshold:
                continue
            ents.append({"type": qtype, "query": qi, "option": k, "y": y[qi, k], "vis": vis[qi, k] >= vis_threshold,
                         "score": score, "range": rng[qi, k]})
    return ents


def to_boundaries(ents: list[dict], traj_threshold: float = 0.5) -> list[dict]:
    """Annotation-schema boundaries: cubic fit y(x) over the visible anchors inside the predicted range."""
    out = []
    for e in ents:
        if e["type"] == "trajectory" and e["score"] < traj_threshold:
            continue
        x0, x1 = float(min(e["range"])), float(max(e["range"]))
        keep = e["vis"] & (ANCHORS >= x0 - 1e-6) & (ANCHORS <= x1 + 1e-6)
        if keep.sum() < 4:
            keep = (ANCHORS >= x0 - 1e-6) & (ANCHORS <= x1 + 1e-6)
        if keep.sum() < 4:
            continue
        xs, ys = ANCHORS[keep], e["y"][keep]
        coef = np.polyfit(xs, ys, 3)
        out.append({"coefficients": [float(c) for c in coef], "y_range": [float(xs.min()), float(xs.max())],
                    "boundary_type": BOUNDARY_TYPES[e["type"]], "score": float(e["score"]),
                    "anchors": {"y": [float(v) for v in e["y"]], "vis": [float(v) for v in e["vis"]]}})
    return out


def select_option(ents: list[dict], command: str) -> dict | None:
    """BF++ command masking: among the two trajectory options drop the one incompatible with the route
    command (LEFT keeps the leftmost of two distinct options, RIGHT the rightmost, STRAIGHT/LANEFOLLOW the
    one that stays nearer the current lane), then take the highest-confidence remaining option."""
    opts = [e for e in ents if e["type"] == "trajectory"]
    if not opts:
        return None
    if len(opts) == 2:
        end = [float(np.interp(30.0, ANCHORS, o["y"])) for o in opts]
        distinct = abs(end[0] - end[1]) > 1.5 and min(o["score"] for o in opts) > 0.3
        if distinct:
            left, right = (0, 1) if end[0] < end[1] else (1, 0)
            if command == "LEFT":
                opts = [opts[left]]
            elif command == "RIGHT":
                opts = [opts[right]]
            elif command in ("STRAIGHT", "LANEFOLLOW"):
                opts = [opts[int(np.argmin(np.abs(end)))]]
    return max(opts, key=lambda o: o["score"])
