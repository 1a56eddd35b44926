"""BF outputs -> annotation-schema boundaries (for the open-loop metrics) and BF++-style trajectory entities
(for the BF++ controller and `agents.bfpp.decode.select_option`).

Boundaries: slots with sigmoid(objectness) >= `obj_threshold` whose type is lane / workzone. Trajectory
options, each with its mode probability as `score`:
- integrated: slots classified as trajectories above the objectness threshold; pi_k = objectness normalised
  over those options; the most trajectory-like slot is kept when none passes (every frame has a route);
- distinct: the K decoder hypotheses with pi_k = softmax(mode logits) >= `mode_threshold`, the top one always.
"""
from __future__ import annotations

import numpy as np
import torch

from agents.bf.model import SCHEMA_TYPES, SLOT_TYPES, X_SCALE, denormalise_coefficients
from wzbench.wave.anchors import ANCHORS_X
from wzbench.wave.schema import poly_eval

MODE_THRESHOLD = 0.3


def _curve(coef_n: torch.Tensor, rng: torch.Tensor, btype: str, score: float) -> dict:
    co = denormalise_coefficients(coef_n.detach().double()).cpu().numpy()
    lo, hi = sorted(float(v) for v in rng.detach().cpu().numpy())
    lo, hi = max(0.0, lo), min(X_SCALE, hi)
    if hi - lo < 1.0:
        hi = min(X_SCALE, lo + 1.0)
    return {"coefficients": [float(v) for v in co], "y_range": [lo, hi], "boundary_type": btype,
            "score": float(score)}


def decode(out: dict, b: int, variant: str, obj_threshold: float = 0.5, mode_threshold: float = MODE_THRESHOLD
           ) -> list[dict]:
    """Annotation-schema boundaries of sample b (trajectory options carry `score` = pi_k)."""
    types = SLOT_TYPES[variant]
    obj = torch.sigmoid(out["obj"][b]).detach()
    cls = out["type"][b].detach().argmax(-1)
    res = []
    for s in range(obj.shape[0]):
        t = types[int(cls[s])]
        if t != "trajectory" and obj[s] >= obj_threshold:
            res.append(_curve(out["coef"][b, s], out["range"][b, s], SCHEMA_TYPES[t], float(obj[s])))
    if variant == "distinct":
        pi = torch.softmax(out["traj_logit"][b].detach(), -1)
        order = torch.argsort(pi, descending=True)
        keep = [int(k) for k in order if pi[k] >= mode_threshold] or [int(order[0])]
        for k in keep:
            res.append(_curve(out["traj_coef"][b, k], out["traj_range"][b, k], SCHEMA_TYPES["trajectory"],
                              float(pi[k])))
    else:
        traj = types.index("trajectory")
        p_traj = torch.softmax(out["type"][b].detach(), -1)[:, traj] * obj
        idx = [s for s in range(obj.shape[0]) if int(cls[s]) == traj and obj[s] >= obj_threshold]
        if not idx:
            idx = [int(p_traj.argmax())]
        w = obj[idx] / obj[idx].sum().clamp(min=1e-6)
        for s, wk in sorted(zip(idx, w.tolist()), key=lambda t: -t[1]):
            res.append(_curve(out["coef"][b, s], out["range"][b, s], SCHEMA_TYPES["trajectory"], wk))
    return res


def trajectory_entities(boundaries: list[dict], max_options: int = 2) -> list[dict]:
    """Trajectory options as BF++ decode entities ({"type": "trajectory", "y" at the 38 anchors, "score"}),
    the `max_options` most probable, so `agents.bfpp.decode.select_option` applies the route command."""
    opts = sorted((b for b in boundaries if b["boundary_type"] == SCHEMA_TYPES["trajectory"]),
                  key=lambda b: -b["score"])[:max_options]
    ents = []
    for k, o in enumerate(opts):
        lo, hi = o["y_range"]
        y = poly_eval(o["coefficients"], np.clip(ANCHORS_X, lo, hi))
        ents.append({"type": "trajectory", "query": 0, "option": k, "y": y,
                     "vis": (ANCHORS_X >= lo) & (ANCHORS_X <= hi), "score": float(o["score"]),
                     "range": np.array([lo, hi])})
    return ents
