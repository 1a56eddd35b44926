"""benchmarks/splice_reference.py: a run's records replace a reference's, labels come from the current layouts, and
results.json, routes.csv and the summary are recomputed by the runner's code."""
import csv
import json
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from splice_reference import main, splice  # noqa: E402


@pytest.fixture()
def reference(tmp_path):
    """The expert reference with route 15 labelled as before v3 (town01_open_lane_straight_02: type3_barricade)."""
    ref = tmp_path / "ref"
    shutil.copytree(ROOT / "results" / "reference" / "expert", ref)
    doc = json.loads((ref / "results.json").read_text())
    next(r for r in doc["_checkpoint"]["records"] if r["route_id"] == "RouteScenario_15_rep0")["device_type"] = \
        "type3_barricade"
    (ref / "results.json").write_text(json.dumps(doc))
    return ref


def test_records_are_replaced_and_everything_recomputed(tmp_path, reference):
    doc = json.loads((reference / "results.json").read_text())
    rec = next(r for r in doc["_checkpoint"]["records"] if r["route_id"] == "RouteScenario_108_rep0")
    rec = json.loads(json.dumps(rec))
    rec["scores"]["score_composed"], rec["trajectory_hash"] = 50.0, "f" * 64
    run = tmp_path / "run"
    run.mkdir()
    (run / "results.json").write_text(json.dumps({**{k: v for k, v in doc.items() if k != "_checkpoint"},
                                                  "_checkpoint": {"records": [rec]}}))
    before = json.loads((reference / "results.json").read_text())["_checkpoint"]["global_record"]
    assert splice(reference, run) == ["RouteScenario_108_rep0"]
    after = json.loads((reference / "results.json").read_text())
    recs = {r["route_id"]: r for r in after["_checkpoint"]["records"]}
    assert recs["RouteScenario_108_rep0"]["trajectory_hash"] == "f" * 64 and len(recs) == 228
    g0, g1 = before["scores_mean"]["score_composed"], after["_checkpoint"]["global_record"]["scores_mean"]["score_composed"]
    assert g1 == pytest.approx(g0 - 50.0 / 228, abs=1e-6)
    # town01_open_lane_straight_02 (routes 15-17) is labelled by what it places now: drum
    assert recs["RouteScenario_15_rep0"]["device_type"] == "drum"
    rows = {int(r["route_id"]): r for r in csv.DictReader((reference / "routes.csv").open())}
    assert rows[15]["device_type"] == "drum"
    assert float(rows[108]["driving_score"]) == pytest.approx(50.0)
    summary = json.loads((reference / "wzbench" / "summary.json").read_text())
    labels = [r["device_type"] for r in recs.values()]
    assert {k: v["routes"] for k, v in summary["by_device_type"].items()} == {t: labels.count(t) for t in set(labels)}
    assert labels.count("type3_barricade") == 4 * 3  # the four layouts that place barricades
    assert after["agent"] == "expert" and after["routes_file"] == doc["routes_file"]


def test_a_run_of_another_agent_is_refused(tmp_path, reference, capsys):
    doc = json.loads((reference / "results.json").read_text())
    run = tmp_path / "run"
    run.mkdir()
    (run / "results.json").write_text(json.dumps({**doc, "agent": "rules"}))
    assert main([str(reference), str(run)]) == 2
    assert "agent" in capsys.readouterr().err
