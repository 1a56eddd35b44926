"""The PyTorch Dataset reads our frames and the paper's released layout (images/ + annotations/)."""
from __future__ import annotations

import json

import numpy as np
import pytest

import torch  # noqa: E402  (a hard dependency: never skip)

from wzbench.wave.anchors import N_ANCHORS  # noqa: E402
from wzbench.wave.dataset import WaveDataset, collate, hash_split  # noqa: E402


def paper_frame(name, n_lanes=2, traj=1):
    bs = [{"coefficients": [0, 0, 0, -1.75 + 3.5 * i], "y_range": [0.0, 70.0], "boundary_type": "lane_boundary"}
          for i in range(n_lanes)]
    bs += [{"coefficients": [0, 1e-3, 0.01, 0.0], "y_range": [0.0, 30.0], "boundary_type": "driving_center_line"}
           for _ in range(traj)]
    bs.append({"coefficients": [0, 0, 0.05, 3.0], "y_range": [10.0, 90.0], "boundary_type": "workzone_boundary"})
    return {"image_name": f"{name}.png", "metadata": {"frame_id": 1, "workzone_scenario_number": "s1",
                                                      "Time": "night", "Rain": "heavy_rain",
                                                      "Work_zone_object": "drum"},
            "boundaries": bs, "total_boundaries": len(bs)}


@pytest.fixture()
def paper_dir(tmp_path):
    from PIL import Image

    (tmp_path / "images").mkdir()
    (tmp_path / "annotations").mkdir()
    for i in range(12):
        name = f"frame_{i:05d}"
        Image.fromarray(np.full((54, 96, 3), i * 10, np.uint8)).save(tmp_path / "images" / f"{name}.png")
        (tmp_path / "annotations" / f"{name}.json").write_text(json.dumps(paper_frame(name, traj=1 + i % 2)))
    return tmp_path


def test_reads_the_papers_layout(paper_dir):
    ds = WaveDataset(paper_dir, resolution=(192, 108))
    assert len(ds) == 12
    it = ds[3]
    assert it["image"].shape == (3, 108, 192) and it["image"].dtype == torch.float32
    assert float(it["image"].max()) <= 1.0
    t = it["targets"]
    assert t["lane"]["y"].shape == (2, N_ANCHORS) and t["trajectory"]["y"].shape == (2, N_ANCHORS)
    assert t["workzone"]["range"].tolist() == [[10.0, 90.0]]
    # visibility falls back to "inside the forward range"
    assert t["trajectory"]["vis"][0].sum() < N_ANCHORS and t["lane"]["vis"][0, 0] == 1
    assert it["command"] == -1
    batch = collate([ds[0], ds[1], ds[2]])
    assert batch["image"].shape == (3, 3, 108, 192) and len(batch["targets"]) == 3
    tr = WaveDataset(paper_dir, split="train")
    assert tr.names == [n for n in ds.names if hash_split(n) == "train"] and len(tr) >= 1


def test_reads_our_frames_with_splits(tmp_path):
    from wzbench.wave.generate import GenConfig, generate

    cfg = GenConfig(towns=("town10",), layouts_per_town=1, replays=1, sensors=False)
    generate(cfg, tmp_path, limit=4, workers=1, progress=False)
    ds = WaveDataset(tmp_path, split="train", require_images=False)
    assert len(ds) == 4
    it = ds[0]
    assert "image" not in it and it["command"] in (3, 4)  # STRAIGHT / LANEFOLLOW
    assert it["targets"]["trajectory"]["y"].shape[0] >= 1
    with pytest.raises(Exception):
        WaveDataset(tmp_path, split="test")


def test_spread_indices_is_an_even_subset_of_the_requested_size():
    from wzbench.wave.dataset import spread_indices

    assert spread_indices(10, None) == list(range(10))
    assert spread_indices(10, 25) == list(range(10))
    idx = spread_indices(1000, 7)
    assert len(idx) == 7 and len(set(idx)) == 7 and idx[0] == 0 and idx == sorted(idx)
    gaps = [b - a for a, b in zip(idx, idx[1:])]
    assert max(gaps) - min(gaps) <= 1  # evenly spread
    assert spread_indices(5, 0) == [0]
