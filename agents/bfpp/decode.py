"""Model outputs -> curves: per-type entities with anchors, confidences, and annotation-schema cubics."""
from __future__ import annotations

import numpy as np
import torch

from agents.bfpp.model import N_TRAJ_OPTIONS, QUERIES, anchor_distances

ANCHORS = anchor_distances().numpy()
LANE_WIDTH = (2.5, 4.8)  # m: a lane pair narrower or wider than this is not the current lane
PARALLEL_TOL = 0.6  # m: the pair's width may change this much between the lookahead and twice it
SNAP_SUPPRESS_RADIUS = 25.0  # m: no lane snapping this near a detected work zone (docs/bfpp.md)
BOUNDARY_TYPES = {"lane": "lane_boundary", "workzone": "workzone_boundary", "trajectory": "driving_center_line"}


# objectness (lane, work zone) and option confidence (trajectory: which options are output as curves);
# a checkpoint may carry calibrated ones (agents/bfpp/calibrate.py)
DEFAULT_THRESHOLDS = {"lane": 0.5, "workzone": 0.5, "trajectory": 0.5}
DECODED_OUTPUTS = ("y", "vis", "obj", "range")  # the model outputs decode() reads (also the ONNX graph's)


def decode(out: dict, b: int = 0, obj_threshold: float | dict[str, float] = 0.5,
           vis_threshold: float = 0.5, merge: dict[str, float] | None = None) -> list[dict]:
    """Entities of sample b: {"type", "query", "option", "y" (38), "vis" (38 bool), "score", "range"}.

    Trajectory options are always returned (both), with their confidence as `score`; boundaries only
    above the objectness threshold (one for all types, or a {"lane": .., "workzone": ..} mapping). With
    `merge` ({type: radius m}), same-type curves drawing one boundary are fused first (:func:`merge_duplicates`)
    and the threshold applies to the fused score.
    """
    y = out["y"][b].detach().cpu().numpy()
    vis = torch.sigmoid(out["vis"][b]).detach().cpu().numpy()
    obj = torch.sigmoid(out["obj"][b]).detach().cpu().numpy()
    rng = out["range"][b].detach().cpu().numpy()
    ents = []
    for qi, (qtype, _, _) in enumerate(QUERIES):
        n_opt = N_TRAJ_OPTIONS if qtype == "trajectory" else 1
        for k in range(n_opt):
            ents.append({"type": qtype, "query": qi, "option": k, "y": y[qi, k], "vis": vis[qi, k] >= vis_threshold,
                         "score": float(obj[qi, k]), "range": rng[qi, k]})
    if merge:
        ents = merge_duplicates(ents, merge)
    return keep_above(ents, obj_threshold)


def keep_above(ents: list[dict], obj_threshold: float | dict[str, float]) -> list[dict]:
    """The trajectory options and the boundaries whose score reaches the threshold of their type (as decode)."""
    ths = obj_threshold if isinstance(obj_threshold, dict) else {t: obj_threshold for t in ("lane", "workzone")}
    return [e for e in ents if e["type"] == "trajectory" or e["score"] >= ths[e["type"]]]


def merge_duplicates(ents: list[dict], radius: dict[str, float]) -> list[dict]:
    """Fuse curves of a type in `radius` ({type: m}) that draw the same boundary: in descending score, each
    kept curve absorbs the later ones whose mean |dy| over the anchors both see (visible, in range; at least 2)
    is within the radius, and its score becomes their noisy-or 1 - prod(1 - s). The queries of one boundary
    split its confidence (two work-zone queries at 0.32 and 0.31 on the stage-7 weights), so neither passes a
    threshold alone and both count when they do. Other types pass unchanged; order: unmerged types first."""
    out = [e for e in ents if radius.get(e["type"], 0.0) <= 0.0]
    for t in sorted({e["type"] for e in ents} - {e["type"] for e in out}):
        cand = sorted((e for e in ents if e["type"] == t), key=lambda e: -e["score"])
        seen = [_in_range(e) & e["vis"] for e in cand]
        taken = [False] * len(cand)
        for i, e in enumerate(cand):
            if taken[i]:
                continue
            miss = 1.0 - e["score"]
            for j in range(i + 1, len(cand)):
                both = seen[i] & seen[j]
                if not taken[j] and both.sum() >= 2 and np.abs(e["y"][both] - cand[j]["y"][both]).mean() <= radius[t]:
                    taken[j] = True
                    miss *= 1.0 - cand[j]["score"]
            out.append({**e, "score": float(1.0 - miss)})
    return out


def _in_range(e: dict) -> np.ndarray:
    """Anchors inside entity `e`'s predicted forward range (bool, 38)."""
    x0, x1 = float(min(e["range"])), float(max(e["range"]))
    return (ANCHORS >= x0 - 1e-6) & (ANCHORS <= x1 + 1e-6)


def to_boundaries(ents: list[dict], traj_threshold: float = 0.5) -> list[dict]:
    """Annotation-schema boundaries: cubic fit y(x) over the visible anchors inside the predicted range.

    Trajectory options below `traj_threshold` are left out, except the most confident one: every frame has a
    driving centre line (the agent drives on it whatever its confidence), so one is always output."""
    out = []
    opts = [e for e in ents if e["type"] == "trajectory"]
    best = max(opts, key=lambda e: e["score"]) if opts else None
    for e in ents:
        if e["type"] == "trajectory" and e["score"] < traj_threshold and e is not best:
            continue
        in_range = _in_range(e)
        keep = e["vis"] & in_range
        if keep.sum() < 4:
            keep = in_range
        if keep.sum() < 4:
            continue
        xs, ys = ANCHORS[keep], e["y"][keep]
        coef = np.polyfit(xs, ys, 3)
        out.append({"coefficients": [float(c) for c in coef], "y_range": [float(xs.min()), float(xs.max())],
                    "boundary_type": BOUNDARY_TYPES[e["type"]], "score": float(e["score"]),
                    "anchors": {"y": [float(v) for v in e["y"]], "vis": [float(v) for v in e["vis"]]}})
    return out


BRANCH_COMMANDS = ("LEFT", "RIGHT", "STRAIGHT")


def distinct_options(ents: list[dict]) -> tuple[dict, dict] | None:
    """The two trajectory options when they are distinct branches (more than 1.5 m apart at 30 m, both
    confident above 0.3), else None."""
    opts = [e for e in ents if e["type"] == "trajectory"]
    if len(opts) != 2 or min(o["score"] for o in opts) <= 0.3:
        return None
    end = [float(np.interp(30.0, ANCHORS, o["y"])) for o in opts]
    return (opts[0], opts[1]) if abs(end[0] - end[1]) > 1.5 else None


def select_option(ents: list[dict], command: str) -> dict | None:
    """BF++ command masking: the route command (left / right / straight) drops the incompatible one of two
    distinct options (LEFT keeps the leftmost, RIGHT the rightmost, STRAIGHT the one that stays nearer the
    current lane), then the highest-confidence remaining option is taken. LANEFOLLOW masks nothing: it is
    not a choice between branches, and on a lane shift the correct option is the one that leaves the lane."""
    opts = [e for e in ents if e["type"] == "trajectory"]
    if not opts:
        return None
    pair = distinct_options(ents) if command in BRANCH_COMMANDS else None
    if pair is not None:
        end = [float(np.interp(30.0, ANCHORS, o["y"])) for o in pair]
        if command == "STRAIGHT":
            return pair[int(np.argmin(np.abs(end)))]
        return pair[int(np.argmin(end))] if command == "LEFT" else pair[int(np.argmax(end))]
    return max(opts, key=lambda o: o["score"])


def _at(e: dict, x: float) -> float | None:
    """Lateral offset of entity `e` at forward distance x, or None where x is outside its predicted range or its
    nearest anchor is not visible."""
    lo, hi = float(min(e["range"])), float(max(e["range"]))
    if not lo - 1e-6 <= x <= hi + 1e-6 or not bool(e["vis"][int(np.argmin(np.abs(ANCHORS - x)))]):
        return None
    return float(np.interp(x, ANCHORS, e["y"]))


def lane_pair(ents: list[dict], x: float, width: tuple[float, float] = LANE_WIDTH,
              parallel_tol: float = PARALLEL_TOL) -> list[tuple[float, float]] | None:
    """The current lane's boundaries at forward distances x and 2x, [(left, right), (left, right)] (left y < 0,
    right y > 0: the nearest detected lane boundary on each side), when they form a consistent adjacent pair:
    both visible at both distances, a lane width apart, the width changing by at most `parallel_tol` m. None
    otherwise."""
    pair = []
    for d in (x, 2.0 * x):
        ys = [v for v in (_at(e, d) for e in ents if e["type"] == "lane") if v is not None]
        left = max((v for v in ys if v < 0.0), default=None)
        right = min((v for v in ys if v > 0.0), default=None)
        if left is None or right is None or not width[0] <= right - left <= width[1]:
            return None
        pair.append((left, right))
    (l0, r0), (l1, r1) = pair
    return pair if abs((r1 - l1) - (r0 - l0)) <= parallel_tol else None


def work_zone_within(ents: list[dict], radius: float) -> bool:
    """A detected work-zone boundary (objectness above the decoding threshold) has a visible anchor within
    `radius` m of the ego (ego-frame distance)."""
    for e in ents:
        if e["type"] != "workzone":
            continue
        keep = e["vis"] & _in_range(e)
        if keep.any() and float(np.hypot(ANCHORS[keep], e["y"][keep]).min()) <= radius:
            return True
    return False


def reference_offset(ents: list[dict], option: dict | None, lookahead: float,
                     work_zone_radius: float = SNAP_SUPPRESS_RADIUS) -> tuple[float, bool]:
    """The controller's aim-point offset y_aim at `lookahead` and whether lane snapping set it.

    Lane snapping (docs/bfpp.md): when the predicted left and right lane boundaries form a consistent adjacent
    pair, the reference is their midpoint, except within `work_zone_radius` m of a detected work zone. Our
    reading of "consistent": the pair of :func:`lane_pair`, with the selected option inside it at the lookahead
    and at twice it (an option that leaves the lane, an exit, a fork branch or a lane change, is followed, not
    snapped back)."""
    if option is None:
        return 0.0, False
    y_opt = [float(np.interp(d, ANCHORS, option["y"])) for d in (lookahead, 2.0 * lookahead)]
    pair = lane_pair(ents, lookahead)
    if pair is None or not all(l < y < r for y, (l, r) in zip(y_opt, pair)) or work_zone_within(ents, work_zone_radius):
        return y_opt[0], False
    return 0.5 * (pair[0][0] + pair[0][1]), True
