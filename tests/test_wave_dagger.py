"""`wzbench wave dagger`: an agent's own poses, labelled like replay frames; determinism, resume, CLI errors;
training on several dataset folders (ConcatWave)."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from wzbench.cli import main
from wzbench.errors import InputError
from wzbench.wave import schema as S
from wzbench.wave.dagger import RolloutConfig, build_plan, generate
from wzbench.wave.generate import GenConfig

STRAIGHT = f"{Path(__file__).with_name('dagger_agents.py')}:StraightAgent"
CFG = GenConfig(towns=("town01",), layouts_per_town=1, sensors=False)  # town01 layout 0 is a merge detour
RC = RolloutConfig(agent=STRAIGHT, families=("merge_detour_return",), rollouts=1, max_s=40.0)


def read_all(d):
    return {p.name: p.read_bytes() for p in sorted((d / "annotations").glob("*.json"))}


def centre_line_at(doc, x):
    (b,) = [b for b in doc["boundaries"] if b["boundary_type"] == S.TRAJECTORY]
    return float(np.polyval(b["coefficients"], x))


def test_plan_keeps_the_dataset_layouts_of_the_asked_families_and_splits():
    cfg = GenConfig(towns=("town01", "town10"), layouts_per_town=10, sensors=False)
    plan = build_plan(cfg, RolloutConfig(families=("merge_detour_return",), rollouts=2, splits=("train",)))
    assert plan and all(s.family == "merge_detour_return" and s.split == "train" and s.kind == "a" for s in plan)
    assert all(s.key.endswith(("_a0", "_a1")) for s in plan)
    assert len({s.seed for s in plan}) == len(plan)  # each rollout its own seed
    assert {s.k % 10 for s in build_plan(cfg, RolloutConfig(splits=("val",)))} == {9}


def test_frames_follow_the_agent_and_their_centre_line_leads_back_to_the_option(tmp_path):
    m = generate(CFG, RC, tmp_path / "a", workers=1, progress=False)
    (roll,) = list((tmp_path / "a" / "rollouts").glob("*_a[0-9].json"))
    doc = json.loads(roll.read_text())
    assert m["frames"] == len(doc["poses"]) > 20 and m["rollouts"]["sequences"] == 1
    anns = [json.loads(v) for v in read_all(tmp_path / "a").values()]
    assert all(S.validate_annotation(a, "x") == [] for a in anns)
    assert {a["metadata"]["source"] for a in anns} == {f"rollout:{STRAIGHT}"}
    lateral = np.array([a["metadata"]["ego"]["lateral_offset"] for a in anns])
    # the straight agent holds its heading where the option bends: it ends far off the option
    far = int(np.argmax(np.abs(lateral)))
    assert abs(lateral[far]) > 2.0
    # the label starts on the option, on the side opposite the ego's offset (lateral: + = right of the option)
    y = centre_line_at(anns[far], 3.0)
    assert abs(y) > 1.5 and np.sign(y) == -np.sign(lateral[far])


def test_rollouts_are_deterministic_and_a_rerun_resumes(tmp_path):
    generate(CFG, RC, tmp_path / "a", workers=1, progress=False)
    generate(CFG, RC, tmp_path / "b", workers=1, progress=False)
    assert read_all(tmp_path / "a") == read_all(tmp_path / "b")
    ra, rb = (json.loads(next((tmp_path / d / "rollouts").glob("*_a[0-9].json")).read_text()) for d in "ab")
    assert ra["hash"] == rb["hash"] and ra["poses"] == rb["poses"]
    first = next((tmp_path / "a" / "annotations").glob("*.json"))
    first.unlink()
    m = generate(CFG, RC, tmp_path / "a", workers=1, progress=False)
    assert m["run"]["frames_written"] == 1  # only the missing frame; the rollout is read back, not driven again
    assert read_all(tmp_path / "a") == read_all(tmp_path / "b")


def test_a_folder_driven_by_another_agent_or_rule_is_refused(tmp_path, monkeypatch, capsys):
    generate(CFG, RC, tmp_path / "a", workers=1, progress=False)
    for rc in (dataclasses.replace(RC, agent="expert"), dataclasses.replace(RC, stuck_s=5.0)):
        with pytest.raises(InputError, match="driven otherwise"):
            generate(CFG, rc, tmp_path / "a", workers=1, progress=False)
    weights = tmp_path / "w.pt"
    weights.write_bytes(b"other weights")
    monkeypatch.setenv("WZBENCH_BFPP_CAMERA_WEIGHTS", str(weights))
    with pytest.raises(InputError, match="weights_env"):
        generate(CFG, RC, tmp_path / "a", workers=1, progress=False)
    monkeypatch.delenv("WZBENCH_BFPP_CAMERA_WEIGHTS")
    # a folder written before --still-frames (no key in driver.json) kept every pose: it goes on with 0 only
    driver = tmp_path / "a" / "rollouts" / "driver.json"
    ident = json.loads(driver.read_text())
    ident.pop("still_frames")
    driver.write_text(json.dumps(ident))
    with pytest.raises(InputError, match="still_frames"):
        generate(CFG, RC, tmp_path / "a", workers=1, progress=False)
    ident["still_frames"] = RC.still_frames
    driver.write_text(json.dumps(ident))
    more = dataclasses.replace(RC, rollouts=2)  # more rollouts of the same driver: allowed, the first reused
    assert generate(CFG, more, tmp_path / "a", workers=1, progress=False)["rollouts"]["sequences"] == 2
    # a later run with other families adds to the folder: its manifest and splits still list every frame
    n_before = json.loads((tmp_path / "a" / "manifest.json").read_text())["frames"]
    cfg = dataclasses.replace(CFG, layouts_per_town=2)  # town01 layout 1 is an open-lane layout
    m = generate(cfg, dataclasses.replace(RC, families=("open_lane_straight",), rollouts=1), tmp_path / "a",
                 workers=1, progress=False)
    assert m["rollouts"]["sequences"] == 1 and m["frames"] > n_before
    assert set(m["counts"]["family"]) == {"merge_detour_return", "open_lane_straight"}
    frames = json.loads((tmp_path / "a" / "splits.json").read_text())["frames"]
    assert sum(map(len, frames.values())) == m["frames"] == len(read_all(tmp_path / "a"))


def test_the_expert_stays_on_its_option_to_the_end(tmp_path):
    rc = RolloutConfig(agent="expert", families=("merge_detour_return",), rollouts=1)
    generate(CFG, rc, tmp_path / "e", workers=1, progress=False)
    doc = json.loads(next((tmp_path / "e" / "rollouts").glob("*_a[0-9].json")).read_text())
    assert doc["end"] == "option end"
    assert max(abs(p[5]) for p in doc["poses"]) < 0.5


def test_the_expert_relieves_a_stuck_agent_and_the_rollout_goes_on(tmp_path):
    stop = STRAIGHT.replace("StraightAgent", "StopAgent")
    docs = {}
    for n in (0, 2):
        rc = RolloutConfig(agent=stop, families=("merge_detour_return",), rollouts=1, takeovers=n, takeover_s=4.0)
        generate(CFG, rc, tmp_path / str(n), workers=1, progress=False)
        docs[n] = json.loads(next((tmp_path / str(n) / "rollouts").glob("*_a[0-9].json")).read_text())
    assert docs[0]["end"] == docs[2]["end"] == "stuck" and docs[0]["expert_frames"] == []
    alone, mixed = np.array(docs[0]["poses"]), np.array(docs[2]["poses"])
    assert len(mixed) > len(alone) and np.array_equal(mixed[:len(alone) - 1], alone[:-1])
    ex = docs[2]["expert_frames"]
    assert len(ex) >= 15 and mixed[ex, 3].max() > 1.0  # the expert drove
    assert mixed[:, 4].max() > alone[:, 4].max() + 10.0  # and got further along the option


def test_a_stop_keeps_one_frame_and_the_trajectory_hash_every_pose(tmp_path):
    stop = STRAIGHT.replace("StraightAgent", "StopAgent")
    docs = {}
    for n in (0, 1):
        rc = RolloutConfig(agent=stop, families=("merge_detour_return",), rollouts=1, still_frames=n)
        generate(CFG, rc, tmp_path / str(n), workers=1, progress=False)
        docs[n] = json.loads(next((tmp_path / str(n) / "rollouts").glob("*_a[0-9].json")).read_text())
    every, kept = docs[0]["poses"], docs[1]["poses"]
    standing = [p[3] < 0.3 for p in kept]
    assert sum(p[3] < 0.3 for p in every) >= 5  # the stop agent stands for the 3 s before the rollout ends
    assert not any(a and b for a, b in zip(standing[:-1], standing[1:]))  # one frame per spell of standing
    rest = iter(every)
    assert all(p in rest for p in kept) and len(kept) < len(every)  # a subsequence of the same drive
    assert docs[0]["hash"] == docs[1]["hash"]  # the same drive


@pytest.mark.parametrize("argv", [["--families", "slalom"], ["--agent", "nosuch"], ["--rollouts", "0"],
                                  ["--splits", "test"], ["--stuck-s", "0"], ["--takeovers", "-1"],
                                  ["--still-frames", "-1"]])
def test_cli_bad_input_exit_2(tmp_path, argv, capsys):
    rc = main(["wave", "dagger", "--out", str(tmp_path / "o"), "--no-sensors", *argv])
    assert rc == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_training_reads_the_train_split_of_every_folder_and_the_first_folders_val(tmp_path):
    from agents.bfpp.model import make_config
    from agents.bfpp.train import make_datasets
    from wave_fixtures import write_tiny_dataset
    from test_bfpp_train import annotation

    a = write_tiny_dataset(tmp_path / "a", [annotation(["main"])] * 6, (192, 108), n_train=4)
    b = write_tiny_dataset(tmp_path / "b", [annotation(["left", "right"])] * 5, (192, 108), n_train=3)
    cfg = make_config("tiny")
    tr, va = make_datasets(f"{a},{b}", cfg)
    assert len(tr) == 7 and len(va) == 2
    assert [len([bb for bb in tr.annotation(i)["boundaries"] if bb["boundary_type"] == S.TRAJECTORY])
            for i in range(7)] == [1] * 4 + [2] * 3
    assert tr[5]["name"] == tr.names[5] and tr[5]["image"].shape == (3, 108, 192)
    tr2, _ = make_datasets(f"{a},{b}", cfg, limit=3)
    assert len(tr2) == 3
