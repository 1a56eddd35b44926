"""Scores, statuses and records exactly as Bench2Drive writes them (docs/running.md).

Pure functions over plain dicts: a route record is built once per route from the criteria's outcome; the global
record, the 15 leaderboard values and the wzbench summary are recomputed from all records whenever the results
file is rewritten.
"""
from __future__ import annotations

import math
from collections import defaultdict

from wzbench.runner.status import RouteStatus

ROUND_SCORE = 6
ROUND_META = 3

# Bench2Drive's infraction keys, in its RouteRecord order (PENALTY_NAME_DICT values, then route_timeout).
INFRACTION_KEYS = (
    "collisions_layout",
    "collisions_pedestrian",
    "collisions_vehicle",
    "red_light",
    "stop_infraction",
    "outside_route_lanes",
    "min_speed_infractions",
    "yield_emergency_vehicle_infractions",
    "scenario_timeouts",
    "route_dev",
    "vehicle_blocked",
    "route_timeout",
)
PENALTY_PER_OCCURRENCE = {
    "collisions_pedestrian": 0.50,
    "collisions_vehicle": 0.60,
    "collisions_layout": 0.65,
    "red_light": 0.70,
    "stop_infraction": 0.80,
    "scenario_timeouts": 0.70,
    "yield_emergency_vehicle_infractions": 0.70,
}
# Bench2Drive's RouteRecord keys, in order; wzbench's additions follow them.
RECORD_KEYS = ("index", "route_id", "scenario_name", "weather_id", "save_name", "status", "num_infractions",
               "infractions", "scores", "meta", "town_name")
GLOBAL_KEYS = ("index", "route_id", "status", "infractions", "scores_mean", "scores_std_dev", "meta")
LABELS = (
    "Avg. driving score",
    "Avg. route completion",
    "Avg. infraction penalty",
    "Collisions with pedestrians",
    "Collisions with vehicles",
    "Collisions with layout",
    "Red lights infractions",
    "Stop sign infractions",
    "Off-road infractions",
    "Route deviations",
    "Route timeouts",
    "Agent blocked",
    "Yield emergency vehicles infractions",
    "Scenario timeouts",
    "Min speed infractions",
)
_VALUE_KEYS = ("collisions_pedestrian", "collisions_vehicle", "collisions_layout", "red_light", "stop_infraction",
               "outside_route_lanes", "route_dev", "route_timeout", "vehicle_blocked",
               "yield_emergency_vehicle_infractions", "scenario_timeouts", "min_speed_infractions")
ENTRY_STATUSES = ("Started", "Finished", "Crashed", "Rejected", "Invalid")
ELIGIBLE = {"Started": False, "Finished": True, "Rejected": False, "Crashed": False, "Invalid": False}
PERFECT_DS = 99.9


def empty_infractions() -> dict[str, list[str]]:
    return {k: [] for k in INFRACTION_KEYS}


def route_key(route_id: int, repetition: int) -> str:
    return f"RouteScenario_{int(route_id)}_rep{int(repetition)}"


def parse_route_key(key: str) -> tuple[int, int]:
    """'RouteScenario_7_rep1' -> (7, 1)."""
    head, _, rep = key.rpartition("_rep")
    return int(head.split("_")[1]), int(rep)


def score_route(rc: float, infractions: dict[str, list[str]], outside_pct: float) -> dict[str, float]:
    """score_route = RC, score_penalty = product of the per-occurrence factors and (1 - outside %)."""
    ip = 1.0
    for key, factor in PENALTY_PER_OCCURRENCE.items():
        ip *= factor ** len(infractions.get(key, ()))
    if infractions.get("outside_route_lanes"):
        ip *= 1.0 - outside_pct / 100.0
    return {"score_route": round(rc, ROUND_SCORE), "score_penalty": round(ip, ROUND_SCORE),
            "score_composed": round(max(rc * ip, 0.0), ROUND_SCORE)}


def is_success(record: dict) -> bool:
    """Bench2Drive success: Completed/Perfect and no infraction list (but min speed) has entries."""
    if not status_of(record).reached:
        return False
    return all(not v for k, v in record["infractions"].items() if k != "min_speed_infractions")


def is_perfect(record: dict) -> bool:
    return record["scores"]["score_composed"] >= PERFECT_DS


def status_of(record: dict) -> RouteStatus:
    return RouteStatus.parse(record["status"])


def is_crashed(record: dict) -> bool:
    return status_of(record).crashed


def _outside_km(record: dict) -> float:
    msgs = record["infractions"]["outside_route_lanes"]
    return float(msgs[0].split(" ")[8]) / 1000.0 if msgs else 0.0


def global_record(records: list[dict], total: int) -> dict:
    """Bench2Drive's GlobalRecord: means over all `total` scheduled routes (missing count as 0), sample std,
    infractions per km driven, failed routes under meta.exceptions."""
    n = max(int(total), 1)
    keys = ("score_composed", "score_route", "score_penalty")
    values = {k: [r["scores"][k] for r in records] + [0.0] * max(0, n - len(records)) for k in keys}
    mean = {k: round(sum(v) / n, ROUND_SCORE) for k, v in values.items()}
    if n == 1:
        std = {k: 0 for k in keys}
    else:
        std = {k: round(math.sqrt(sum((x - mean[k]) ** 2 for x in v) / (n - 1)), ROUND_META) for k, v in values.items()}
    status = "Perfect"
    exceptions = []
    for r in records:
        result = status_of(r).outcome.value
        if result == "Failed":
            exceptions.append([r["route_id"], r["index"], r["status"]])
            status = "Failed"
        elif status == "Perfect" and result != "Perfect":
            status = result
    if len(records) < total:
        status = "Failed"
    km = max(sum(r["meta"]["route_length"] / 1000.0 * r["scores"]["score_route"] / 100.0 for r in records), 0.001)
    inf = {}
    for key in INFRACTION_KEYS:
        if key == "outside_route_lanes":
            inf[key] = round(sum(_outside_km(r) for r in records), ROUND_META)
        else:
            inf[key] = round(sum(len(r["infractions"][key]) for r in records) / km, ROUND_META)
    return {
        "index": -1,
        "route_id": -1,
        "status": status,
        "infractions": inf,
        "scores_mean": mean,
        "scores_std_dev": std,
        "meta": {"total_length": round(sum(r["meta"]["route_length"] for r in records), ROUND_META),
                 "duration_game": round(sum(r["meta"]["duration_game"] for r in records), ROUND_META),
                 "duration_system": round(sum(r["meta"]["duration_system"] for r in records), ROUND_META),
                 "exceptions": exceptions},
    }


def leaderboard_values(g: dict) -> list[str]:
    m = g["scores_mean"]
    return [str(m["score_composed"]), str(m["score_route"]), str(m["score_penalty"])] + \
        [str(g["infractions"][k]) for k in _VALUE_KEYS]


def entry_status(records: list[dict], total: int) -> str:
    if len(records) < total:
        return "Started"
    status = "Finished"
    for r in records:
        if status_of(r).crashed:
            status = "Crashed"
        elif status_of(r).rejected:
            status = "Rejected"
    return status


# ------------------------------------------------------------------------------------------------ summary
def _block(records: list[dict], scheduled: int) -> dict:
    """Aggregate block: means over `scheduled` routes (missing as 0), rates in percent."""
    n = max(scheduled, 1)
    crashed = sum(1 for r in records if is_crashed(r))
    coll = {k: sum(len(r["infractions"][f"collisions_{k}"]) for r in records) for k in ("layout", "vehicle", "pedestrian")}
    strikes: dict[str, int] = defaultdict(int)
    for r in records:
        for t, c in r.get("work_zone", {}).get("device_strikes", {}).items():
            strikes[t] += c
    ds = [r["scores"]["score_composed"] for r in records] + [0.0] * max(0, scheduled - len(records))
    mean_ds = sum(ds) / n
    std_ds = math.sqrt(sum((x - mean_ds) ** 2 for x in ds) / (n - 1)) if n > 1 else 0.0
    km = max(sum(r["meta"]["route_length"] / 1000.0 * r["scores"]["score_route"] / 100.0 for r in records), 0.001)
    return {
        "routes": scheduled,
        "evaluated": len(records) - crashed,
        "missing": max(0, scheduled - len(records)),
        "crashed": crashed,
        "driving_score": round(mean_ds, 3),
        "driving_score_std": round(std_ds, 3),
        "route_completion": round(sum(r["scores"]["score_route"] for r in records) / n, 3),
        "infraction_penalty": round(sum(r["scores"]["score_penalty"] for r in records) / n, 3),
        "success_rate": round(100.0 * sum(is_success(r) for r in records) / n, 3),
        "perfect_rate": round(100.0 * sum(is_perfect(r) for r in records) / n, 3),
        "collisions": sum(coll.values()),
        "collisions_by_class": coll,
        "collisions_per_km": round(sum(coll.values()) / km, 3),
        "device_strikes": sum(strikes.values()),
        "device_strikes_by_type": dict(sorted(strikes.items())),
        "km_driven": round(km, 3),
        "statuses": dict(sorted(_count(r["status"] for r in records).items())),
    }


def _count(items) -> dict[str, int]:
    out: dict[str, int] = defaultdict(int)
    for it in items:
        out[it] += 1
    return out


BREAKDOWNS = (("weather", "weather_id"), ("town", "town_name"), ("family", "family"), ("device_type", "device_type"))


def summary(records: list[dict], schedule: list[dict]) -> dict:
    """wzbench summary: the overall block plus the same per weather, town, scenario family and device type.

    `schedule` holds one dict per scheduled (route, repetition) with the breakdown fields, so that routes with
    no record yet count as missing in their groups too.
    """
    by_key = {r["route_id"]: r for r in records}
    out = _block(records, len(schedule))
    for name, field in BREAKDOWNS:
        groups: dict[str, list[dict]] = defaultdict(list)
        sizes: dict[str, int] = defaultdict(int)
        for s in schedule:
            g = str(s[field])
            sizes[g] += 1
            if s["route_id"] in by_key:
                groups[g].append(by_key[s["route_id"]])
        out[f"by_{name}"] = {g: _block(groups[g], sizes[g]) for g in sorted(sizes)}
    spread = repetition_spread(records)
    if spread is not None:
        out["repetitions"] = spread
    return out


def _std(values: list[float]) -> float:
    n = len(values)
    if n < 2:
        return 0.0
    m = sum(values) / n
    return math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1))


def repetition_spread(records: list[dict]) -> dict | None:
    """DS across repetitions (each a seed of its own), when records hold more than one repetition.

    Overall: the mean DS of each repetition over its routes, their mean and sample standard deviation (the
    spread of the headline number). Per route: mean, sample std, min and max of its DS over its repetitions.
    """
    by_rep: dict[int, list[float]] = defaultdict(list)
    by_route: dict[int, list[float]] = defaultdict(list)
    for r in records:
        route, rep = parse_route_key(r["route_id"])
        ds = r["scores"]["score_composed"]
        by_rep[rep].append(ds)
        by_route[route].append(ds)
    if len(by_rep) < 2:
        return None
    overall = [sum(v) / len(v) for _, v in sorted(by_rep.items())]
    per_route = {str(k): {"mean": round(sum(v) / len(v), 3), "std": round(_std(v), 3), "min": min(v), "max": max(v),
                          "repetitions": len(v)} for k, v in sorted(by_route.items())}
    stds = [p["std"] for p in per_route.values() if p["repetitions"] > 1]
    return {
        "repetitions": len(by_rep),
        "driving_score_by_repetition": [round(v, 3) for v in overall],
        "driving_score_mean": round(sum(overall) / len(overall), 3),
        "driving_score_spread": round(_std(overall), 3),
        "route_std_mean": round(sum(stds) / len(stds), 3) if stds else 0.0,
        "routes_with_range_over_10": sum(1 for p in per_route.values() if p["max"] - p["min"] > 10.0),
        "by_route": per_route,
    }
