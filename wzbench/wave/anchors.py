"""The 38 BF++ forward anchors over 1.5-100 m and the per-entity anchor targets (docs/bfpp.md).

Spacing is the one agents/bfpp/model.py uses (quadratic, denser near the vehicle):
x_k = 1.5 + 98.5 (0.35 t + 0.65 t^2), t = k / 37. Targets per curve: `y` (38) lateral offsets of the cubic at
the anchors (clamped to the curve's end values outside its range), `vis` (38) 1 where the anchor lies in the
curve's forward range and its ground point is seen by the camera (in the image and not occluded), `range`
[x_min, x_max].
"""
from __future__ import annotations

import numpy as np

from wzbench.wave.schema import LANE, TRAJECTORY, WORKZONE, poly_eval

N_ANCHORS = 38
ANCHOR_MIN, ANCHOR_MAX = 1.5, 100.0
_t = np.linspace(0.0, 1.0, N_ANCHORS)
ANCHORS_X = ANCHOR_MIN + (ANCHOR_MAX - ANCHOR_MIN) * (0.35 * _t + 0.65 * _t**2)
TARGET_KEYS = {LANE: "lane", WORKZONE: "workzone", TRAJECTORY: "trajectory"}


def anchor_values(coefficients, y_range) -> tuple[np.ndarray, np.ndarray]:
    """(y, in_range) at the 38 anchors; outside the range y holds the nearest end value."""
    x0, x1 = float(y_range[0]), float(y_range[1])
    xc = np.clip(ANCHORS_X, x0, x1)
    return poly_eval(coefficients, xc), (ANCHORS_X >= x0 - 1e-9) & (ANCHORS_X <= x1 + 1e-9)


def targets_from_annotation(doc: dict) -> dict:
    """BF++ targets {"lane"|"workzone"|"trajectory": {"y": (N,38), "vis": (N,38), "range": (N,2)}} (float32).

    Uses each boundary's stored `anchors` (y / vis) when present, else samples the cubic with vis = in range
    (the paper's released files carry no visibility).
    """
    out = {k: {"y": [], "vis": [], "range": []} for k in TARGET_KEYS.values()}
    for b in doc.get("boundaries", []):
        key = TARGET_KEYS.get(b.get("boundary_type"))
        if key is None:
            continue
        anc = b.get("anchors")
        if anc is not None:
            y, vis = np.asarray(anc["y"], float), np.asarray(anc["vis"], float)
        else:
            y, inr = anchor_values(b["coefficients"], b["y_range"])
            vis = inr.astype(float)
        out[key]["y"].append(y)
        out[key]["vis"].append(vis)
        out[key]["range"].append(np.asarray(b["y_range"], float))
    res = {}
    for k, v in out.items():
        res[k] = {
            "y": np.asarray(v["y"], np.float32).reshape(-1, N_ANCHORS),
            "vis": np.asarray(v["vis"], np.float32).reshape(-1, N_ANCHORS),
            "range": np.asarray(v["range"], np.float32).reshape(-1, 2),
        }
    return res
