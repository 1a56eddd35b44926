"""BF++ objectness calibration: per-type F1 over the threshold grid, the chosen thresholds, storage in the
weights file and their use by decoding."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from PIL import Image

from agents.bfpp.calibrate import best_thresholds, calibrate, f1_by_threshold, merge_of, thresholds_of
from agents.bfpp.decode import decode, merge_duplicates
from agents.bfpp.loss import TYPE_QUERIES
from agents.bfpp.model import BFPP, make_config
from agents.train_cli import main
from wave_fixtures import write_tiny_dataset

pytestmark = pytest.mark.usefixtures("one_torch_thread")
LANE_Q, WZ_Q = TYPE_QUERIES["lane"][0], TYPE_QUERIES["workzone"][0]


def _annotation(lane_y: float) -> dict:
    return {"image_name": "x.png", "metadata": {"frame_id": 0, "workzone_scenario_number": "s", "Time": "day",
                                                 "Rain": "no_rain", "Work_zone_object": "drum"},
            "boundaries": [{"coefficients": [0, 0, 0, lane_y], "y_range": [1.5, 30.0],
                            "boundary_type": "lane_boundary"},
                           {"coefficients": [0, 0, 0, 0.0], "y_range": [1.5, 30.0],
                            "boundary_type": "driving_center_line"}], "total_boundaries": 2}


def _out(lane_y: float, lane_obj: float, wz_obj: float) -> dict:
    """One frame: a lane curve at lane_y (objectness lane_obj), a work-zone curve at 5 m (wz_obj), trajectory
    options at 0 m (confidence 0.8) and 3 m (0.32)."""
    out = {"y": torch.zeros(1, 17, 2, 38), "vis": torch.full((1, 17, 2, 38), 5.0), "obj": torch.full((1, 17, 2), -9.0),
           "range": torch.tensor([1.5, 30.0]).expand(1, 17, 2, 2).clone()}
    out["y"][0, LANE_Q, 0] = lane_y
    out["y"][0, WZ_Q, 0] = 5.0
    out["obj"][0, LANE_Q, 0] = torch.logit(torch.tensor(lane_obj))
    out["obj"][0, WZ_Q, 0] = torch.logit(torch.tensor(wz_obj))
    out["y"][0, 0, 1] = 3.0
    out["obj"][0, 0] = torch.logit(torch.tensor([0.8, 0.32]))
    return out


def test_per_type_thresholds_in_decoding():
    ents = decode(_out(1.75, 0.35, 0.6), obj_threshold={"lane": 0.3, "workzone": 0.7})
    assert sorted(e["type"] for e in ents) == ["lane", "trajectory", "trajectory"]
    ents = decode(_out(1.75, 0.35, 0.6), obj_threshold=0.5)  # one threshold for both: only the work zone
    assert sorted(e["type"] for e in ents) == ["trajectory", "trajectory", "workzone"]


def test_f1_by_threshold_finds_the_under_confident_lane():
    # the lane is exact but only 0.36 confident; the work-zone curve is a false positive (no work zone annotated)
    table = f1_by_threshold([_out(1.75, 0.36, 0.6)], [_annotation(1.75)], grid=(0.2, 0.3, 0.35, 0.4, 0.5, 0.7))
    assert table["lane"] == {0.2: 1.0, 0.3: 1.0, 0.35: 1.0, 0.4: 0.0, 0.5: 0.0, 0.7: 0.0}
    # a false positive until the threshold passes it (no annotation and no prediction scores F1 1)
    assert table["workzone"] == {0.2: 0.0, 0.3: 0.0, 0.35: 0.0, 0.4: 0.0, 0.5: 0.0, 0.7: 1.0}
    # the wrong trajectory option (0.32 confident) is a false positive until the threshold passes it
    assert table["trajectory"] == pytest.approx({0.2: 2 / 3, 0.3: 2 / 3, 0.35: 1.0, 0.4: 1.0, 0.5: 1.0, 0.7: 1.0})
    assert best_thresholds(table) == {"lane": 0.35, "workzone": 0.7, "trajectory": 0.5}
    # ties go to the threshold nearest 0.5 (the untrained default)
    assert best_thresholds({"lane": {0.3: 0.8, 0.45: 0.8, 0.7: 0.8}}) == {"lane": 0.45}


def test_work_zone_duplicates_merge_into_one_curve_with_the_noisy_or_score():
    """Two work-zone queries draw one boundary 0.1 m apart at 0.32 / 0.31: neither passes 0.5 alone; merged
    (radius 0.5 m) they are one curve at 1 - 0.68 x 0.69; a third 3 m away and the lane stay apart."""
    out = _out(1.75, 0.9, 0.32)
    wz = TYPE_QUERIES["workzone"]
    out["y"][0, wz[1], 0] = 5.1
    out["y"][0, wz[2], 0] = 8.0
    out["obj"][0, wz[1], 0] = torch.logit(torch.tensor(0.31))
    out["obj"][0, wz[2], 0] = torch.logit(torch.tensor(0.6))
    th = {"lane": 0.5, "workzone": 0.5}
    assert [e["query"] for e in decode(out, obj_threshold=th) if e["type"] == "workzone"] == [wz[2]]
    merged = decode(out, obj_threshold=th, merge={"workzone": 0.5})
    got = sorted((e["query"], round(e["score"], 4)) for e in merged if e["type"] == "workzone")
    assert got == [(wz[0], round(1 - 0.68 * 0.69, 4)), (wz[2], 0.6)]
    assert [e["query"] for e in merged if e["type"] == "lane"] == [LANE_Q]
    # a radius below their distance keeps them apart; no radius leaves the entities as they are
    ents = decode(out, obj_threshold=0.0)
    apart = {e["query"] for e in merge_duplicates(ents, {"workzone": 0.05}) if e["type"] == "workzone"}
    assert {wz[0], wz[1], wz[2]} <= apart and len(apart) == 4  # the other three queries all draw y = 0: fused
    assert merge_duplicates(ents, {}) == ents


def test_thresholds_of_a_checkpoint():
    assert merge_of({}) == {} and merge_of({"decode_merge": {"workzone": 0.5}}) == {"workzone": 0.5}
    assert thresholds_of({}) == {"lane": 0.5, "workzone": 0.5, "trajectory": 0.5}
    assert thresholds_of({"decode_thresholds": {"workzone": 0.25, "other": 1}}) == {"lane": 0.5, "workzone": 0.25,
                                                                                  "trajectory": 0.5}


def test_calibrate_writes_the_thresholds_into_the_weights_and_refuses_val(tmp_path, capsys):
    data = write_tiny_dataset(tmp_path / "data", [_annotation(1.75 * (i % 2 * 2 - 1)) for i in range(6)],
                              (192, 108), n_train=4)
    model = BFPP(make_config("tiny"))
    weights = tmp_path / "w.pt"
    torch.save({"config": model.cfg.to_dict(), "model": model.state_dict(), "epoch": 0, "history": []}, weights)
    report = calibrate(weights, data, "train", limit=None, write=True)
    assert report["frames"] == 4 and set(report["thresholds"]) == {"lane", "workzone", "trajectory"}
    ck = torch.load(weights, weights_only=False)
    assert thresholds_of(ck) == report["thresholds"] and ck["decode_calibration"]["split"] == "train"
    assert set(ck["model"]) == set(model.state_dict())  # the weights themselves are kept
    assert merge_of(ck) == {}
    report = calibrate(weights, data, "train", limit=None, write=True, merge_workzone=0.5)
    assert merge_of(torch.load(weights, weights_only=False)) == {"workzone": 0.5} == report["merge"]
    assert main(["calibrate", "--weights", str(weights), "--data", str(data), "--merge-workzone", "0"]) == 2
    assert main(["calibrate", "--weights", str(weights), "--data", str(data), "--split", "val"]) == 2
    assert "calibrate on the training split" in capsys.readouterr().err
    assert main(["calibrate", "--weights", str(tmp_path / "none.pt"), "--data", str(data)]) == 2


@pytest.mark.parametrize("use_lidar", [False, True])
def test_predict_writes_one_scored_prediction_per_frame_with_the_stored_thresholds(tmp_path, use_lidar):
    data = write_tiny_dataset(tmp_path / "data", [_annotation(1.75) for _ in range(5)], (192, 108), n_train=3)
    if use_lidar:  # the camera+LiDAR model reads the raster
        (data / "raster").mkdir()
        for i in range(5):
            Image.fromarray(np.zeros((108, 192, 3), np.uint8)).save(data / "raster" / f"f{i:03d}.png")
    torch.manual_seed(0)
    model = BFPP(make_config("tiny", use_lidar=use_lidar))
    weights = tmp_path / "w.pt"
    low = {"lane": 0.0, "workzone": 0.0, "trajectory": 0.0}  # every query passes: output = all curves
    torch.save({"config": model.cfg.to_dict(), "model": model.state_dict(), "decode_thresholds": low}, weights)
    assert main(["predict", "--weights", str(weights), "--data", str(data), "--split", "val",
                 "--out", str(tmp_path / "pred")]) == 0
    files = sorted(p.name for p in (tmp_path / "pred").iterdir())
    assert files == ["f003.json", "f004.json"]
    doc = json.loads((tmp_path / "pred" / "f003.json").read_text())
    assert doc["image_name"] == "f003.png" and doc["total_boundaries"] == len(doc["boundaries"]) > 0
    high = {"lane": 1.01, "workzone": 1.01, "trajectory": 1.01}  # nothing passes
    torch.save({"config": model.cfg.to_dict(), "model": model.state_dict(), "decode_thresholds": high}, weights)
    assert main(["predict", "--weights", str(weights), "--data", str(data), "--split", "val",
                 "--out", str(tmp_path / "none")]) == 0
    none = json.loads((tmp_path / "none" / "f003.json").read_text())
    # only the most confident trajectory option is left: every frame has a driving centre line
    assert [b["boundary_type"] for b in none["boundaries"]] == ["driving_center_line"]
    traj = [b for b in doc["boundaries"] if b["boundary_type"] == "driving_center_line"]
    assert none["boundaries"][0]["score"] == max(b["score"] for b in traj)
