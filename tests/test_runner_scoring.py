"""Scores, statuses, record layout and aggregates of protocol v2 (docs/running.md)."""
import json
import math

import pytest

from wzbench.runner import scoring as S
from wzbench.runner.records import RouteRecord
from wzbench.runner.status import RouteStatus

# The spec's record layout (sec. 5), in Bench2Drive's order.
SPEC_RECORD_KEYS = ["index", "route_id", "scenario_name", "weather_id", "save_name", "status", "num_infractions",
                    "infractions", "scores", "meta", "town_name"]
# Bench2Drive's RouteRecord infraction lists, in its order.
B2D_INFRACTIONS = ["collisions_layout", "collisions_pedestrian", "collisions_vehicle", "red_light", "stop_infraction",
                   "outside_route_lanes", "min_speed_infractions", "yield_emergency_vehicle_infractions",
                   "scenario_timeouts", "route_dev", "vehicle_blocked", "route_timeout"]
SPEC_LABELS = ["Avg. driving score", "Avg. route completion", "Avg. infraction penalty", "Collisions with pedestrians",
               "Collisions with vehicles", "Collisions with layout", "Red lights infractions", "Stop sign infractions",
               "Off-road infractions", "Route deviations", "Route timeouts", "Agent blocked",
               "Yield emergency vehicles infractions", "Scenario timeouts", "Min speed infractions"]


def record(route_id=3, rep=0, rc=100.0, target=True, failure=None, infractions=None, outside_pct=0.0, length=500.0,
           weather="clear_day", town="town01", **facts):
    facts = {"layout_id": "x", "family": "fork", "device_type": "drum", "trajectory_hash": "ab", **facts}
    return RouteRecord(route_id=route_id, repetition=rep, scenario_name=f"WorkZone_{route_id // 3}",
                       weather_id=weather, town=town, infractions=infractions or {}, rc=rc, outside_pct=outside_pct,
                       target_reached=target, failure=failure, route_length=length, duration_game=12.3456,
                       duration_system=0.98765, **facts).to_b2d()


def test_record_keys_follow_bench2drive_order_then_wzbench_additions():
    rec = record()
    assert list(rec)[:len(SPEC_RECORD_KEYS)] == SPEC_RECORD_KEYS
    assert list(rec)[len(SPEC_RECORD_KEYS):] == ["layout_id", "family", "device_type", "repetition", "seed", "track",
                                                 "ticks", "outside_route_lanes_pct", "work_zone", "fault", "attempts",
                                                 "video", "trajectory_hash", "timing"]
    assert "bench2drive" not in rec and list(record(bench2drive={"efficiency": 1.0}))[-1] == "bench2drive"
    assert list(rec["infractions"]) == B2D_INFRACTIONS
    assert list(rec["scores"]) == ["score_route", "score_penalty", "score_composed"]
    assert list(rec["meta"]) == ["route_length", "duration_game", "duration_system"]
    assert rec["route_id"] == "RouteScenario_3_rep0"
    assert rec["meta"] == {"route_length": 500.0, "duration_game": 12.346, "duration_system": 0.988}
    # a JSON round trip keeps the order
    assert list(json.loads(json.dumps(rec))) == list(rec)


def test_penalties_multiply_per_occurrence():
    inf = {"collisions_layout": ["a", "b"], "collisions_vehicle": ["c"], "collisions_pedestrian": ["d"],
           "outside_route_lanes": ["Agent went outside its route lanes for about 5.000 meters (10.00% ...)"]}
    sc = S.score_route(80.0, inf, 10.0)
    ip = 0.65 ** 2 * 0.6 * 0.5 * 0.9
    assert sc["score_penalty"] == round(ip, 6)
    assert sc["score_composed"] == round(80.0 * ip, 6)
    assert sc["score_route"] == 80.0


def test_route_ending_criteria_carry_no_penalty():
    inf = {"route_dev": ["x"], "vehicle_blocked": ["y"], "route_timeout": ["z"], "min_speed_infractions": ["w"]}
    assert S.score_route(40.0, inf, 0.0)["score_penalty"] == 1.0


@pytest.mark.parametrize("target,n,failure,status", [
    (True, 0, None, "Perfect"), (True, 2, None, "Completed"), (True, 1, "Agent got blocked", "Completed"),
    (False, 0, "Agent got blocked", "Failed - Agent got blocked"), (False, 0, None, "Failed"),
    (False, 3, "TickRuntime", "Failed - TickRuntime"),
])
def test_status(target, n, failure, status):
    assert RouteStatus.of(target, n, failure).text == status
    assert RouteStatus.parse(status).text == status


def test_completed_route_scores_rc_100_and_success_only_without_entries():
    clean = record()
    assert clean["status"] == "Perfect" and clean["scores"]["score_route"] == 100.0
    assert S.is_success(clean) and S.is_perfect(clean)
    hit = record(infractions={"collisions_layout": ["cone"]})
    assert hit["status"] == "Completed" and not S.is_success(hit)
    assert hit["scores"]["score_composed"] == 65.0 and not S.is_perfect(hit)
    failed = record(rc=42.5, target=False, failure="Agent deviated from the route",
                    infractions={"route_dev": ["dev"]})
    assert failed["status"] == "Failed - Agent deviated from the route"
    assert failed["scores"]["score_composed"] == 42.5 and failed["num_infractions"] == 1


def test_global_record_means_over_all_scheduled_routes_and_per_km():
    recs = [record(0, rc=100.0), record(1, rc=50.0, target=False, failure="Agent got blocked",
                                        infractions={"vehicle_blocked": ["b"], "collisions_layout": ["c"]})]
    for i, r in enumerate(recs):
        r["index"] = i
    g = S.global_record(recs, total=4)  # two routes missing: they count as 0
    assert list(g) == ["index", "route_id", "status", "infractions", "scores_mean", "scores_std_dev", "meta"]
    assert g["scores_mean"]["score_route"] == round((100 + 50) / 4, 6)
    assert g["scores_mean"]["score_composed"] == round((100 + 50 * 0.65) / 4, 6)
    ds = [100.0, 32.5, 0.0, 0.0]
    mean = sum(ds) / 4
    assert g["scores_std_dev"]["score_composed"] == round(math.sqrt(sum((x - mean) ** 2 for x in ds) / 3), 3)
    km = 0.5 * 1.0 + 0.5 * 0.5
    assert g["infractions"]["collisions_layout"] == round(1 / km, 3)
    assert g["infractions"]["vehicle_blocked"] == round(1 / km, 3)
    assert g["status"] == "Failed"
    assert g["meta"]["exceptions"] == [["RouteScenario_1_rep0", 1, "Failed - Agent got blocked"]]
    assert list(g["infractions"]) == B2D_INFRACTIONS


def test_global_outside_lanes_is_km_from_the_message_not_per_km():
    r = record(rc=100.0, infractions={"outside_route_lanes": [
        "Agent went outside its route lanes for about 250.000 meters (50.00% of the completed route)"]},
        outside_pct=50.0)
    g = S.global_record([r], total=1)
    assert g["infractions"]["outside_route_lanes"] == 0.25
    assert g["scores_std_dev"]["score_composed"] == 0


def test_leaderboard_values_and_labels_line_up():
    g = S.global_record([record()], total=1)
    values = S.leaderboard_values(g)
    assert list(S.LABELS) == SPEC_LABELS
    assert len(values) == 15 and all(isinstance(v, str) for v in values)
    assert values[0] == str(g["scores_mean"]["score_composed"])
    assert values[8] == str(g["infractions"]["outside_route_lanes"])  # Off-road infractions
    assert values[10] == str(g["infractions"]["route_timeout"])


def test_entry_status():
    ok = record()
    crashed = record(1, rc=0.0, target=False, failure="Simulation crashed")
    rejected = record(2, rc=0.0, target=False, failure="Agent's sensors were invalid")
    assert S.entry_status([ok], 2) == "Started"
    assert S.entry_status([ok], 1) == "Finished"
    assert S.entry_status([ok, crashed], 2) == "Crashed"
    assert S.entry_status([ok, rejected], 2) == "Rejected"
    assert S.ELIGIBLE["Finished"] and not S.ELIGIBLE["Crashed"]


def test_summary_blocks_count_missing_and_crashed_per_group():
    recs = [record(0, weather="clear_day"), record(1, rc=0.0, target=False, failure="Simulation crashed",
                                                   weather="foggy_dusk")]
    schedule = [{"route_id": f"RouteScenario_{i}_rep0", "weather_id": w, "town_name": "town01", "family": "fork",
                 "device_type": "drum"} for i, w in enumerate(["clear_day", "foggy_dusk", "storm_night"])]
    s = S.summary(recs, schedule)
    for key in ("driving_score", "route_completion", "infraction_penalty", "success_rate", "perfect_rate",
                "collisions", "routes", "missing", "crashed"):
        assert key in s
    assert s["routes"] == 3 and s["missing"] == 1 and s["crashed"] == 1
    assert s["driving_score"] == round(100 / 3, 3)
    assert s["success_rate"] == round(100 / 3, 3)
    assert s["by_weather"]["storm_night"]["missing"] == 1 and s["by_weather"]["storm_night"]["driving_score"] == 0
    assert s["by_weather"]["clear_day"]["driving_score"] == 100.0
    assert set(s) >= {"by_weather", "by_town", "by_family", "by_device_type"}


def bench2drive_merge(files):
    """Bench2Drive's merge tool (tools/merge_route_json.py), as it reads the files."""
    merged, ds, success = [], [], 0
    for data in files:
        for rd in data["_checkpoint"]["records"]:
            rd.pop("index")
            merged.append(rd)
            ds.append(rd["scores"]["score_composed"])
            if rd["status"] in ("Completed", "Perfect"):
                if all(not v or k == "min_speed_infractions" for k, v in rd["infractions"].items()):
                    success += 1
    return {"driving score": sum(ds) / len(ds), "success rate": success / len(ds), "eval num": len(ds)}


def test_bench2drive_merge_tool_reads_our_records():
    recs = [record(0), record(1, rc=30.0, target=False, failure="Agent got blocked",
                                 infractions={"vehicle_blocked": ["x"]})]
    data = json.loads(json.dumps({"_checkpoint": {"records": recs}}))
    out = bench2drive_merge([data])
    assert out == {"driving score": 65.0, "success rate": 0.5, "eval num": 2}


def test_route_keys_round_trip():
    assert S.parse_route_key(S.route_key(17, 2)) == (17, 2)
