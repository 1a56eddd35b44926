"""KITTI-format real-data path: export of a small generated sample, read-back, calibration, projection of
LiDAR points onto the right pixels, merged clouds, leave-one-scenario-out selection and the CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest

import torch  # noqa: E402  (a hard dependency: never skip)

from wzbench.pinhole import PinholeCamera  # noqa: E402
from wzbench.wave.kitti import (KittiDataset, calib_for_camera, camera_pose_from_calib, export_kitti,  # noqa: E402
                                kitti_root, project_velo, raster_from_calib, read_calib, write_calib)

W, H = 96, 54
CAM = PinholeCamera(width=W, height=H)
# vehicle-frame test points: ground points and two posts
POINTS_VEH = np.array([[6.0, 0.0, 0.0], [10.0, -2.0, 0.0], [15.0, 3.0, 0.0], [25.0, 1.5, 0.8], [8.0, -1.2, 1.2]])


def frame(name, layout, k):
    bs = [{"coefficients": [0, 0, 0, -1.75 + 3.5 * i], "y_range": [0.0, 70.0], "boundary_type": "lane_boundary",
           "anchors": {"y": [0.0] * 38, "vis": [1.0] * 38}} for i in range(2)]
    bs.append({"coefficients": [0, 1e-3, 0.01 * k, 0.0], "y_range": [0.0, 30.0], "boundary_type": "driving_center_line"})
    md = {"frame_id": k, "workzone_scenario_number": layout, "Time": "day", "Rain": "no_rain",
          "Work_zone_object": "drum", "layout_id": layout, "route_command": "LEFT", "camera": CAM.to_dict()}
    return {"image_name": f"{name}.png", "metadata": md, "boundaries": bs, "total_boundaries": len(bs)}


@pytest.fixture()
def wave_dir(tmp_path):
    """A generated-layout sample: images with bright pixels exactly where the test points project."""
    from PIL import Image

    root = tmp_path / "wave"
    for sub in ("images", "annotations", "lidar"):
        (root / sub).mkdir(parents=True)
    u, v, _ = CAM.project(POINTS_VEH)
    for i in range(6):
        name = f"town01_x_{i:03d}"
        layout = "town01_a" if i < 4 else "town01_b"
        img = np.zeros((H, W, 3), np.uint8)
        img[np.floor(v).astype(int), np.floor(u).astype(int)] = 255
        Image.fromarray(img).save(root / "images" / f"{name}.png")
        (root / "annotations" / f"{name}.json").write_text(json.dumps(frame(name, layout, i)))
        # our LiDAR frame: x forward, y right, z up at the mount (1.6, 0, 1.7)
        pts = np.hstack([POINTS_VEH - np.array([1.6, 0.0, 1.7]), np.full((len(POINTS_VEH), 1), 0.5)])
        np.savez(root / "lidar" / f"{name}.npz", points=pts.astype(np.float32),
                 tags=np.zeros(len(pts), np.uint8))
    return root


def test_calibration_text_round_trip(tmp_path):
    cal = calib_for_camera(CAM)
    write_calib(tmp_path / "c.txt", cal)
    back = read_calib(tmp_path / "c.txt")
    for k in ("P2", "R0_rect", "Tr_velo_to_cam", "Tr_velo_to_ego"):
        assert np.allclose(back[k], cal[k])
    assert np.allclose(back["P2"][:, :3], [[CAM.fx, 0, CAM.cx], [0, CAM.fx, CAM.cy], [0, 0, 1]])
    pose = camera_pose_from_calib(back)
    assert pose["x"] == pytest.approx(1.6) and pose["z"] == pytest.approx(1.7)
    assert pose["pitch_deg"] == pytest.approx(-15.0)


def test_export_and_read_back(wave_dir, tmp_path):
    out = tmp_path / "kitti"
    m = export_kitti(wave_dir, out)
    assert m["frames"] == 6 and m["scenarios"] == 2
    assert kitti_root(out) == out
    assert sorted(p.name for p in (out / "velodyne").iterdir())[0] == "000000.bin"
    raw = np.fromfile(out / "velodyne" / "000000.bin", dtype="<f4").reshape(-1, 4)
    # KITTI velodyne: y to the left
    assert np.allclose(raw[:, 1], -(POINTS_VEH[:, 1] - 0.0), atol=1e-5)
    doc = json.loads((out / "annotations" / "000000.json").read_text())
    assert doc["image_name"] == "000000.png" and doc["metadata"]["workzone_scenario_number"] == 1
    assert doc["metadata"]["source_name"] == "town01_x_000" and "anchors" not in doc["boundaries"][0]
    assert json.loads((out / "scenarios.json").read_text()) == {"1": "town01_a", "2": "town01_b"}
    ds = KittiDataset(out, resolution=(192, 108), points=True, raster=True)
    it = ds[0]
    assert it["image"].shape == (3, 108, 192) and it["raster"].shape == (3, 108, 192)
    assert it["points"].shape == (len(POINTS_VEH), 4) and it["scenario"] == 1 and it["command"] >= 0
    assert it["targets"]["lane"]["y"].shape == (2, 38) and it["targets"]["trajectory"]["range"].tolist() == [[0.0, 30.0]]
    # P2 scaled with the image (x2)
    assert float(it["calib"]["P2"][0, 0]) == pytest.approx(2 * CAM.fx)
    from wzbench.wave.dataset import collate

    assert collate([ds[0], ds[1]])["image"].shape == (2, 3, 108, 192)


def test_projected_lidar_points_land_on_the_right_pixels(wave_dir, tmp_path):
    out = tmp_path / "kitti"
    export_kitti(wave_dir, out)
    ds = KittiDataset(out, points=True)  # native resolution
    it = ds[2]
    cal = {k: v.numpy().astype(float) for k, v in it["calib"].items()}
    u, v, z = project_velo(it["points"].numpy(), cal)
    uu, vv, zz = CAM.project(POINTS_VEH)
    assert np.allclose(u, uu, atol=1e-3) and np.allclose(v, vv, atol=1e-3) and np.allclose(z, zz, atol=1e-4)
    img = it["image"].numpy()
    assert np.all(img[:, np.floor(v).astype(int), np.floor(u).astype(int)] > 0.99)  # the bright pixels
    r = raster_from_calib(it["points"].numpy(), cal, W, H)
    assert r[..., 2].sum() == len(POINTS_VEH)
    hits = r[np.floor(v).astype(int), np.floor(u).astype(int)]
    assert np.allclose(hits[:, 0], zz / 60.0, atol=1e-5)
    assert np.allclose(hits[:, 1], (POINTS_VEH[:, 2] + 1) / 4, atol=1e-5)


def test_raster_matches_the_simulators_lidar_raster(wave_dir, tmp_path):
    from wzbench.sensors.lidar import lidar_raster

    out = tmp_path / "kitti"
    export_kitti(wave_dir, out)
    it = KittiDataset(out, points=True)[0]
    cal = {k: v.numpy().astype(float) for k, v in it["calib"].items()}
    ours = np.hstack([POINTS_VEH - np.array([1.6, 0.0, 1.7]), np.zeros((len(POINTS_VEH), 1))])
    ref = lidar_raster(ours, (1.6, 0.0, 1.7, 0.0, 0.0, 0.0), (1.6, 0.0, 1.7, 0.0, -15.0, 0.0), W, H, 90.0)
    mine = raster_from_calib(it["points"].numpy(), cal, W, H)
    assert np.array_equal(ref[..., 2], mine[..., 2]) and np.allclose(ref, mine, atol=1e-5)


def test_merged_clouds_from_several_units(wave_dir, tmp_path):
    out = tmp_path / "kitti"
    export_kitti(wave_dir, out)
    cal = read_calib(out / "calib" / "000000.txt")
    # a second unit mounted 0.5 m higher: its points are the primary ones 0.5 m lower, mapped back by its Tr
    (out / "velodyne_1").mkdir()
    pts = np.fromfile(out / "velodyne" / "000000.bin", dtype="<f4").reshape(-1, 4).copy()
    pts2 = pts.copy()
    pts2[:, 2] -= 0.5
    pts2.astype("<f4").tofile(out / "velodyne_1" / "000000.bin")
    tr1 = cal["Tr_velo_to_cam"].copy()
    tr1[:, 3] += cal["Tr_velo_to_cam"][:, :3] @ np.array([0.0, 0.0, 0.5])
    cal["Tr_velo_1_to_cam"] = tr1
    write_calib(out / "calib" / "000000.txt", cal)
    it = KittiDataset(out, points=True)[0]
    merged = it["points"].numpy()
    assert merged.shape == (2 * len(pts), 4)
    assert np.allclose(merged[len(pts):, :3], pts[:, :3], atol=1e-4)


def test_leave_one_scenario_out(wave_dir, tmp_path):
    from agents.bf.train import make_datasets

    out = tmp_path / "kitti"
    export_kitti(wave_dir, out)
    tr = KittiDataset(out, "train", holdout=2)
    te = KittiDataset(out, "test", holdout=2)
    assert len(tr) == 4 and len(te) == 2 and tr.scenarios == [1] and te.scenarios == [2]
    assert not set(tr.names) & set(te.names)
    a, b = make_datasets(str(out), (64, 32), holdout=1)
    assert len(a) == 2 and len(b) == 4
    from wzbench.errors import InputError

    with pytest.raises(InputError):
        KittiDataset(out, "train", holdout=7)


def test_finetune_schedule_backbone_at_a_tenth(wave_dir, tmp_path):
    from agents.bf.model import BF, make_config
    from agents.bf.train import backbone_of, make_optimizer

    m = BF(make_config("tiny", "distinct", embed_dim=8, heads=(1, 1, 1, 1), d_model=32, ffn=64, adapter_dim=8,
                       attn_heads=2))
    opt = make_optimizer(m, 1e-4, 0.1)
    lrs = [g["lr"] for g in opt.param_groups]
    assert lrs == [pytest.approx(1e-5), pytest.approx(1e-4)]
    n_bb = sum(p.numel() for p in backbone_of(m).parameters())
    assert sum(p.numel() for p in opt.param_groups[0]["params"]) == n_bb


def test_export_cli(wave_dir, tmp_path, capsys):
    from wzbench.cli import main

    rc = main(["wave", "export-kitti", str(wave_dir), "--out", str(tmp_path / "k"), "--limit", "3"])
    assert rc in (0, None)
    assert "frames=3" in capsys.readouterr().out
    assert len(list((tmp_path / "k" / "calib").glob("*.txt"))) == 3
