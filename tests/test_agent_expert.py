"""Reference agents on one catalogue route per scenario family: the expert drives them cleanly, the map
follower (stale HD map) scores clearly lower where the work zone changes its lane."""
import json
from pathlib import Path

import pytest

from wzbench.runner.run import RunOptions, run_benchmark
from wzbench.scenarios.routes_xml import load_routes

ROOT = Path(__file__).resolve().parents[1]
ROUTES = ROOT / "scenarios" / "workzoneplan228.xml"


def one_route_per_family():
    picked = {}
    for e in load_routes(ROUTES):
        fam = json.loads((ROOT / "scenarios" / "layouts" / f"{e.layout_id}.json").read_text())["family"]
        picked.setdefault(fam, e.route_id)
    return picked


@pytest.fixture(scope="module")
def families():
    return one_route_per_family()


def run(tmp_path, agent, ids):
    summary, _ = run_benchmark(RunOptions(agent=agent, routes=str(ROUTES), route_ids=",".join(map(str, ids)),
                                          out=str(tmp_path), workers=0, progress=False, tick_cap=2000))
    recs = json.loads((tmp_path / "results.json").read_text())["_checkpoint"]["records"]
    return summary, {r["family"]: r for r in recs}


def test_expert_is_perfect_on_every_family(tmp_path, families):
    assert len(families) == 7
    summary, recs = run(tmp_path, "expert", sorted(families.values()))
    for fam, r in recs.items():
        assert r["scores"]["score_composed"] >= 95.0, (fam, r["status"], r["infractions"])
        wz = r["work_zone"]
        assert wz["devices_struck"] == 0 and wz["time_in_closed_area"] == 0.0
        assert wz["zone_mean_speed"] <= wz["zone_speed_limit"] * 1.01
        assert wz["min_device_clearance"] is None or wz["min_device_clearance"] > 0.2
    assert summary["driving_score"] >= 95.0


def test_map_follower_fails_where_the_zone_moves_its_lane(tmp_path, families):
    ids = [families[f] for f in ("merge_detour_return", "lane_shift_return", "lane_closure_merge")]
    summary, recs = run(tmp_path, "map_follower", ids)
    detour = recs["merge_detour_return"]
    assert detour["work_zone"]["devices_struck"] > 0
    assert detour["scores"]["score_composed"] < 50.0
    assert summary["driving_score"] < 70.0
