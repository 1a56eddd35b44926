"""Overlay pictures for checking annotations by eye: the curves over the camera image and over a LiDAR
bird's-eye view (paper's colours: driving centre line red, work-zone boundary blue, lane boundary yellow).

`wzbench wave overlay DATA [--names N1,N2 | --count K] --out DIR`. Without a camera image (annotation-only
data) the left panel is left grey with the projected curves; without LiDAR the BEV shows the curves only.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from wzbench.pinhole import PinholeCamera
from wzbench.wave.schema import LANE, TRAJECTORY, WORKZONE, poly_eval

COLOURS = {TRAJECTORY: "#ff2020", WORKZONE: "#2080ff", LANE: "#ffd000"}


def _camera_from(doc: dict, shape) -> PinholeCamera:
    cam = (doc.get("metadata") or {}).get("camera")
    if cam:
        return PinholeCamera(int(cam["width"]), int(cam["height"]), float(cam["fov_deg"]), float(cam["x"]),
                             float(cam["y"]), float(cam["z"]), float(cam["pitch_deg"]))
    h, w = shape[:2] if shape is not None else (108, 192)
    return PinholeCamera(w, h)


def render_overlay(doc: dict, image: np.ndarray | None, lidar: np.ndarray | None, out_path: str | Path,
                   title: str | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cam = _camera_from(doc, None if image is None else image.shape)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12.8, 4.6), gridspec_kw={"width_ratios": [1.6, 1.0]})
    if image is None:
        image = np.full((cam.height, cam.width, 3), 90, np.uint8)
    ax0.imshow(image, extent=(0, cam.width, cam.height, 0), interpolation="nearest")
    lidar_mount = np.array([cam.x, cam.y, cam.z])
    if lidar is not None and len(lidar):
        pts = np.asarray(lidar, float)
        xy = pts[:, :2] + lidar_mount[:2]
        z = pts[:, 2] + lidar_mount[2]
        keep = (xy[:, 0] > -10) & (xy[:, 0] < 100) & (np.abs(xy[:, 1]) < 40)
        ax1.scatter(xy[keep, 1], xy[keep, 0], s=0.3, c=np.clip(z[keep], -0.2, 2.0), cmap="viridis", linewidths=0)
    for b in doc.get("boundaries", []):
        x0, x1 = b["y_range"]
        x = np.linspace(x0, x1, 80)
        y = poly_eval(b["coefficients"], x)
        col = COLOURS.get(b["boundary_type"], "white")
        u, v, d = cam.project(np.column_stack([x, y, np.zeros_like(x)]))
        ok = d > 0.5
        lw = 2.0 if b["boundary_type"] == TRAJECTORY else 1.4
        ax0.plot(np.where(ok, u, np.nan), np.where(ok, v, np.nan), color=col, lw=lw)
        ax1.plot(y, x, color=col, lw=lw)
        anc = b.get("anchors")
        if anc is not None and b["boundary_type"] == WORKZONE:
            from wzbench.wave.anchors import ANCHORS_X

            vis = np.asarray(anc["vis"], bool)
            ax1.plot(np.asarray(anc["y"])[vis], ANCHORS_X[vis], ".", color=col, ms=3)
    ax0.set_xlim(0, cam.width)
    ax0.set_ylim(cam.height, 0)
    ax0.set_axis_off()
    ax1.plot([0], [0], "k^", ms=8)
    ax1.set_xlim(-30, 30)
    ax1.set_ylim(-5, 95)
    ax1.set_aspect("equal")
    ax1.set_xlabel("y (m, right)")
    ax1.set_ylabel("x (m, forward)")
    ax1.grid(alpha=0.3)
    md = doc.get("metadata") or {}
    fig.suptitle(title or "{}  {}/{}  {}  cmd={}".format(doc.get("image_name", ""), md.get("Time"), md.get("Rain"),
                                                         md.get("Work_zone_object"), md.get("route_command")),
                 fontsize=9)
    fig.tight_layout()
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=100)
    plt.close(fig)
    return out_path


def overlay_frames(data: str | Path, names: list[str] | None, out: str | Path, count: int = 6) -> list[Path]:
    from wzbench.errors import InputError

    data = Path(data)
    ann_dir = data / "annotations"
    if not ann_dir.is_dir():
        raise InputError(str(data), "annotations", "no annotations/ directory")
    if not names:
        files = sorted(ann_dir.glob("*.json"))
        if not files:
            raise InputError(str(ann_dir), "annotations", "holds no annotation JSON files")
        step = max(1, len(files) // max(1, count))
        names = [p.stem for p in files[::step][:count]]
    paths = []
    for name in names:
        p = ann_dir / f"{name}.json"
        if not p.exists():
            raise InputError(str(p), "--names", "no such frame")
        doc = json.loads(p.read_text())
        img = None
        ip = data / "images" / doc.get("image_name", f"{name}.png")
        if ip.exists():
            from PIL import Image

            img = np.asarray(Image.open(ip).convert("RGB"))
        lid = None
        lp = data / "lidar" / f"{name}.npz"
        if lp.exists():
            with np.load(lp) as z:
                lid = z["points"]
        paths.append(render_overlay(doc, img, lid, Path(out) / f"{name}.png"))
    return paths
