"""BF++ training: two-option frames are found and oversampled; the run trains, validates and checkpoints."""
from __future__ import annotations

import json

import numpy as np
import pytest

from agents.bfpp.train import multi_option_frames
from agents.train_cli import main
from wave_fixtures import StopTraining, stop_after_epoch_0, write_tiny_dataset

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def annotation(options: list[str]) -> dict:
    bs = [{"coefficients": [0, 0, 0, -1.75 + 3.5 * i], "y_range": [0.0, 70.0], "boundary_type": "lane_boundary",
           "line_type": "solid_white"} for i in range(2)]
    bs += [{"coefficients": [0, 1e-3 * k, 0.05 * k, 0.0], "y_range": [0.5, 29.0], "boundary_type": "driving_center_line",
            "command": "LEFT" if k else "STRAIGHT", "option_id": o} for k, o in enumerate(options)]
    return {"image_name": "x.png", "metadata": {"frame_id": 0, "workzone_scenario_number": "s", "Time": "day",
                                                 "Rain": "no_rain", "Work_zone_object": "drum"},
            "boundaries": bs, "total_boundaries": len(bs)}


@pytest.fixture
def data(tmp_path):
    anns = [annotation(["left", "right"] if i in (1, 6) else ["main"]) for i in range(8)]
    return write_tiny_dataset(tmp_path / "data", anns, (192, 108), n_train=6)


def test_multi_option_frames_and_an_oversampled_run(data, tmp_path, capsys):
    from wzbench.wave.dataset import WaveDataset

    ds = WaveDataset(data, "train", resolution=(192, 108))
    assert multi_option_frames(ds).tolist() == [False, True, False, False, False, False]
    run = tmp_path / "run"
    assert main(["bfpp", "--config", "tiny", "--data", str(data), "--out", str(run), "--epochs", "1",
                 "--batch-size", "3", "--threads", "1", "--oversample-multi", "4"]) == 0
    assert "oversampling 1 two-option frames x4" in capsys.readouterr().out
    hist = json.loads((run / "history.json").read_text())
    assert len(hist) == 1 and np.isfinite(hist[0]["train"]["total"]) and (run / "best.pt").exists()


def test_oversample_must_be_positive(data, tmp_path, capsys):
    assert main(["bfpp", "--data", str(data), "--out", str(tmp_path / "r"), "--oversample-multi", "0"]) == 2
    assert "--oversample-multi" in capsys.readouterr().err


def test_epoch_order_is_the_shuffling_loaders_order(data):
    import torch
    from torch.utils.data import DataLoader

    from agents.bfpp.train import epoch_order
    from wzbench.wave.dataset import WaveDataset, collate

    ds = WaveDataset(data, "train", resolution=(192, 108))
    g = torch.Generator()
    g.manual_seed(7)
    names = [n for b in DataLoader(ds, batch_size=4, shuffle=True, generator=g, collate_fn=collate) for n in b["name"]]
    g.manual_seed(7)
    assert [ds.names[i] for i in epoch_order(len(ds), 4, g)] == names


def test_a_run_resumed_mid_epoch_ends_where_the_uninterrupted_run_ends(data, tmp_path):
    """Stop a run inside an epoch (the log callback raises after epoch 0's validation, before its end-of-epoch
    checkpoint, so last.pt is the mid-epoch one); resuming gives bit-identical weights to the run never stopped
    (same frame order, optimizer and random state)."""
    import torch

    from agents.bfpp.model import make_config
    from agents.bfpp.train import make_datasets, train

    cfg = make_config("tiny")
    tr, va = make_datasets(str(data), cfg)
    kw = dict(epochs=2, batch_size=2, threads=1, val_batches=1, save_every=1, oversample_multi=3.0)
    train(cfg, tr, va, tmp_path / "full", log=lambda *_: None, **kw)

    with pytest.raises(StopTraining):
        train(cfg, tr, va, tmp_path / "cut", log=stop_after_epoch_0, **kw)
    ck = torch.load(tmp_path / "cut" / "last.pt", weights_only=False)
    assert ck["epoch"] == -1 and ck["partial"]["epoch"] == 0 and ck["partial"]["batches"] == 2  # 3 batches/epoch
    logs = []
    train(cfg, tr, va, tmp_path / "cut", resume=True, log=logs.append, **kw)
    assert any("at epoch 0, batch 2" in m for m in logs)
    a = torch.load(tmp_path / "full" / "last.pt", weights_only=False)
    b = torch.load(tmp_path / "cut" / "last.pt", weights_only=False)
    assert a["epoch"] == b["epoch"] == 1 and "partial" not in b
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])


def test_a_quality_objectness_run_records_it_and_resumes_only_with_it(data, tmp_path, capsys):
    import torch

    run = tmp_path / "q"
    args = ["bfpp", "--config", "tiny", "--data", str(data), "--out", str(run), "--batch-size", "3",
            "--threads", "1", "--objectness", "quality"]
    assert main(args + ["--epochs", "1"]) == 0
    hist = json.loads((run / "history.json").read_text())
    assert [h["objectness"] for h in hist] == ["quality"]
    assert torch.load(run / "last.pt", weights_only=False)["objectness"] == "quality"
    capsys.readouterr()
    assert main(args[:-1] + ["binary", "--epochs", "2", "--resume"]) == 2
    assert "--objectness quality" in capsys.readouterr().err
    assert main(args + ["--epochs", "2", "--resume"]) == 0
    assert [h["objectness"] for h in json.loads((run / "history.json").read_text())] == ["quality", "quality"]


def test_a_run_with_objectness_in_the_matching_records_it_and_resumes_only_with_it(data, tmp_path, capsys):
    import torch

    run = tmp_path / "m"
    args = ["bfpp", "--config", "tiny", "--data", str(data), "--out", str(run), "--batch-size", "3",
            "--threads", "1", "--match-objectness", "0.5"]
    assert main(args + ["--epochs", "1"]) == 0
    assert [h["match_objectness"] for h in json.loads((run / "history.json").read_text())] == [0.5]
    assert torch.load(run / "last.pt", weights_only=False)["match_objectness"] == 0.5
    capsys.readouterr()
    assert main(args[:-2] + ["--epochs", "2", "--resume"]) == 2  # resumed without it: refused, one line
    err = capsys.readouterr().err
    assert "--match-objectness 0.5" in err and err.count("\n") == 1
    assert main(args[:-1] + ["-1", "--epochs", "1"]) == 2
    assert main(args + ["--epochs", "2", "--resume"]) == 0
