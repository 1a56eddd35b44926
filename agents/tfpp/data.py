"""TF++-style imitation targets from WAVE frames, and the dataset wrapper.

Path: the frame's `driving_center_line` for its route command (all cubic pieces carrying that command, in
forward order; a single-option frame's pieces whatever their command) sampled at N_CHECKPOINTS points spaced
CHECKPOINT_SPACING m along the arc from the ego (x = 0) in the vehicle frame (x forward, y right). A checkpoint
beyond the annotated forward range is marked invalid (the loss ignores it).

Target speed, expert-like (the privileged expert drives 0.95 x the posted limit, slows for curvature at
a_lat = 2 m/s^2 and keeps clear of what is ahead). The frame's `metadata.ego.speed` is *not* a target: WAVE
replays drive a random 35-100 % of the approach speed, so copying it would teach noise. Instead
    v* = min(V_TOP, v_curve, v_obstacle)
  V_TOP = 8 m/s, the top class: every posted work-zone limit in the catalogue and the WAVE layouts is
      >= 8.94 m/s (20 mph), so 0.95 x the posted limit never binds below the top class;
  v_curve = sqrt(A_LAT / kappa_max), kappa_max the centre line's largest curvature 0-25 m ahead;
  v_obstacle = sqrt(2 A_BRAKE max(0, gap - D_STOP)), gap = forward distance from the front bumper to the
      5th percentile of obstacle returns (LiDAR points tagged device / vehicle / worker / sign, 0.2-2.5 m above
      the road) inside the swept corridor |y - path(x)| < CORRIDOR_HALF (>= 4 returns); the BF++ governor's law
      (a = 2 m/s^2, d_stop = 3 m) measured along the path instead of straight ahead. Tags are labels here only:
      the model sees the untagged points.
The speed label is two-hot over SPEED_CLASSES (linear interpolation between the neighbouring classes), so its
expectation is v* exactly; the agent drives the expected speed of the predicted distribution.
"""
from __future__ import annotations

import numpy as np
import torch

from agents.tfpp.bev import LIDAR_MOUNT, bev_grid, lidar_to_vehicle
from wzbench.api.route_plan import COMMANDS
from wzbench.wave.dataset import WaveDataset
from wzbench.wave.schema import poly_eval

N_CHECKPOINTS = 10
CHECKPOINT_SPACING = 2.5  # m along the path: checkpoints at 2.5, 5, ..., 25 m (the centre line spans 0-30 m)
SPEED_CLASSES = (0.0, 2.0, 5.0, 8.0)
V_TOP = SPEED_CLASSES[-1]
A_LAT = 2.0
A_BRAKE = 2.0
D_STOP = 3.0
CORRIDOR_HALF = 1.4
FRONT_BUMPER = 2.45
OBSTACLE_TAGS = tuple(range(5, 17))  # nine device types, vehicle, worker, sign (wzbench.sensors.semantic)
# the commands the model is conditioned on (CHANGELANE* and VOID are read as LANEFOLLOW)
MODEL_COMMANDS = ("LANEFOLLOW", "LEFT", "RIGHT", "STRAIGHT")


def command_index(name: str | int | None) -> int:
    if isinstance(name, (int, np.integer)):
        name = next((k for k, v in COMMANDS.items() if v == int(name)), "LANEFOLLOW")
    name = str(name or "LANEFOLLOW").upper()
    return MODEL_COMMANDS.index(name) if name in MODEL_COMMANDS else 0


def centre_pieces(doc: dict, command: str | None = None) -> list[dict]:
    """The driving_center_line pieces of the route command (forward order)."""
    lines = [b for b in doc.get("boundaries", []) if b.get("boundary_type") == "driving_center_line"]
    if not lines:
        return []
    command = str(command or (doc.get("metadata") or {}).get("route_command") or "LANEFOLLOW").upper()
    cmds = {str(b.get("command", "LANEFOLLOW")).upper() for b in lines}
    if len(cmds) > 1:
        chosen = [b for b in lines if str(b.get("command", "")).upper() == command]
        if not chosen:  # STRAIGHT / LANEFOLLOW are compatible; else the first option
            alt = {"STRAIGHT": "LANEFOLLOW", "LANEFOLLOW": "STRAIGHT"}.get(command)
            chosen = [b for b in lines if str(b.get("command", "")).upper() == alt] or \
                [b for b in lines if str(b.get("command", "")).upper() == sorted(cmds)[0]]
        lines = chosen
    return sorted(lines, key=lambda b: float(b["y_range"][0]))


def dense_centre(pieces: list[dict], step: float = 0.25) -> np.ndarray:
    """(M, 2) vehicle-frame points of the piecewise cubic from x = 0 (the first piece extrapolated back)."""
    if not pieces:
        return np.zeros((0, 2))
    out = []
    for i, b in enumerate(pieces):
        x0, x1 = float(b["y_range"][0]), float(b["y_range"][1])
        if i == 0:
            x0 = min(x0, 0.0)
        if i + 1 < len(pieces):
            x1 = min(x1, float(pieces[i + 1]["y_range"][0]))
        if x1 <= x0:
            continue
        xs = np.arange(x0, x1, step)
        out.append(np.column_stack([xs, poly_eval(b["coefficients"], xs)]))
    last = pieces[-1]
    x1 = float(last["y_range"][1])
    out.append(np.array([[x1, float(poly_eval(last["coefficients"], np.array([x1]))[0])]]))
    return np.vstack(out)


def path_checkpoints(pieces: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """(N_CHECKPOINTS, 2) checkpoints every CHECKPOINT_SPACING m of arc and their validity."""
    pts = dense_centre(pieces)
    ck = np.zeros((N_CHECKPOINTS, 2), np.float32)
    valid = np.zeros(N_CHECKPOINTS, np.float32)
    if len(pts) < 2:
        return ck, valid
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    want = CHECKPOINT_SPACING * np.arange(1, N_CHECKPOINTS + 1)
    ck[:, 0] = np.interp(want, s, pts[:, 0])
    ck[:, 1] = np.interp(want, s, pts[:, 1])
    valid[:] = want <= s[-1] + 1e-6
    return ck, valid


def curvature_speed(pieces: list[dict], horizon: float = 25.0) -> float:
    v = V_TOP
    for b in pieces:
        x0, x1 = max(0.0, float(b["y_range"][0])), min(horizon, float(b["y_range"][1]))
        if x1 <= x0:
            continue
        a, bb, c, _ = (float(t) for t in b["coefficients"])
        xs = np.linspace(x0, x1, 20)
        d1 = 3 * a * xs**2 + 2 * bb * xs + c
        d2 = 6 * a * xs + 2 * bb
        kap = float(np.max(np.abs(d2) / (1 + d1**2) ** 1.5))
        if kap > 1e-6:
            v = min(v, float(np.sqrt(A_LAT / kap)))
    return v


def obstacle_speed(points, tags, centre: np.ndarray, mount=LIDAR_MOUNT) -> float:
    """BF++ governor law on the obstacle returns inside the swept corridor along the path."""
    if points is None or tags is None or len(points) == 0 or len(centre) < 2:
        return V_TOP
    v = lidar_to_vehicle(points, mount)
    keep = np.isin(np.asarray(tags), OBSTACLE_TAGS) & (v[:, 2] > 0.2) & (v[:, 2] < 2.5) & (v[:, 0] > 0.0) \
        & (v[:, 0] < float(centre[-1, 0]))
    v = v[keep]
    if len(v) == 0:
        return V_TOP
    yc = np.interp(v[:, 0], centre[:, 0], centre[:, 1])
    inside = v[np.abs(v[:, 1] - yc) < CORRIDOR_HALF]
    if len(inside) < 4:
        return V_TOP
    gap = float(np.percentile(inside[:, 0], 5)) - FRONT_BUMPER
    return float(np.sqrt(2 * A_BRAKE * max(0.0, gap - D_STOP)))


def speed_target(doc: dict, points=None, tags=None, pieces: list[dict] | None = None) -> float:
    pieces = centre_pieces(doc) if pieces is None else pieces
    v = min(V_TOP, curvature_speed(pieces))
    return min(v, obstacle_speed(points, tags, dense_centre(pieces)))


def two_hot(v: float, classes=SPEED_CLASSES) -> np.ndarray:
    c = np.asarray(classes, dtype=np.float32)
    out = np.zeros(len(c), np.float32)
    v = float(np.clip(v, c[0], c[-1]))
    k = int(np.searchsorted(c, v, side="right")) - 1
    if k >= len(c) - 1:
        out[-1] = 1.0
        return out
    w = (v - c[k]) / (c[k + 1] - c[k])
    out[k], out[k + 1] = 1.0 - w, w
    return out


def frame_targets(doc: dict, points=None, tags=None) -> dict:
    pieces = centre_pieces(doc)
    ck, valid = path_checkpoints(pieces)
    v = speed_target(doc, points, tags, pieces)
    return {"path": ck, "path_valid": valid, "speed": np.float32(v), "speed_label": two_hot(v)}


class TFPPDataset(WaveDataset):
    """WaveDataset items plus `bev` (3, 128, 128) from DATA/lidar/<name>.npz, `path` (10, 2), `path_valid`
    (10,), `speed` (target m/s), `speed_label` (4,) and `cmd` (index into MODEL_COMMANDS). With
    `command_dropout` p, a single-option frame's command is replaced by LANEFOLLOW with probability p (the
    command only matters where options split)."""

    def __init__(self, *args, command_dropout: float = 0.0, seed: int = 0, **kw):
        super().__init__(*args, **kw)
        self.command_dropout = float(command_dropout)
        self.rng = np.random.default_rng(seed)

    def __getitem__(self, i: int) -> dict:
        item = super().__getitem__(i)
        doc = item["annotation"]
        lp = self.root / "lidar" / f"{item['name']}.npz"
        points = tags = None
        if lp.exists():
            with np.load(lp) as z:
                points = z["points"]
                tags = z["tags"] if "tags" in z.files else None
        item["bev"] = torch.from_numpy(bev_grid(points if points is not None else np.zeros((0, 4), np.float32)))
        t = frame_targets(doc, points, tags)
        item["path"] = torch.from_numpy(t["path"])
        item["path_valid"] = torch.from_numpy(t["path_valid"])
        item["speed"] = torch.tensor(float(t["speed"]))
        item["speed_label"] = torch.from_numpy(t["speed_label"])
        md = doc.get("metadata") or {}
        cmd = command_index(md.get("route_command"))
        n_lines = len({str(b.get("command")) for b in doc.get("boundaries", [])
                       if b.get("boundary_type") == "driving_center_line"})
        if self.command_dropout > 0 and n_lines <= 1 and self.rng.random() < self.command_dropout:
            cmd = 0
        item["cmd"] = cmd
        return item


def collate_tfpp(batch: list[dict]) -> dict:
    out = {"name": [b["name"] for b in batch], "annotation": [b["annotation"] for b in batch],
           "cmd": torch.tensor([b["cmd"] for b in batch], dtype=torch.long)}
    for key in ("image", "bev", "path", "path_valid", "speed", "speed_label"):
        out[key] = torch.stack([b[key] for b in batch])
    return out
