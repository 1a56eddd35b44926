"""BF++ loss: Hungarian matching within each entity type on masked mean anchor distance, then
L = 5 L_point (x2.5 on work-zone curves) + L_vis + 2 L_obj + 0.5 L_range + L_ref  (docs/bfpp.md).
The objectness target of a matched query is 1 (the paper's) or, optionally, a quality score of its match
(lane and work-zone curves). Optionally (`match_objectness` w > 0, lane and work-zone curves) the matching
cost is DETR's: distance (m) - w * objectness, so of two queries drawing the same curve the more confident
one is matched, consistently; with the distance alone the match falls on either, the other is taught 0, and
the two split the confidence (measured on the stage-7 work-zone queries: top score 0.32, runner-up 0.31).

Targets, one dict per sample: for each type in ("lane", "workzone", "trajectory") a dict with
`y` (N, 38) lateral offsets, `vis` (N, 38) visibility in {0, 1} and `range` (N, 2) forward range in metres.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment

from agents.bfpp.model import N_TRAJ_OPTIONS, QUERIES, RANGE_SCALE

TYPE_QUERIES = {t: [i for i, (qt, _, _) in enumerate(QUERIES) if qt == t] for t in ("lane", "workzone")}
WEIGHTS = {"point": 5.0, "vis": 1.0, "obj": 2.0, "range": 0.5, "ref": 1.0}
WZ_POINT_FACTOR = 2.5


def masked_distance(pred_y: torch.Tensor, gt_y: torch.Tensor, gt_vis: torch.Tensor) -> torch.Tensor:
    """(P, 38) x (G, 38) -> (P, G) mean |dy| over the anchors visible in each ground-truth curve."""
    diff = (pred_y[:, None, :] - gt_y[None, :, :]).abs()
    w = gt_vis[None, :, :]
    return (diff * w).sum(-1) / w.sum(-1).clamp(min=1.0)


def _type_predictions(out: dict, b: int, t: str):
    if t == "trajectory":
        sl = (b, 0, slice(0, N_TRAJ_OPTIONS))
        return (out["y"][sl], out["y0"][sl], [st[sl] for st in out["y_stages"]], out["vis"][sl], out["obj"][sl],
                out["range"][sl])
    idx = TYPE_QUERIES[t]
    sl = (b, idx, 0)
    return (out["y"][sl], out["y0"][sl], [st[sl] for st in out["y_stages"]], out["vis"][sl], out["obj"][sl],
            out["range"][sl])


def match(pred_y: torch.Tensor, gt: dict, with_cost: bool = False, obj_logits: torch.Tensor | None = None,
          obj_weight: float = 0.0):
    """Hungarian matching on masked mean anchor distance, minus `obj_weight` x sigmoid(`obj_logits`) per query
    when given: (rows, cols), plus the matched pairs' distances (m) when `with_cost`."""
    if len(gt["y"]) == 0:
        empty = np.zeros(0, int)
        return (empty, empty, np.zeros(0)) if with_cost else (empty, empty)
    dist = masked_distance(pred_y.detach(), gt["y"], gt["vis"]).cpu().numpy()
    cost = dist
    if obj_weight and obj_logits is not None:
        cost = dist - obj_weight * torch.sigmoid(obj_logits.detach()).cpu().numpy()[:, None]
    rows, cols = linear_sum_assignment(cost)
    return (rows, cols, dist[rows, cols]) if with_cost else (rows, cols)


OBJECTNESS_TARGETS = ("binary", "quality")
QUALITY_TAU = 0.5  # m: the open-loop F1 threshold; a matched curve this far off gets objectness target 0.5


def objectness_target(cost: np.ndarray, mode: str, entity: str = "lane") -> np.ndarray:
    """Target objectness of the matched queries of one entity type: 1 (`binary`, the paper's) or, with
    `quality`, 2^-(cost / 0.5 m)^2 for lane and work-zone curves (the curve's chance of counting at F1@0.5, so
    that the score ranks good curves above poor ones). Trajectory options keep 1 in both modes: their
    confidence picks the option the car follows."""
    if mode == "binary" or (mode == "quality" and entity == "trajectory"):
        return np.ones(len(cost))
    if mode == "quality":
        return np.exp2(-(np.asarray(cost, dtype=np.float64) / QUALITY_TAU) ** 2)
    raise ValueError(f"objectness target must be one of {OBJECTNESS_TARGETS}, not {mode!r}")


def bfpp_loss(out: dict, targets: list[dict], objectness: str = "binary",
              match_objectness: float = 0.0) -> tuple[torch.Tensor, dict[str, float]]:
    """Weighted BF++ objective over a batch; also returns the weighted terms (as floats) for logging.
    `objectness`: the matched queries' objectness target (:func:`objectness_target`); `match_objectness`: the
    weight of objectness in the lane / work-zone matching cost (0: distance only, the paper's)."""
    terms = {k: out["y"].new_zeros(()) for k in WEIGHTS}
    n_batch = len(targets)
    for b, tgt in enumerate(targets):
        for t in ("lane", "workzone", "trajectory"):
            y, y0, stages, vis, obj, rng = _type_predictions(out, b, t)
            gt = tgt[t]
            rows, cols, cost = match(y, gt, with_cost=True, obj_logits=obj,
                                     obj_weight=match_objectness if t != "trajectory" else 0.0)
            obj_target = torch.zeros_like(obj)
            if len(rows):
                r = torch.as_tensor(rows, dtype=torch.long)
                c = torch.as_tensor(cols, dtype=torch.long)
                obj_target[r] = torch.as_tensor(objectness_target(cost, objectness, t), dtype=obj.dtype)
                gy, gv, gr = gt["y"][c], gt["vis"][c], gt["range"][c]
                norm = gv.sum(-1).clamp(min=1.0)
                factor = WZ_POINT_FACTOR if t == "workzone" else 1.0

                def point(pred):
                    return factor * ((F.smooth_l1_loss(pred[r], gy, reduction="none", beta=0.5) * gv).sum(-1)
                                     / norm).sum()

                terms["point"] = terms["point"] + point(y0)
                terms["ref"] = terms["ref"] + sum(point(s) for s in stages) / max(1, len(stages))
                terms["vis"] = terms["vis"] + F.binary_cross_entropy_with_logits(vis[r], gv, reduction="none").mean(-1).sum()
                terms["range"] = terms["range"] + (F.l1_loss(rng[r], gr, reduction="none") / RANGE_SCALE).sum(-1).sum()
            terms["obj"] = terms["obj"] + F.binary_cross_entropy_with_logits(obj, obj_target, reduction="sum")
    total = out["y"].new_zeros(())
    logged = {}
    for k, w in WEIGHTS.items():
        v = w * terms[k] / n_batch
        total = total + v
        logged[k] = float(v.detach())
    logged["total"] = float(total.detach())
    return total, logged
