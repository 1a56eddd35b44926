"""Open-loop metrics (bfpp.md sec. 5): matching, P/R/F1, localisation, confusion, trajectory options."""
from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from wzbench.cli import main
from wzbench.openloop import OpenLoopEvaluator, command_compatible, cost_matrix, evaluate_frames, greedy_match


def curve(d, kind="lane_boundary", rng=(0.0, 60.0), a=0.0, b=0.0, c=0.0, **extra):
    return {"coefficients": [a, b, c, d], "y_range": list(rng), "boundary_type": kind, **extra}


def frame(boundaries, command=None):
    md = {"frame_id": 0, "workzone_scenario_number": "x", "Time": "day", "Rain": "no_rain",
          "Work_zone_object": "traffic_cone"}
    if command:
        md["route_command"] = command
    return {"image_name": "f.png", "metadata": md, "boundaries": boundaries, "total_boundaries": len(boundaries)}


GT = frame([curve(-1.75), curve(1.75), curve(5.25, rng=(2.0, 70.0), b=0.002),
            curve(3.0, "workzone_boundary", (10.0, 80.0), c=-0.02), curve(0.0, "driving_center_line", (0.0, 30.0))])


def shifted(doc, dy):
    out = copy.deepcopy(doc)
    for b in out["boundaries"]:
        b["coefficients"][3] += dy
    return out


def test_ground_truth_against_itself_is_perfect():
    s = evaluate_frames([(GT, GT)] * 3)
    for t in ("0.1", "0.3", "0.5"):
        assert s["overall"][t]["f1"] == 1.0
        for ty in ("lane_boundary", "workzone_boundary", "driving_center_line"):
            assert s["per_type"][ty][t]["f1"] == 1.0
    assert s["localization"]["overall"]["mae"] == 0.0 and s["localization"]["overall"]["rmse"] == 0.0
    assert s["trajectory"]["coverage"]["0.1"] == 1.0 and s["trajectory"]["min_ade"] == 0.0
    conf = s["confusion"]
    assert conf["lane_boundary"]["lane_boundary"] == 9 and conf["none"]["lane_boundary"] == 0


def test_lateral_shift_of_04_is_tp_at_05_and_fp_fn_at_03():
    pred = frame([curve(-1.75 + 0.4)])
    gt = frame([curve(-1.75)])
    s = evaluate_frames([(pred, gt)])
    lane = s["per_type"]["lane_boundary"]
    assert (lane["0.5"]["tp"], lane["0.5"]["fp"], lane["0.5"]["fn"]) == (1, 0, 0)
    assert (lane["0.3"]["tp"], lane["0.3"]["fp"], lane["0.3"]["fn"]) == (0, 1, 1)
    assert (lane["0.1"]["tp"], lane["0.1"]["fp"], lane["0.1"]["fn"]) == (0, 1, 1)
    assert s["localization"]["lane_boundary"]["mae"] == pytest.approx(0.4)
    # the whole frame shifted: every curve is a TP at 0.5 and FP + FN at 0.3
    s = evaluate_frames([(shifted(GT, 0.4), GT)])
    assert s["overall"]["0.5"]["f1"] == 1.0 and s["overall"]["0.3"]["f1"] == 0.0
    assert s["overall"]["0.3"]["fp"] == 5 and s["overall"]["0.3"]["fn"] == 5


def test_missing_curve_is_fn_and_extra_is_fp():
    curved = curve(4.0, rng=(0.0, 60.0), b=0.003)  # a curving boundary
    gt = frame([curve(-1.75), curved])
    s = evaluate_frames([(frame([curve(-1.75)]), gt)])
    lane = s["per_type"]["lane_boundary"]["0.5"]
    assert (lane["tp"], lane["fp"], lane["fn"]) == (1, 0, 1)
    assert lane["recall"] == 0.5 and lane["precision"] == 1.0
    assert s["confusion"]["lane_boundary"]["none"] == 1
    s = evaluate_frames([(frame([curve(-1.75), curved, curve(9.0)]), gt)])
    assert s["per_type"]["lane_boundary"]["0.5"]["fp"] == 1
    # no prediction file at all: everything is an FN
    s = evaluate_frames([(None, GT)])
    assert s["overall"]["0.5"]["fn"] == 5 and s["overall"]["0.5"]["f1"] == 0.0


def test_mean_distance_uses_50_samples_over_the_overlap():
    # y = 0.01 x vs y = 0 on overlap [10, 20]: mean |dy| = 0.01 * 15
    c = cost_matrix([curve(0.0, c=0.01, rng=(0.0, 20.0))], [curve(0.0, rng=(10.0, 40.0))])
    assert c[0, 0] == pytest.approx(0.15)
    # disjoint ranges never match
    c = cost_matrix([curve(0.0, rng=(0.0, 10.0))], [curve(0.0, rng=(20.0, 40.0))])
    assert math.isinf(c[0, 0])


def test_greedy_matching_is_one_to_one_in_ascending_cost():
    cost = np.array([[0.1, 0.2], [0.15, 0.9]])
    pairs = greedy_match(cost, 0.5)
    assert [(i, j) for i, j, _ in pairs] == [(0, 0)]  # greedy, not optimal: (1, 1) exceeds tau
    pairs = greedy_match(cost, 1.0)
    assert [(i, j) for i, j, _ in pairs] == [(0, 0), (1, 1)]


def test_types_never_match_across_but_confusion_records_them():
    gt = frame([curve(3.0, "workzone_boundary")])
    pred = frame([curve(3.0, "lane_boundary")])
    s = evaluate_frames([(pred, gt)])
    assert s["per_type"]["workzone_boundary"]["0.5"]["fn"] == 1
    assert s["per_type"]["lane_boundary"]["0.5"]["fp"] == 1
    assert s["confusion"]["workzone_boundary"]["lane_boundary"] == 1


def test_mae_rmse_hand_computed():
    gt = frame([curve(0.0), curve(4.0)])
    pred = frame([curve(0.1), curve(4.3)])
    loc = evaluate_frames([(pred, gt)])["localization"]["lane_boundary"]
    assert loc["n"] == 2
    assert loc["mae"] == pytest.approx(0.2)
    assert loc["rmse"] == pytest.approx(math.sqrt((0.01 + 0.09) / 2))


def traj(d, score=1.0, command=None, rng=(0.0, 30.0)):
    return curve(d, "driving_center_line", rng, score=score, **({"command": command} if command else {}))


def test_trajectory_options_hand_computed():
    # fork: annotated LEFT at y=-2 and RIGHT at y=+2; route command RIGHT
    gt = frame([traj(-2.0, command="LEFT"), traj(2.0, command="RIGHT")], command="RIGHT")
    # predictions: one near LEFT (0.2 off, best score), one near RIGHT (0.4 off), one spurious at y=8
    pred = frame([traj(-1.8, 0.9, "LEFT"), traj(2.4, 0.6, "RIGHT"), traj(8.0, 0.1, "RIGHT")])
    s = evaluate_frames([(pred, gt)])
    tr = s["trajectory"]
    assert tr["coverage"]["0.5"] == 1.0 and tr["coverage"]["0.3"] == 0.5 and tr["coverage"]["0.1"] == 0.0
    assert tr["option_precision"]["0.5"] == pytest.approx(2 / 3)
    assert tr["option_precision"]["0.3"] == pytest.approx(1 / 3)
    assert tr["min_ade"] == pytest.approx((0.2 + 0.4) / 2)
    # top-1 = the LEFT-ish option (score 0.9) vs the command-compatible (RIGHT) annotation: |-1.8 - 2| = 3.8
    assert tr["top1_ade"] == pytest.approx(3.8)
    # route-selected: best score among RIGHT options = 2.4 -> 0.4
    assert tr["route_ade"] == pytest.approx(0.4)
    assert tr["multi"]["mode_count_accuracy"] == 0.0  # 3 predicted for 2 annotated
    # the trajectory row's P and R are option precision and coverage
    row = s["per_type"]["driving_center_line"]["0.5"]
    assert row["recall"] == tr["coverage"]["0.5"] and row["precision"] == pytest.approx(tr["option_precision"]["0.5"])


def test_single_option_frames_and_mode_count():
    gt = frame([traj(0.0, command="LANEFOLLOW")], command="LANEFOLLOW")
    s = evaluate_frames([(frame([traj(0.3, 0.8), traj(-3.0, 0.2)]), gt), (frame([traj(-0.1)]), gt)])
    tr = s["trajectory"]
    assert tr["single"]["frames"] == 2 and tr["single"]["mode_count_accuracy"] == 0.5
    assert tr["top1_ade"] == pytest.approx((0.3 + 0.1) / 2)
    assert tr["min_ade"] == pytest.approx((0.3 + 0.1) / 2)
    assert tr["coverage"]["0.5"] == 1.0 and tr["option_precision"]["0.5"] == pytest.approx(2 / 3)


def test_command_compatibility():
    assert command_compatible("LEFT", "LEFT") and not command_compatible("LEFT", "RIGHT")
    assert command_compatible("STRAIGHT", "LANEFOLLOW") and command_compatible(None, "RIGHT")
    assert command_compatible("RIGHT", None)


def test_anchor_mode_compares_at_anchors():
    from wzbench.wave.anchors import ANCHORS_X

    ev = OpenLoopEvaluator(anchors=ANCHORS_X)
    ev.add(frame([curve(0.4)]), frame([curve(0.0)]))
    s = ev.summary()
    assert s["samples"] == "anchors" and s["localization"]["lane_boundary"]["mae"] == pytest.approx(0.4)


def test_cli_eval_writes_json_and_overall_row(tmp_path, capsys):
    gt_dir, pred_dir = tmp_path / "gt", tmp_path / "pred"
    gt_dir.mkdir()
    pred_dir.mkdir()
    for i in range(3):
        (gt_dir / f"f{i}.json").write_text(json.dumps(GT))
        (pred_dir / f"f{i}.json").write_text(json.dumps(shifted(GT, 0.2 if i else 0.0)))
    out = tmp_path / "eval.json"
    assert main(["openloop", "eval", "--pred", str(pred_dir), "--gt", str(gt_dir), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    row = next(line for line in text.splitlines() if line.startswith("Overall"))
    vals = row.split()
    assert vals[3] == "0.333"  # F1@0.1 column: 5 of 15 curves within 0.1 m
    assert vals[9] == "1.000"  # F1@0.5
    doc = json.loads(out.read_text())
    assert doc["frames"] == 3 and doc["overall"]["0.5"]["f1"] == 1.0
    assert doc["overall"]["0.1"]["tp"] == 5  # only the unshifted frame matches at 0.1


def test_cli_eval_bad_input_exit_2(tmp_path, capsys):
    (tmp_path / "gt").mkdir()
    assert main(["openloop", "eval", "--pred", str(tmp_path / "nope"), "--gt", str(tmp_path / "gt")]) == 2
    (tmp_path / "gt" / "a.json").write_text("{not json")
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "a.json").write_text(json.dumps(GT))
    assert main(["openloop", "eval", "--pred", str(tmp_path / "p"), "--gt", str(tmp_path / "gt")]) == 2
    assert "a.json" in capsys.readouterr().err
