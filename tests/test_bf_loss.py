"""BF objective: matching within trajectory / boundary sets, every term present, loss decreases on one scene,
training loop with checkpoints, resume, and the ablation writer."""
from __future__ import annotations

import json

import numpy as np
import pytest

import torch  # noqa: E402  (a hard dependency: never skip)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


from agents.bf.loss import bf_loss, match_sample, targets_from_annotation, trajectory_set  # noqa: E402
from agents.bf.model import BF, VARIANTS, make_config  # noqa: E402
from wave_fixtures import StopTraining, stop_after_epoch_0, write_tiny_dataset  # noqa: E402

# a very small BF for CPU tests (same structure: 4 Swin stages with shifted windows, slots, adapters, heads)
MICRO = dict(embed_dim=8, heads=(1, 1, 1, 1), d_model=32, ffn=64, adapter_dim=8, attn_heads=2, dropout=0.0,
             image_width=64, image_height=32)


def scene(n_traj=2):
    bs = [{"coefficients": [0, 0, 0, -1.75 + 3.5 * i], "y_range": [0.0, 70.0], "boundary_type": "lane_boundary"}
          for i in range(3)]
    bs.append({"coefficients": [0, 1e-4, 0.05, 3.0], "y_range": [10.0, 90.0], "boundary_type": "workzone_boundary"})
    bs += [{"coefficients": [0, 2e-3 * k, 0.02 * k, 0.0], "y_range": [0.0, 30.0],
            "boundary_type": "driving_center_line", "command": "LEFT" if k else "STRAIGHT"} for k in range(n_traj)]
    return {"image_name": "x.png", "metadata": {"frame_id": 0, "workzone_scenario_number": "s", "Time": "day",
                                                 "Rain": "no_rain", "Work_zone_object": "drum"},
            "boundaries": bs, "total_boundaries": len(bs)}


def test_targets_split_boundaries_and_trajectories():
    t = targets_from_annotation(scene())
    assert t["boundary"]["coef"].shape == (4, 4) and t["boundary"]["type"].tolist() == [0, 0, 0, 1]
    assert t["trajectory"]["coef"].shape == (2, 4) and t["trajectory"]["range"].tolist()[0] == [0.0, 30.0]


@pytest.mark.parametrize("seed", range(5))
def test_integrated_matching_never_crosses_trajectory_and_boundary_sets(seed):
    torch.manual_seed(seed)
    cfg = make_config("tiny", "integrated")
    m = BF(cfg).eval()
    with torch.no_grad():
        out = m(torch.randn(1, 3, 108, 192))
        out["type"] = torch.randn_like(out["type"]) * 3  # arbitrary slot types
    tgt = targets_from_annotation(scene(2))
    res = match_sample(out, 0, tgt, "integrated")
    tset = set(res["trajectory_set"].tolist())
    t_rows, t_cols = res["trajectory"]
    b_rows, b_cols = res["boundary"]
    assert len(t_rows) == 2 and len(b_rows) == 4
    assert set(t_rows.tolist()) <= tset
    assert not set(b_rows.tolist()) & tset
    assert 2 <= len(tset) <= 4
    assert sorted(t_cols.tolist()) == [0, 1] and sorted(b_cols.tolist()) == [0, 1, 2, 3]


def test_trajectory_set_takes_the_most_trajectory_like_slots():
    logits = torch.zeros(6, 3)
    logits[4, 2] = 5.0
    logits[1, 2] = 1.0
    assert trajectory_set(logits, 1).tolist() == [1, 4]  # both classified as trajectories
    logits[1, 2] = -1.0
    assert trajectory_set(logits, 1).tolist() == [4]
    assert trajectory_set(logits, 3).tolist()[:0] == [] and len(trajectory_set(logits, 3)) == 3  # at least M
    assert len(trajectory_set(torch.zeros(6, 3) + torch.tensor([1.0, 0, 0]), 2)) == 2  # none classified: top-M


def test_distinct_matches_trajectories_only_to_decoder_hypotheses():
    torch.manual_seed(0)
    m = BF(make_config("tiny", "distinct")).eval()
    with torch.no_grad():
        out = m(torch.randn(1, 3, 108, 192))
    res = match_sample(out, 0, targets_from_annotation(scene(2)), "distinct")
    assert res["trajectory_source"] == "decoder" and res["trajectory_set"] is None
    assert max(res["trajectory"][0]) < m.cfg.n_traj and len(res["trajectory"][0]) == 2
    assert len(res["boundary"][0]) == 4


@pytest.mark.parametrize("variant", VARIANTS)
def test_all_terms_and_the_loss_decreases_on_one_scene(variant):
    torch.manual_seed(0)
    cfg = make_config("tiny", variant, **MICRO)
    m = BF(cfg)
    x = torch.randn(1, 3, 32, 64)
    tg = [targets_from_annotation(scene(2))]
    opt = torch.optim.AdamW(m.parameters(), lr=3e-3)
    first = None
    for _ in range(30):
        loss, logs = bf_loss(m(x), tg, variant)
        opt.zero_grad()
        loss.backward()
        opt.step()
        first = logs if first is None else first
    expected = {"coeff", "range", "type", "curve", "obj", "fp", "fn", "total"} | ({"traj"} if variant == "distinct" else set())
    assert set(logs) == expected
    assert logs["total"] < 0.6 * first["total"]


def test_no_trajectory_annotated_is_fine():
    m = BF(make_config("tiny", "distinct")).eval()
    with torch.no_grad():
        out = m(torch.randn(1, 3, 108, 192))
    loss, logs = bf_loss(out, [targets_from_annotation(scene(0))], "distinct")
    assert np.isfinite(logs["total"]) and logs["traj"] == 0.0


@pytest.fixture()
def tiny_data(tmp_path):
    return write_tiny_dataset(tmp_path / "data", [scene(1 + i % 2) for i in range(8)], (48, 32), n_train=6)


def test_train_resume_and_ablation(tiny_data, tmp_path):
    from agents.bf.ablation import write_ablation
    from agents.train_cli import main

    run = tmp_path / "run"
    args = ["bf", "--model", "bf-distinct", "--data", str(tiny_data), "--out", str(run), "--epochs", "1",
            "--batch-size", "6", "--resolution", "64x32", "--threads", "1"]
    assert main(args) == 0
    assert (run / "last.pt").exists() and (run / "best.pt").exists()
    args[args.index("--epochs") + 1] = "2"
    assert main(args + ["--resume"]) == 0
    hist = json.loads((run / "history.json").read_text())
    assert [h["epoch"] for h in hist] == [0, 1]
    assert "0.5" in hist[-1]["val"]["metrics"]["per_type"]["driving_center_line"]
    from agents.bf.train import make_datasets, train

    run_i = tmp_path / "run_i"
    tr, va = make_datasets(str(tiny_data), (64, 32))
    train(BF(make_config("tiny", "integrated", **MICRO)), tr, va, run_i, epochs=1, batch_size=6, log=lambda *_: None)
    res = write_ablation(str(tiny_data), [("bf_integrated", str(run_i / "best.pt")),
                                          ("bf_distinct", str(run / "best.pt"))], [], tmp_path / "abl")
    md = (tmp_path / "abl" / "ablation.md").read_text()
    assert "bf_integrated" in md and "bf_distinct" in md and "F1@0.1" in md
    assert all((tmp_path / "abl" / n).exists() for n in ("f1_thresholds.png", "localization.png", "ablation.json"))
    assert len(res["figures"]) == 2


def test_a_bf_run_resumed_mid_epoch_ends_where_the_uninterrupted_run_ends(tiny_data, tmp_path):
    """As BF++'s (tests/test_bfpp_train.py): stopped inside an epoch, resumed from the mid-epoch last.pt, the run
    ends with bit-identical weights (same frame order, optimizer and random state)."""
    from agents.bf.train import make_datasets, train

    def fresh():  # the same initial weights for both runs
        torch.manual_seed(0)
        return BF(make_config("tiny", "distinct", **MICRO))

    tr, va = make_datasets(str(tiny_data), (64, 32))
    kw = dict(epochs=2, batch_size=2, threads=1, val_batches=1, save_every=1)
    train(fresh(), tr, va, tmp_path / "full", log=lambda *_: None, **kw)

    with pytest.raises(StopTraining):
        train(fresh(), tr, va, tmp_path / "cut", log=stop_after_epoch_0, **kw)
    ck = torch.load(tmp_path / "cut" / "last.pt", weights_only=False)
    assert ck["epoch"] == -1 and ck["partial"]["epoch"] == 0 and ck["partial"]["batches"] == 2  # 3 batches/epoch
    logs = []
    train(fresh(), tr, va, tmp_path / "cut", resume=True, log=logs.append, **kw)
    assert any("at epoch 0, batch 2" in m for m in logs)
    a = torch.load(tmp_path / "full" / "last.pt", weights_only=False)
    b = torch.load(tmp_path / "cut" / "last.pt", weights_only=False)
    assert a["epoch"] == b["epoch"] == 1 and "partial" not in b
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])
