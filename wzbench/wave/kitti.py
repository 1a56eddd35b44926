"""The real-data path: KITTI-format frames (the layout of the paper's WorkZone3D-derived real subset).

Layout (``ROOT/`` or ``ROOT/training/``)::

    image_2/<id>.png          front RGB camera
    velodyne/<id>.bin         float32 (N, 4) x y z intensity, KITTI velodyne frame (x forward, y LEFT, z up)
    velodyne_<k>/<id>.bin     optional further LiDAR units, merged into one cloud by the reader
    calib/<id>.txt            KITTI calibration: P0..P3 (3x4), R0_rect (3x3), Tr_velo_to_cam (3x4),
                              Tr_imu_to_velo (3x4); optional Tr_velo_<k>_to_cam for velodyne_<k>/ and the
                              wzbench extension Tr_velo_to_ego (3x4: velodyne -> vehicle frame x fwd, y right,
                              z up from the ground; without it the velodyne origin is taken 1.7 m above ground)
    annotations/<id>.json     the paper's annotation JSON (schema of wzbench.wave.schema, vehicle frame);
                              metadata.workzone_scenario_number names the capture scenario (1..4 in the real
                              data) used by leave-one-scenario-out
    scenarios.json            (export only) scenario number -> source layout

A point p in velodyne coordinates projects to the image as  uvw = P2 @ [R0_rect @ Tr_velo_to_cam @ [p; 1]; 1],
(u, v) = uvw[:2] / uvw[2].

`export_kitti` writes any dataset of `wzbench wave generate` in this layout (our LiDAR frame is x forward,
y right, z up at the mount (1.6, 0, 1.7), so velodyne = (x, -y, z); the camera is the WAVE pinhole of the
annotation's ``metadata.camera``). `KittiDataset` reads the layout back with the items of
`wzbench.wave.dataset.WaveDataset` (image, targets, command, name, annotation) plus ``calib`` (P2 scaled to
the requested resolution, R0_rect, Tr_velo_to_cam, Tr_velo_to_ego), ``scenario``, and on request
``points`` (the merged cloud) and ``raster`` (BF++ LiDAR raster projected through P2 / Tr_velo_to_cam:
depth/60, (height above ground + 1)/4, z-buffered hit mask).
"""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import torch

from wzbench.errors import InputError
from wzbench.pinhole import PinholeCamera
from wzbench.scenarios.model import COMMANDS
from wzbench.wave.anchors import targets_from_annotation
from wzbench.wave.dataset import IMAGENET_MEAN, IMAGENET_STD, _load_rgb, hash_split

LIDAR_MOUNT = (1.6, 0.0, 1.7)  # our LiDAR frame: x forward, y right, z up, level, at this vehicle position
DEFAULT_VELO_HEIGHT = 1.7
# our sensor frame (x fwd, y right, z up) <-> KITTI velodyne (x fwd, y left, z up)
OURS_TO_VELO = np.diag([1.0, -1.0, 1.0])


# ----------------------------------------------------------------------------------------- calibration
def _h(m: np.ndarray) -> np.ndarray:
    """3x4 -> 4x4 homogeneous."""
    out = np.eye(4)
    out[:3, :] = np.asarray(m, float).reshape(3, 4)
    return out


def calib_for_camera(cam: PinholeCamera, lidar_mount=LIDAR_MOUNT) -> dict[str, np.ndarray]:
    """KITTI calibration of the WAVE camera and LiDAR: P2, R0_rect, Tr_velo_to_cam, Tr_velo_to_ego."""
    f, r, u = cam.axes()  # camera forward / right / up in the vehicle frame
    velo_to_veh = OURS_TO_VELO  # rotation velodyne -> vehicle (its own inverse)
    # camera frame (x right, y down, z forward) from the vehicle frame
    r_cam_veh = np.stack([r, -u, f])
    r_cam_velo = r_cam_veh @ velo_to_veh
    cam_pos = np.array([cam.x, cam.y, cam.z])
    lid_pos = np.asarray(lidar_mount, float)
    t = r_cam_veh @ (lid_pos - cam_pos)  # the velodyne origin in camera coordinates
    p2 = np.array([[cam.fx, 0.0, cam.cx, 0.0], [0.0, cam.fx, cam.cy, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return {"P2": p2, "R0_rect": np.eye(3), "Tr_velo_to_cam": np.hstack([r_cam_velo, t[:, None]]),
            "Tr_velo_to_ego": np.hstack([velo_to_veh, lid_pos[:, None]])}


def write_calib(path: Path, calib: dict[str, np.ndarray]) -> None:
    p2 = calib["P2"]
    lines = [f"P{i}: " + " ".join(f"{v:.12e}" for v in p2.reshape(-1)) for i in range(4)]
    lines.append("R0_rect: " + " ".join(f"{v:.12e}" for v in calib["R0_rect"].reshape(-1)))
    for key, val in calib.items():
        if key.startswith("Tr_"):
            lines.append(f"{key}: " + " ".join(f"{v:.12e}" for v in np.asarray(val).reshape(-1)))
    if "Tr_imu_to_velo" not in calib:
        lines.append("Tr_imu_to_velo: " + " ".join(f"{v:.12e}" for v in np.eye(3, 4).reshape(-1)))
    path.write_text("\n".join(lines) + "\n")


def read_calib(path: str | Path) -> dict[str, np.ndarray]:
    """KITTI calib text -> arrays (P* and Tr_* 3x4, R0_rect 3x3; R_rect / R0 accepted as aliases)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(str(path), "calib", f"cannot read ({exc})") from None
    out: dict[str, np.ndarray] = {}
    for line in text.splitlines():
        if ":" not in line:
            continue
        key, _, vals = line.partition(":")
        try:
            arr = np.array([float(v) for v in vals.split()], float)
        except ValueError:
            raise InputError(str(path), key.strip(), "non-numeric calibration values") from None
        key = key.strip()
        if key in ("R0_rect", "R_rect", "R0"):
            out["R0_rect"] = arr.reshape(3, 3)
        elif arr.size == 12:
            out[key] = arr.reshape(3, 4)
    for need in ("P2", "Tr_velo_to_cam"):
        if need not in out:
            raise InputError(str(path), need, "missing from the calibration file")
    out.setdefault("R0_rect", np.eye(3))
    return out


def scale_calib(calib: dict, sx: float, sy: float) -> dict:
    """Calibration for the image resized by (sx, sy): P2's first row scaled by sx, second by sy."""
    c = {k: np.array(v, float) for k, v in calib.items()}
    c["P2"][0] *= sx
    c["P2"][1] *= sy
    return c


def velo_to_cam(points: np.ndarray, calib: dict) -> np.ndarray:
    """(N, >=3) velodyne -> (N, 3) rectified camera coordinates."""
    p = np.asarray(points, float)[:, :3]
    cam = p @ calib["Tr_velo_to_cam"][:, :3].T + calib["Tr_velo_to_cam"][:, 3]
    return cam @ calib["R0_rect"].T


def project_velo(points: np.ndarray, calib: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, >=3) velodyne points -> u, v (pixels) and depth (camera z, m) through R0_rect, Tr_velo_to_cam, P2."""
    cam = velo_to_cam(points, calib)
    uvw = cam @ calib["P2"][:, :3].T + calib["P2"][:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = uvw[:, 0] / uvw[:, 2], uvw[:, 1] / uvw[:, 2]
    return u, v, cam[:, 2]


def velo_to_ego(points: np.ndarray, calib: dict) -> np.ndarray:
    p = np.asarray(points, float)[:, :3]
    if "Tr_velo_to_ego" in calib:
        t = calib["Tr_velo_to_ego"]
        return p @ t[:, :3].T + t[:, 3]
    return (p @ OURS_TO_VELO) + np.array([0.0, 0.0, DEFAULT_VELO_HEIGHT])


def raster_from_calib(points: np.ndarray, calib: dict, width: int, height: int) -> np.ndarray:
    """(H, W, 3) float32 BF++ raster of a velodyne cloud: depth clip(z,0,60)/60, height clip((h+1)/4,0,1)
    (h above ground, vehicle frame), hit; z-buffered (nearest point per pixel)."""
    out = np.zeros((height, width, 3), np.float32)
    if len(points) == 0:
        return out
    u, v, z = project_velo(points, calib)
    h = velo_to_ego(points, calib)[:, 2]
    ok = (z > 0.1) & np.isfinite(u) & np.isfinite(v)
    c, r = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    ok &= (c >= 0) & (c < width) & (r >= 0) & (r < height)
    if not ok.any():
        return out
    pix, zz, hh = r[ok] * width + c[ok], z[ok], h[ok]
    order = np.lexsort((zz, pix))
    pix, zz, hh = pix[order], zz[order], hh[order]
    first = np.concatenate([[True], pix[1:] != pix[:-1]])
    flat = out.reshape(-1, 3)
    flat[pix[first], 0] = np.clip(zz[first], 0, 60) / 60.0
    flat[pix[first], 1] = np.clip((hh[first] + 1.0) / 4.0, 0, 1)
    flat[pix[first], 2] = 1.0
    return out


# ---------------------------------------------------------------------------------------------- export
def _camera_of(doc: dict, image_size: tuple[int, int] | None) -> PinholeCamera:
    md = (doc.get("metadata") or {}).get("camera") or {}
    w = int(md.get("width", image_size[0] if image_size else 192))
    h = int(md.get("height", image_size[1] if image_size else 108))
    return PinholeCamera(width=w, height=h, fov_deg=float(md.get("fov_deg", 90.0)), x=float(md.get("x", 1.6)),
                         y=float(md.get("y", 0.0)), z=float(md.get("z", 1.7)),
                         pitch_deg=float(md.get("pitch_deg", -15.0)))


def _strip_anchors(doc: dict) -> dict:
    d = json.loads(json.dumps(doc))
    for b in d.get("boundaries", []):
        b.pop("anchors", None)
    d.get("metadata", {}).pop("anchors", None)
    return d


def export_kitti(src: str | Path, out: str | Path, names: list[str] | None = None, split: str | None = None,
                 limit: int | None = None, keep_anchors: bool = False, scenario_key: str = "layout_id") -> dict:
    """Write frames of a `wzbench wave generate` dataset in the KITTI layout; returns a small manifest.

    Frames get 6-digit ids in name order; annotations keep the paper's JSON (with `source_name`, and
    `workzone_scenario_number` renumbered 1..S over the distinct values of metadata[`scenario_key`], the
    mapping in scenarios.json). Without `keep_anchors` the 38-anchor targets are dropped (the real files
    carry none, so readers fall back to "visible = inside the range").
    """
    from wzbench.wave.dataset import WaveDataset

    src, out = Path(src), Path(out)
    ds = WaveDataset(src, split=split, names=names, require_images=False)
    sel = ds.names if limit is None else ds.names[: max(0, int(limit))]
    for sub in ("image_2", "velodyne", "calib", "annotations"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    docs = [json.loads((ds.ann_dir / f"{n}.json").read_text()) for n in sel]

    def scen(d):
        md = d.get("metadata") or {}
        return str(md.get(scenario_key, md.get("workzone_scenario_number", "0")))

    scen_ids = {s: i + 1 for i, s in enumerate(sorted({scen(d) for d in docs}))}
    n_points = 0
    for i, (name, doc) in enumerate(zip(sel, docs)):
        fid = f"{i:06d}"
        img = src / "images" / doc.get("image_name", f"{name}.png")
        if not img.exists():
            raise InputError(str(img), "image", f"missing image for {name} (export needs camera frames)")
        size = None
        from PIL import Image

        with Image.open(img) as im:
            size = im.size
            if img.suffix.lower() == ".png":
                shutil.copyfile(img, out / "image_2" / f"{fid}.png")
            else:
                im.convert("RGB").save(out / "image_2" / f"{fid}.png")
        cam = _camera_of(doc, size)
        if (cam.width, cam.height) != tuple(size):
            cam = PinholeCamera(width=size[0], height=size[1], fov_deg=cam.fov_deg, x=cam.x, y=cam.y, z=cam.z,
                                pitch_deg=cam.pitch_deg)
        write_calib(out / "calib" / f"{fid}.txt", calib_for_camera(cam))
        lp = src / "lidar" / f"{name}.npz"
        pts = np.load(lp)["points"].astype(np.float32) if lp.exists() else np.zeros((0, 4), np.float32)
        velo = pts.copy()
        velo[:, :3] = pts[:, :3] @ OURS_TO_VELO.T
        velo.astype("<f4").tofile(out / "velodyne" / f"{fid}.bin")
        n_points += len(velo)
        d = json.loads(json.dumps(doc)) if keep_anchors else _strip_anchors(doc)
        d["image_name"] = f"{fid}.png"
        md = d.setdefault("metadata", {})
        md["source_name"] = name
        md["source_scenario"] = scen(doc)
        md["workzone_scenario_number"] = scen_ids[scen(doc)]
        (out / "annotations" / f"{fid}.json").write_text(json.dumps(d))
    (out / "scenarios.json").write_text(json.dumps({str(v): k for k, v in scen_ids.items()}, indent=1))
    return {"frames": len(sel), "scenarios": len(scen_ids), "points": n_points, "out": str(out)}


# ---------------------------------------------------------------------------------------------- reading
def kitti_root(root: str | Path) -> Path | None:
    """The folder holding image_2/ + calib/ (ROOT or ROOT/training), or None when it is not KITTI."""
    root = Path(root)
    for cand in (root, root / "training"):
        if (cand / "image_2").is_dir() and (cand / "calib").is_dir():
            return cand
    return None


def scenario_number(doc: dict) -> int | str:
    v = (doc.get("metadata") or {}).get("workzone_scenario_number")
    try:
        return int(v)
    except (TypeError, ValueError):
        return str(v)


def read_points(path: Path) -> np.ndarray:
    if not path.exists():
        return np.zeros((0, 4), np.float32)
    a = np.fromfile(path, dtype="<f4")
    if a.size % 4:
        raise InputError(str(path), "velodyne", f"{a.size} floats is not a multiple of 4 (x y z i)")
    return a.reshape(-1, 4)


def merged_points(root: Path, fid: str, calib: dict) -> np.ndarray:
    """velodyne/<fid>.bin plus every velodyne_<k>/<fid>.bin, the extra units carried into the primary
    velodyne frame through their Tr_velo_<k>_to_cam (identity when the calib has none)."""
    clouds = [read_points(root / "velodyne" / f"{fid}.bin")]
    inv = np.linalg.inv(_h(calib["Tr_velo_to_cam"]))
    for d in sorted(root.glob("velodyne_*")):
        k = d.name[len("velodyne_"):]
        pts = read_points(d / f"{fid}.bin")
        if not len(pts):
            continue
        tr = calib.get(f"Tr_velo_{k}_to_cam")
        if tr is not None:
            m = inv @ _h(tr)
            pts = pts.copy()
            pts[:, :3] = pts[:, :3] @ m[:3, :3].T + m[:3, 3]
        clouds.append(pts)
    return np.concatenate(clouds).astype(np.float32)


class KittiDataset(torch.utils.data.Dataset):
    """KITTI-layout frames with WaveDataset-style items.

    Selection: `holdout` = scenario number N with `split="train"` (every other scenario) or `split="test"`
    / `"val"` (scenario N only): leave-one-scenario-out; without `holdout`, `split="train"|"val"` is the
    fixed 90/10 hash split of WaveDataset and `split=None` every frame. `scenarios` restricts to a set.
    """

    def __init__(self, root: str | Path, split: str | None = None, resolution: tuple[int, int] | None = None,
                 raster: bool = False, normalize: bool = False, names: list[str] | None = None,
                 holdout: int | str | None = None, points: bool = False, scenarios=None):
        r = kitti_root(root)
        if r is None:
            raise InputError(str(root), "layout", "not a KITTI-format folder (expected image_2/ and calib/)")
        self.root = r
        self.ann_dir = r / "annotations"
        if not self.ann_dir.is_dir():
            raise InputError(str(r), "annotations", "no annotations/ directory with the paper's JSON labels")
        self.resolution = None if resolution is None else (int(resolution[0]), int(resolution[1]))
        self.raster, self.normalize, self.points = raster, normalize, points
        all_names = sorted(p.stem for p in self.ann_dir.glob("*.json")) if names is None else list(names)
        self._scen = {n: scenario_number(json.loads((self.ann_dir / f"{n}.json").read_text())) for n in all_names}
        if scenarios is not None:
            keep = {self._norm(s) for s in scenarios}
            all_names = [n for n in all_names if self._scen[n] in keep]
        if holdout is not None:
            h = self._norm(holdout)
            if h not in set(self._scen.values()):
                raise InputError("--holdout-scenario", str(holdout),
                                 f"no such scenario (have: {', '.join(map(str, sorted(set(self._scen.values()), key=str)))})")
            if split == "train":
                all_names = [n for n in all_names if self._scen[n] != h]
            elif split in ("val", "test"):
                all_names = [n for n in all_names if self._scen[n] == h]
            elif split is not None:
                raise InputError("split", split, "with a held-out scenario use train / val / test")
        elif split is not None:
            if split not in ("train", "val"):
                raise InputError("split", split, "KITTI data without a held-out scenario has only train / val")
            all_names = [n for n in all_names if hash_split(n) == split]
        self.names = all_names
        if not self.names:
            raise InputError(str(r), "split", f"no frames for split {split!r} (holdout {holdout!r})")

    @staticmethod
    def _norm(s):
        try:
            return int(s)
        except (TypeError, ValueError):
            return str(s)

    @property
    def scenarios(self) -> list:
        return sorted({self._scen[n] for n in self.names}, key=str)

    def __len__(self) -> int:
        return len(self.names)

    def annotation(self, i: int) -> dict:
        return json.loads((self.ann_dir / f"{self.names[i]}.json").read_text())

    def calib(self, i: int, size: tuple[int, int] | None = None) -> dict:
        """Calibration of frame i, P2 scaled from the stored image size to `size` (W, H)."""
        from PIL import Image

        name = self.names[i]
        cal = read_calib(self.root / "calib" / f"{name}.txt")
        if size is not None:
            with Image.open(self._image_path(name, self.annotation(i))) as im:
                w0, h0 = im.size
            cal = scale_calib(cal, size[0] / w0, size[1] / h0)
        return cal

    def _image_path(self, name: str, doc: dict) -> Path:
        p = self.root / "image_2" / doc.get("image_name", f"{name}.png")
        if not p.exists():
            for ext in (".png", ".jpg", ".jpeg"):
                q = self.root / "image_2" / f"{name}{ext}"
                if q.exists():
                    return q
        return p

    def __getitem__(self, i: int) -> dict:
        from PIL import Image

        name = self.names[i]
        doc = self.annotation(i)
        md = doc.get("metadata") or {}
        ip = self._image_path(name, doc)
        if not ip.exists():
            raise InputError(str(ip), "image", "missing image_2 frame for annotation " + name)
        with Image.open(ip) as im:
            w0, h0 = im.size
        rgb = _load_rgb(ip, self.resolution)
        h, w = rgb.shape[:2]
        img = torch.from_numpy(rgb.copy()).permute(2, 0, 1).float().div_(255.0)
        if self.normalize:
            img = (img - torch.tensor(IMAGENET_MEAN)[:, None, None]) / torch.tensor(IMAGENET_STD)[:, None, None]
        cal = scale_calib(read_calib(self.root / "calib" / f"{name}.txt"), w / w0, h / h0)
        item: dict = {"name": name, "annotation": doc, "image": img, "scenario": self._scen[name],
                      "calib": {k: torch.as_tensor(v, dtype=torch.float32) for k, v in cal.items()}}
        if self.raster or self.points:
            pts = merged_points(self.root, name, cal)
            if self.points:
                item["points"] = torch.from_numpy(pts)
            if self.raster:
                item["raster"] = torch.from_numpy(raster_from_calib(pts, cal, w, h)).permute(2, 0, 1).contiguous()
        item["targets"] = {k: {kk: torch.from_numpy(vv) for kk, vv in v.items()}
                           for k, v in targets_from_annotation(doc).items()}
        item["command"] = int(COMMANDS.get(str(md.get("route_command", "VOID")).upper(), -1))
        return item


def camera_pose_from_calib(calib: dict) -> dict:
    """Camera position (vehicle frame) and pitch (deg) implied by Tr_velo_to_cam and Tr_velo_to_ego."""
    cam_to_velo = np.linalg.inv(_h(calib["Tr_velo_to_cam"]))
    pos_velo = cam_to_velo[:3, 3]
    fwd_velo = cam_to_velo[:3, :3] @ np.array([0.0, 0.0, 1.0])
    e = calib.get("Tr_velo_to_ego")
    if e is None:
        e = np.hstack([OURS_TO_VELO, np.array([[0.0], [0.0], [DEFAULT_VELO_HEIGHT]])])
    pos = e[:, :3] @ pos_velo + e[:, 3]
    fwd = e[:, :3] @ fwd_velo
    return {"x": float(pos[0]), "y": float(pos[1]), "z": float(pos[2]),
            "pitch_deg": float(math.degrees(math.atan2(fwd[2], math.hypot(fwd[0], fwd[1]))))}
