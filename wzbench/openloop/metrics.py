"""Open-loop metrics of the paper (docs/dataset.md), on annotations in the paper's schema.

Boundary matching: each pair of curves (prediction, annotation) is sampled at ``n_samples`` (50) points over
their overlapping forward range; the cost is the mean 3-D point distance (points (x, y(x), 0); curves with no
overlap never match). Greedy one-to-one matching in ascending cost at tau in {0.1, 0.3, 0.5} m, within each
entity type (lane / work zone / trajectory never exchange). TP = matched pair, FP = unmatched prediction,
FN = unmatched annotation; P, R, F1 per type and overall (micro sums over the types). MAE / RMSE of the
matched pair costs at 0.5 m (MAE = mean cost, RMSE = sqrt(mean cost^2)). The type confusion matrix matches
across types (type-agnostic greedy matching at 0.5 m) and counts (annotated type, predicted type) pairs, with
``none`` for unmatched annotations / predictions.

Trajectory options: annotated options T*_1..M (``driving_center_line``), predictions (T_k, pi_k) with
pi_k = ``score`` (1.0 when absent). d(T_k, T*_j) is the same mean point distance. Coverage@tau = |M_tau| / M
and option precision@tau = |M_tau| / K (micro over frames; they equal the trajectory row's R and P);
minADE = mean_j min_k d (oracle diagnostic); top-1 ADE: argmax pi; route-selected ADE: argmax pi among the
options compatible with the frame's route command (metadata ``route_command``; all options when none is
compatible), each compared with the command-compatible annotation (the nearest of them when several);
mode-count accuracy: single-option frames correct when K == 1, multi-option frames when K == M. ADEs are
averaged over the frames where they are defined (K >= 1 and an overlap exists).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wzbench.wave.schema import BOUNDARY_TYPES, TRAJECTORY, poly_eval

THRESHOLDS = (0.1, 0.3, 0.5)
PRIMARY = 0.5
N_SAMPLES = 50
STRAIGHT_LIKE = {"STRAIGHT", "LANEFOLLOW", "VOID"}


def command_compatible(route_command: str | None, option_command: str | None) -> bool:
    """Whether an option serving `option_command` may be taken under `route_command` (None = anything)."""
    if route_command is None or option_command is None:
        return True
    a, b = str(route_command).upper(), str(option_command).upper()
    return a == b or (a in STRAIGHT_LIKE and b in STRAIGHT_LIKE)


def _arrays(curves: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    co = np.array([c["coefficients"] for c in curves], dtype=float).reshape(-1, 4)
    rg = np.array([c["y_range"] for c in curves], dtype=float).reshape(-1, 2)
    return co, rg


def cost_matrix(preds: list[dict], gts: list[dict], n_samples: int = N_SAMPLES,
                anchors: np.ndarray | None = None) -> np.ndarray:
    """(K, M) mean point distance between predicted and annotated curves; inf where ranges do not overlap.

    With `anchors` (e.g. the 38 BF++ anchors) the curves are compared at the anchors inside the overlap
    instead of at `n_samples` evenly spaced points.
    """
    K, M = len(preds), len(gts)
    out = np.full((K, M), np.inf)
    if K == 0 or M == 0:
        return out
    pc, pr = _arrays(preds)
    gc, gr = _arrays(gts)
    lo = np.maximum(pr[:, None, 0], gr[None, :, 0])
    hi = np.minimum(pr[:, None, 1], gr[None, :, 1])
    ok = hi > lo
    if anchors is None:
        t = np.linspace(0.0, 1.0, n_samples)
        x = lo[..., None] + (hi - lo)[..., None] * t  # (K, M, S)
        w = np.ones_like(x)
    else:
        x = np.broadcast_to(np.asarray(anchors, float), (K, M, len(anchors)))
        w = ((x >= lo[..., None] - 1e-9) & (x <= hi[..., None] + 1e-9)).astype(float)
        ok &= w.sum(axis=2) > 0
    def ev(c):  # c (N, 4) broadcast to (K, M, S) along the right axis
        return ((c[..., 0, None] * x + c[..., 1, None]) * x + c[..., 2, None]) * x + c[..., 3, None]
    yp = ev(pc[:, None, :])
    yg = ev(gc[None, :, :])
    # 3-D points (x, y, 0) at the same forward positions: the distance is |dy|
    d = np.abs(yp - yg)
    mean = (d * w).sum(axis=2) / np.maximum(w.sum(axis=2), 1)
    out[ok] = mean[ok]
    return out


def greedy_match(cost: np.ndarray, tau: float) -> list[tuple[int, int, float]]:
    """One-to-one pairs (pred, gt, cost) with cost <= tau, taken in ascending cost (ties: row-major order)."""
    if cost.size == 0:
        return []
    flat = cost.ravel()
    order = np.argsort(flat, kind="stable")
    used_p, used_g, pairs = set(), set(), []
    ncol = cost.shape[1]
    for idx in order:
        c = flat[idx]
        if not c <= tau:
            break
        i, j = divmod(int(idx), ncol)
        if i in used_p or j in used_g:
            continue
        used_p.add(i)
        used_g.add(j)
        pairs.append((i, j, float(c)))
    return pairs


def prf(tp: int, fp: int, fn: int) -> dict:
    p = tp / (tp + fp) if tp + fp else 0.0
    r = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * p * r / (p + r) if p + r else 0.0
    if tp + fp + fn == 0:  # nothing annotated, nothing predicted: perfect by convention
        p = r = f1 = 1.0
    return {"tp": tp, "fp": fp, "fn": fn, "precision": p, "recall": r, "f1": f1}


@dataclass
class _Counts:
    tp: int = 0
    fp: int = 0
    fn: int = 0
    costs: list = field(default_factory=list)


@dataclass
class _Traj:
    matched: dict = field(default_factory=lambda: {t: 0 for t in THRESHOLDS})
    n_gt: int = 0
    n_pred: int = 0
    min_ade: list = field(default_factory=list)
    top1: list = field(default_factory=list)
    route: list = field(default_factory=list)
    top1_single: list = field(default_factory=list)
    top1_multi: list = field(default_factory=list)
    min_single: list = field(default_factory=list)
    min_multi: list = field(default_factory=list)
    route_single: list = field(default_factory=list)
    route_multi: list = field(default_factory=list)
    modes: dict = field(default_factory=lambda: {"single": [0, 0], "multi": [0, 0]})  # correct, frames


class OpenLoopEvaluator:
    """Accumulates frames (pred_doc, gt_doc) and reports the metrics; `add` is cheap, `summary` final."""

    def __init__(self, thresholds=THRESHOLDS, n_samples: int = N_SAMPLES, anchors=None, score_threshold: float = 0.0):
        self.thresholds = tuple(float(t) for t in thresholds)
        self.n_samples = n_samples
        self.anchors = None if anchors is None else np.asarray(anchors, float)
        self.score_threshold = float(score_threshold)
        self.counts = {(ty, t): _Counts() for ty in BOUNDARY_TYPES for t in self.thresholds}
        names = list(BOUNDARY_TYPES) + ["none"]
        self.confusion = {g: {p: 0 for p in names} for g in names}
        self.traj = _Traj(matched={t: 0 for t in self.thresholds})
        self.frames = 0

    def _cost(self, preds, gts):
        return cost_matrix(preds, gts, self.n_samples, self.anchors)

    def add(self, pred_doc: dict | None, gt_doc: dict) -> None:
        self.frames += 1
        preds = [] if pred_doc is None else [b for b in pred_doc.get("boundaries", [])
                                             if float(b.get("score", 1.0)) >= self.score_threshold]
        gts = list(gt_doc.get("boundaries", []))
        by_p = {ty: [b for b in preds if b.get("boundary_type") == ty] for ty in BOUNDARY_TYPES}
        by_g = {ty: [b for b in gts if b.get("boundary_type") == ty] for ty in BOUNDARY_TYPES}
        for ty in BOUNDARY_TYPES:
            cost = self._cost(by_p[ty], by_g[ty])
            for t in self.thresholds:
                pairs = greedy_match(cost, t)
                c = self.counts[(ty, t)]
                c.tp += len(pairs)
                c.fp += len(by_p[ty]) - len(pairs)
                c.fn += len(by_g[ty]) - len(pairs)
                c.costs.extend(p[2] for p in pairs)
        # type confusion: type-agnostic matching at the primary threshold
        p_all = [b for b in preds if b.get("boundary_type") in BOUNDARY_TYPES]
        g_all = [b for b in gts if b.get("boundary_type") in BOUNDARY_TYPES]
        pairs = greedy_match(self._cost(p_all, g_all), PRIMARY)
        mp, mg = {i for i, _, _ in pairs}, {j for _, j, _ in pairs}
        for i, j, _ in pairs:
            self.confusion[g_all[j]["boundary_type"]][p_all[i]["boundary_type"]] += 1
        for j, g in enumerate(g_all):
            if j not in mg:
                self.confusion[g["boundary_type"]]["none"] += 1
        for i, p in enumerate(p_all):
            if i not in mp:
                self.confusion["none"][p["boundary_type"]] += 1
        self._add_traj(by_p[TRAJECTORY], by_g[TRAJECTORY], (gt_doc.get("metadata") or {}).get("route_command"))

    def _add_traj(self, preds, gts, command) -> None:
        M, K = len(gts), len(preds)
        if M == 0:
            return
        tr = self.traj
        tr.n_gt += M
        tr.n_pred += K
        kind = "single" if M == 1 else "multi"
        tr.modes[kind][1] += 1
        tr.modes[kind][0] += int(K == M)
        d = self._cost(preds, gts)
        for t in self.thresholds:
            tr.matched[t] += len(greedy_match(d, t))
        if K == 0:
            return
        mins = d.min(axis=0)
        if np.all(np.isfinite(mins)):
            v = float(mins.mean())
            tr.min_ade.append(v)
            (tr.min_single if M == 1 else tr.min_multi).append(v)
        scores = np.array([float(p.get("score", 1.0)) for p in preds])
        target = [j for j, g in enumerate(gts) if command_compatible(command, g.get("command"))] or list(range(M))
        k_top = int(np.argmax(scores))
        cand = [k for k, p in enumerate(preds) if command_compatible(command, p.get("command"))] or list(range(K))
        k_route = cand[int(np.argmax(scores[cand]))]
        for k, full, part in ((k_top, tr.top1, tr.top1_single if M == 1 else tr.top1_multi),
                              (k_route, tr.route, tr.route_single if M == 1 else tr.route_multi)):
            v = float(d[k, target].min())
            if np.isfinite(v):
                full.append(v)
                part.append(v)

    def summary(self) -> dict:
        per_type: dict = {}
        for ty in BOUNDARY_TYPES:
            per_type[ty] = {}
            for t in self.thresholds:
                c = self.counts[(ty, t)]
                per_type[ty][f"{t:g}"] = prf(c.tp, c.fp, c.fn)
        overall = {}
        for t in self.thresholds:
            cs = [self.counts[(ty, t)] for ty in BOUNDARY_TYPES]
            overall[f"{t:g}"] = prf(sum(c.tp for c in cs), sum(c.fp for c in cs), sum(c.fn for c in cs))
        loc = {}
        if PRIMARY in self.thresholds:
            for name, tys in [(ty, [ty]) for ty in BOUNDARY_TYPES] + [("overall", list(BOUNDARY_TYPES))]:
                costs = np.array([v for ty in tys for v in self.counts[(ty, PRIMARY)].costs], float)
                loc[name] = {"n": int(len(costs)),
                             "mae": float(costs.mean()) if len(costs) else None,
                             "rmse": float(np.sqrt((costs**2).mean())) if len(costs) else None}
        tr = self.traj

        def mean(v):
            return float(np.mean(v)) if v else None

        traj = {
            "annotated_options": tr.n_gt, "predicted_options": tr.n_pred,
            "coverage": {f"{t:g}": (tr.matched[t] / tr.n_gt if tr.n_gt else None) for t in self.thresholds},
            "option_precision": {f"{t:g}": (tr.matched[t] / tr.n_pred if tr.n_pred else None)
                                 for t in self.thresholds},
            "min_ade": mean(tr.min_ade), "top1_ade": mean(tr.top1), "route_ade": mean(tr.route),
            "single": {"frames": tr.modes["single"][1], "min_ade": mean(tr.min_single),
                       "top1_ade": mean(tr.top1_single), "route_ade": mean(tr.route_single),
                       "mode_count_accuracy": (tr.modes["single"][0] / tr.modes["single"][1]
                                               if tr.modes["single"][1] else None)},
            "multi": {"frames": tr.modes["multi"][1], "min_ade": mean(tr.min_multi),
                      "top1_ade": mean(tr.top1_multi), "route_ade": mean(tr.route_multi),
                      "mode_count_accuracy": (tr.modes["multi"][0] / tr.modes["multi"][1]
                                              if tr.modes["multi"][1] else None)},
        }
        return {"frames": self.frames, "thresholds": list(self.thresholds), "primary": PRIMARY,
                "samples": "anchors" if self.anchors is not None else self.n_samples,
                "per_type": per_type, "overall": overall, "localization": loc,
                "confusion": self.confusion, "trajectory": traj}


def evaluate_frames(pairs, **kw) -> dict:
    """Metrics over an iterable of (pred_doc or None, gt_doc)."""
    ev = OpenLoopEvaluator(**kw)
    for p, g in pairs:
        ev.add(p, g)
    return ev.summary()


def format_table(summary: dict) -> str:
    ths = [f"{t:g}" for t in summary["thresholds"]]
    head = ["type"] + [f"{m}@{t}" for t in ths for m in ("P", "R", "F1")] + ["MAE@0.5", "RMSE@0.5"]
    rows = []
    names = {"lane_boundary": "Lane", "workzone_boundary": "WorkZone", "driving_center_line": "Trajectory"}
    loc = summary.get("localization", {})

    def fmt(v):
        return "-" if v is None else f"{v:.3f}"

    for key, label, src in [(ty, names[ty], summary["per_type"][ty]) for ty in names] + \
                           [("overall", "Overall", summary["overall"])]:
        row = [label]
        for t in ths:
            row += [fmt(src[t]["precision"]), fmt(src[t]["recall"]), fmt(src[t]["f1"])]
        lo = loc.get(key, {})
        row += [fmt(lo.get("mae")), fmt(lo.get("rmse"))]
        rows.append(row)
    widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in [head] + rows]
    tr = summary["trajectory"]
    lines.append("")
    lines.append("trajectory options: annotated={} predicted={} minADE={} top1ADE={} routeADE={}".format(
        tr["annotated_options"], tr["predicted_options"], fmt(tr["min_ade"]), fmt(tr["top1_ade"]),
        fmt(tr["route_ade"])))
    lines.append("  coverage " + " ".join(f"@{t}={fmt(tr['coverage'][t])}" for t in ths) +
                 "  option precision " + " ".join(f"@{t}={fmt(tr['option_precision'][t])}" for t in ths))
    lines.append("  mode-count accuracy single={} ({} frames) multi={} ({} frames)".format(
        fmt(tr["single"]["mode_count_accuracy"]), tr["single"]["frames"],
        fmt(tr["multi"]["mode_count_accuracy"]), tr["multi"]["frames"]))
    conf = summary["confusion"]
    cols = list(conf)
    lines.append("")
    lines.append("type confusion @0.5 (rows annotated, columns predicted):")
    lines.append("  " + " ".join(f"{c[:10]:>10}" for c in [""] + cols))
    for g in cols:
        lines.append("  " + f"{g[:10]:>10} " + " ".join(f"{conf[g][p]:>10}" for p in cols))
    return "\n".join(lines)
