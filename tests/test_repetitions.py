"""--repetitions K: each route driven under K seeds; the summary gives DS with its spread across them."""
import json
import statistics

from wzbench.runner.run import RunOptions, run_benchmark
from wzbench.runner.scoring import repetition_spread


def test_the_summary_states_the_spread_across_repetitions(tmp_path, capsys):
    summary, code = run_benchmark(RunOptions(agent="map_follower", route_ids="0,3", repetitions=3, out=str(tmp_path),
                                             workers=0, progress=False, tick_cap=400))
    records = json.loads((tmp_path / "results.json").read_text())["_checkpoint"]["records"]
    rep = summary["repetitions"]
    assert rep["repetitions"] == 3 and len(rep["driving_score_by_repetition"]) == 3
    per_rep = [statistics.mean(r["scores"]["score_composed"] for r in records if r["route_id"].endswith(f"_rep{k}"))
               for k in range(3)]
    assert rep["driving_score_by_repetition"] == [round(v, 3) for v in per_rep]
    assert rep["driving_score_spread"] == round(statistics.stdev(per_rep), 3)
    route0 = [r["scores"]["score_composed"] for r in records if r["route_id"].startswith("RouteScenario_0_")]
    assert rep["by_route"]["0"]["std"] == round(statistics.stdev(route0), 3)
    assert len({r["seed"] for r in records}) == 6  # a seed per (route, repetition)
    assert "across 3 repetitions (seeds): DS" in capsys.readouterr().out


def test_one_repetition_has_no_spread_block():
    rec = {"route_id": "RouteScenario_0_rep0", "scores": {"score_composed": 50.0}}
    assert repetition_spread([rec]) is None
