"""The complete BF objective (Supplementary S1.3):

    L_BF = L_coeff + L_range + L_type + L_curve + L_obj + L_FP + L_FN + lambda_traj L_traj

Hungarian assignment (scipy's linear_sum_assignment) on a cost of semantic compatibility (1 - predicted
probability of the annotated type) and geometric similarity (L1 between normalised cubic coefficients, L1
between forward ranges, mean lateral distance of the curves sampled over the annotated range).

Trajectory assignment is restricted to trajectory sets, so an option never competes with a lane or work-zone
boundary: in BF-DistinctPlanner annotated trajectories match only the K decoder hypotheses and boundaries only
the slots; in BF-IntegratedPlanner the slots are split before matching into a trajectory set (the slots most
likely to be trajectories: the ones classified as trajectories, at least as many as annotated options and at
most two more) and a boundary set (the rest); annotated options match within the first, boundaries within
the second.

Matched pairs: Smooth-L1 on normalised coefficients (L_coeff; targets clipped to +-COEF_CLIP) and on the range in units of 10 m (L_range),
cross-entropy on the type (L_type), Smooth-L1 on the lateral offsets of both curves at 16 points spread over
the annotated range (L_curve, metres). L_obj: BCE with logits, matched slots 1, others 0 (mean over slots).
L_FP = sum of sigmoid(obj) over unmatched slots, L_FN = sum of (1 - sigmoid(obj)) over matched slots plus the
annotations left unmatched (more annotations than slots), both per annotation. L_traj (distinct only): the
same coefficient / range / curve terms on matched hypotheses plus the cross-entropy of the mode
probabilities against the uniform distribution over matched hypotheses (unsupported hypotheses are pushed to
low pi_k).

Targets per sample (``targets_from_annotation``): {"boundary": {"coef" (N, 4) schema coefficients, "range"
(N, 2), "type" (N,) 0 lane / 1 workzone}, "trajectory": {"coef" (M, 4), "range" (M, 2)}}.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment

from agents.bf.model import SLOT_TYPES, X_SCALE, eval_normalised, normalise_coefficients

WEIGHTS = {"coeff": 1.0, "range": 1.0, "type": 1.0, "curve": 2.0, "obj": 2.0, "fp": 0.5, "fn": 0.5}
LAMBDA_TRAJ = 1.0
COST = {"type": 1.0, "coeff": 1.0, "range": 1.0, "curve": 0.5}
N_CURVE_POINTS = 16
TRAJ_SET_EXTRA = 2
# normalised coefficients of far, short curves reach 1e3 (the monomial basis about x = 0 is ill-conditioned
# there; 1 % of curves exceed 20): their coefficient targets are clipped, the curve term carries their geometry
COEF_CLIP = 20.0
_BOUNDARY_TYPES = {"lane_boundary": 0, "workzone_boundary": 1}


def targets_from_annotation(doc: dict) -> dict:
    bc, br, bt, tc, tr = [], [], [], [], []
    for b in doc.get("boundaries", []):
        ty = b.get("boundary_type")
        if ty in _BOUNDARY_TYPES:
            bc.append(b["coefficients"])
            br.append(b["y_range"])
            bt.append(_BOUNDARY_TYPES[ty])
        elif ty == "driving_center_line":
            tc.append(b["coefficients"])
            tr.append(b["y_range"])

    def t(v, shape):
        return torch.tensor(np.asarray(v, np.float32).reshape(shape))

    return {"boundary": {"coef": t(bc, (-1, 4)), "range": t(br, (-1, 2)), "type": torch.tensor(bt, dtype=torch.long)},
            "trajectory": {"coef": t(tc, (-1, 4)), "range": t(tr, (-1, 2))}}


def _sample_x(rng: torch.Tensor, n: int = N_CURVE_POINTS) -> torch.Tensor:
    lo, hi = rng.min(-1, keepdim=True).values, rng.max(-1, keepdim=True).values
    return lo + (hi - lo) * torch.linspace(0.0, 1.0, n, device=rng.device)


def curve_distance(pred_cn: torch.Tensor, gt_cn: torch.Tensor, gt_range: torch.Tensor) -> torch.Tensor:
    """(P, 4) x (G, 4) normalised coefficients -> (P, G) mean |dy| (m) over the annotated ranges."""
    x = _sample_x(gt_range)  # (G, S)
    yg = eval_normalised(gt_cn, x)  # (G, S)
    yp = eval_normalised(pred_cn[:, None, :].expand(-1, len(gt_cn), -1), x[None].expand(len(pred_cn), -1, -1))
    return (yp - yg[None]).abs().mean(-1)


def match_cost(pred_cn, pred_range, gt_cn, gt_range, type_prob=None, gt_type=None) -> torch.Tensor:
    """(P, G) matching cost: semantic compatibility + geometric similarity (detached inputs)."""
    c = COST["coeff"] * torch.cdist(pred_cn, gt_cn.clamp(-COEF_CLIP, COEF_CLIP), p=1)
    c = c + COST["range"] * torch.cdist(pred_range / 10.0, gt_range / 10.0, p=1)
    c = c + COST["curve"] * curve_distance(pred_cn, gt_cn, gt_range)
    if type_prob is not None:
        c = c + COST["type"] * (1.0 - type_prob[:, gt_type])
    return c


def hungarian(cost: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    if cost.numel() == 0:
        return np.zeros(0, int), np.zeros(0, int)
    cost = torch.nan_to_num(cost, nan=1e6, posinf=1e6)
    return linear_sum_assignment(cost.detach().cpu().numpy())


def trajectory_set(type_logits: torch.Tensor, n_gt: int) -> np.ndarray:
    """Integrated variant: slot indices forming the predicted trajectory set (see module doc)."""
    p = torch.softmax(type_logits.detach(), -1)
    traj = SLOT_TYPES["integrated"].index("trajectory")
    n_cls = int((p.argmax(-1) == traj).sum())
    n = min(len(p), max(n_gt, min(n_cls, n_gt + TRAJ_SET_EXTRA)))
    order = torch.argsort(p[:, traj], descending=True)
    return np.sort(order[:n].cpu().numpy())


def match_sample(out: dict, b: int, tgt: dict, variant: str) -> dict:
    """Assignment of one sample: {"boundary": (slot idx, gt idx), "trajectory": (pred idx, gt idx),
    "trajectory_source": "slots" | "decoder", "trajectory_set": slot idx (integrated) or None}."""
    probs = torch.softmax(out["type"][b].detach(), -1)
    coef, rng = out["coef"][b].detach(), out["range"][b].detach()
    gb, gt = tgt["boundary"], tgt["trajectory"]
    n_slots = coef.shape[0]
    if variant == "integrated":
        tset = trajectory_set(out["type"][b], len(gt["coef"]))
        bset = np.setdiff1d(np.arange(n_slots), tset)
    else:
        tset, bset = None, np.arange(n_slots)
    res = {"trajectory_set": tset, "trajectory_source": "slots" if variant == "integrated" else "decoder"}
    # boundaries within the boundary set
    if len(gb["coef"]) and len(bset):
        bi = torch.as_tensor(bset)
        c = match_cost(coef[bi], rng[bi], normalise_coefficients(gb["coef"]), gb["range"], probs[bi], gb["type"])
        r, g = hungarian(c)
        res["boundary"] = (bset[r], g)
    else:
        res["boundary"] = (np.zeros(0, int), np.zeros(0, int))
    # trajectories within the trajectory set
    if len(gt["coef"]):
        if variant == "integrated":
            ti = torch.as_tensor(tset)
            c = match_cost(coef[ti], rng[ti], normalise_coefficients(gt["coef"]), gt["range"])
            r, g = hungarian(c)
            res["trajectory"] = (tset[r], g)
        else:
            c = match_cost(out["traj_coef"][b].detach(), out["traj_range"][b].detach(),
                           normalise_coefficients(gt["coef"]), gt["range"])
            res["trajectory"] = hungarian(c)
    else:
        res["trajectory"] = (np.zeros(0, int), np.zeros(0, int))
    return res


def _geometry(pred_cn, pred_rng, gt_coef, gt_rng) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Sums over matched pairs of the coefficient, range and curve terms."""
    gcn = normalise_coefficients(gt_coef)
    l_coef = F.smooth_l1_loss(pred_cn, gcn.clamp(-COEF_CLIP, COEF_CLIP), beta=0.1, reduction="none").sum(-1).sum()
    l_rng = F.smooth_l1_loss(pred_rng / 10.0, gt_rng / 10.0, beta=0.5, reduction="none").sum(-1).sum()
    x = _sample_x(gt_rng)
    l_curve = F.smooth_l1_loss(eval_normalised(pred_cn, x), eval_normalised(gcn, x), beta=0.5,
                               reduction="none").mean(-1).sum()
    return l_coef, l_rng, l_curve


def bf_loss(out: dict, targets: list[dict], variant: str, lambda_traj: float = LAMBDA_TRAJ
            ) -> tuple[torch.Tensor, dict[str, float]]:
    """Weighted BF objective over a batch and its terms as floats (weighted) for logging."""
    zero = out["coef"].new_zeros(())
    keys = list(WEIGHTS) + (["traj"] if variant == "distinct" else [])
    terms = {k: zero for k in keys}
    traj_cls = SLOT_TYPES["integrated"].index("trajectory")
    n_gt_total = 0
    for b, tgt in enumerate(targets):
        m = match_sample(out, b, tgt, variant)
        gb, gt = tgt["boundary"], tgt["trajectory"]
        n_gt = len(gb["coef"]) + (len(gt["coef"]) if variant == "integrated" else 0)
        n_gt_total += n_gt
        obj = out["obj"][b]
        obj_t = torch.zeros_like(obj)
        pairs = [(m["boundary"], gb["coef"], gb["range"], gb["type"])]
        if variant == "integrated":
            pairs.append((m["trajectory"], gt["coef"], gt["range"],
                          torch.full((len(gt["coef"]),), traj_cls, dtype=torch.long)))
        n_matched = 0
        for (rows, cols), gcoef, grng, gtype in pairs:
            if not len(rows):
                continue
            r, c = torch.as_tensor(rows, dtype=torch.long), torch.as_tensor(cols, dtype=torch.long)
            obj_t[r] = 1.0
            n_matched += len(rows)
            lc, lr, lcu = _geometry(out["coef"][b, r], out["range"][b, r], gcoef[c], grng[c])
            terms["coeff"] = terms["coeff"] + lc
            terms["range"] = terms["range"] + lr
            terms["curve"] = terms["curve"] + lcu
            terms["type"] = terms["type"] + F.cross_entropy(out["type"][b, r], gtype[c], reduction="sum")
        p = torch.sigmoid(obj)
        terms["obj"] = terms["obj"] + F.binary_cross_entropy_with_logits(obj, obj_t, reduction="mean")
        terms["fp"] = terms["fp"] + (p * (1 - obj_t)).sum()
        terms["fn"] = terms["fn"] + ((1 - p) * obj_t).sum() + float(n_gt - n_matched)
        if variant == "distinct" and len(gt["coef"]):
            rows, cols = m["trajectory"]
            r, c = torch.as_tensor(rows, dtype=torch.long), torch.as_tensor(cols, dtype=torch.long)
            lc, lr, lcu = _geometry(out["traj_coef"][b, r], out["traj_range"][b, r], gt["coef"][c], gt["range"][c])
            target = torch.zeros_like(out["traj_logit"][b])
            target[r] = 1.0 / len(rows)
            mode = -(target * F.log_softmax(out["traj_logit"][b], -1)).sum()
            n_t = len(rows)
            terms["traj"] = terms["traj"] + (WEIGHTS["coeff"] * lc + WEIGHTS["range"] * lr
                                             + WEIGHTS["curve"] * lcu) / n_t + mode
    nb = max(1, len(targets))
    norm = max(1, n_gt_total)
    total = zero
    logged = {}
    for k in keys:
        if k == "traj":
            v = lambda_traj * terms[k] / nb
        elif k == "obj":
            v = WEIGHTS[k] * terms[k] / nb
        else:
            v = WEIGHTS[k] * terms[k] / norm
        total = total + v
        logged[k] = float(v.detach())
    logged["total"] = float(total.detach())
    return total, logged
