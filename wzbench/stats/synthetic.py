"""Synthetic result directories in the runner's results.json layout (tests and demos; no simulator needed).

`write_run(out, agent, ds, layouts)` writes `_checkpoint.records` with one record per (route, repetition):
route 3k+w is layout k under weather w; DS = RC * IP with RC and IP chosen to give the requested DS.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from wzbench import PROTOCOL

WEATHERS = ("clear_day", "foggy_dusk", "storm_night")
INFRACTION_KEYS = ("collisions_layout", "collisions_pedestrian", "collisions_vehicle", "red_light",
                   "stop_infraction", "outside_route_lanes", "min_speed_infractions",
                   "yield_emergency_vehicle_infractions", "scenario_timeouts", "route_dev", "vehicle_blocked",
                   "route_timeout")
FAMILIES = ("lane_closure", "lane_shift", "merge_detour_return", "open_lane_straight", "fork", "exit_ramp")


def fake_layouts(n: int, towns: int = 6) -> list[dict]:
    """n layouts spread over `towns` towns and the families, ids like town03_fork_02."""
    out = []
    for k in range(n):
        town = f"town{k % towns + 1:02d}"
        fam = FAMILIES[(k // towns) % len(FAMILIES)]
        out.append({"layout_id": f"{town}_{fam}_{k:02d}", "town": town, "family": fam,
                    "device_type": ("traffic_cone", "drum", "jersey_barrier")[k % 3]})
    return out


def catalogue_layouts(layout_dir: str | Path = "scenarios/layouts") -> list[dict]:
    """The real catalogue's layouts in index order (layout_id, town, family, device_type, devices xy)."""
    rows = []
    for p in sorted(Path(layout_dir).glob("*.json")):
        d = json.loads(p.read_text())
        rows.append((d["index"], {"layout_id": d["layout_id"], "town": d["town"], "family": d["family"],
                                  "device_type": d["device_type"],
                                  "devices": [(dv["x"], dv["y"]) for dv in d.get("devices", [])]}))
    return [r for _, r in sorted(rows, key=lambda t: t[0])]


def record(route: int, rep: int, layout: dict, ds: float, collisions: list[tuple[float, float]] = (),
           status: str | None = None, strikes: int = 0, length: float = 300.0) -> dict:
    ds = float(np.clip(ds, 0.0, 100.0))
    inf = {k: [] for k in INFRACTION_KEYS}
    for i, (x, y) in enumerate(collisions):
        inf["collisions_layout"].append(f"Agent collided against object with type=static.prop.trafficcone and "
                                        f"id={i} at (x={x:.3f}, y={y:.3f}, z=0.0)")
    rc = 100.0 if ds >= 50 else 2 * ds
    ip = ds / rc if rc > 0 else 1.0
    reached = rc >= 100.0
    if status is None:
        status = ("Completed" if any(inf.values()) else "Perfect") if reached else "Failed - Agent got blocked"
    key = f"RouteScenario_{route}_rep{rep}"
    w = WEATHERS[route % 3]
    return {
        "index": route, "route_id": key, "scenario_name": "WorkZone", "weather_id": w,
        "save_name": f"{key}_{layout['town']}_WorkZone", "status": status,
        "num_infractions": sum(len(v) for v in inf.values()), "infractions": inf,
        "scores": {"score_route": round(rc, 6), "score_penalty": round(ip, 6), "score_composed": round(ds, 6)},
        "meta": {"route_length": length, "duration_game": 30.0, "duration_system": 3.0},
        "town_name": layout["town"], "layout_id": layout["layout_id"], "family": layout["family"],
        "device_type": layout["device_type"], "repetition": rep, "seed": 1000 + route,
        "work_zone": {"device_strikes": {"traffic_cone": strikes} if strikes else {}, "devices_struck": strikes},
        "trajectory_hash": f"{route:08x}",
    }


def write_run(out: str | Path, agent: str, ds, layouts: list[dict], reps: int = 1, protocol: str = PROTOCOL,
              drop: set[int] = frozenset(), collisions: dict | None = None, header: dict | None = None) -> Path:
    """ds: array of shape (3 * len(layouts),) or (reps, 3 * len(layouts)); `drop`: route ids left out;
    collisions: route id -> list of (x, y)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ds = np.asarray(ds, dtype=float)
    if ds.ndim == 1:
        ds = np.tile(ds, (reps, 1))
    n = 3 * len(layouts)
    recs = []
    for route in range(n):
        if route in drop:
            continue
        for rep in range(ds.shape[0]):
            col = (collisions or {}).get(route, [])
            recs.append(record(route, rep, layouts[route // 3], ds[rep, route], col, strikes=len(col)))
    doc = {"_checkpoint": {"global_record": {}, "progress": [len(recs), n * ds.shape[0]], "records": recs},
           "entry_status": "Finished", "eligible": True, "sensors": [], "values": [], "labels": [],
           "protocol": protocol, "wzbench_version": "0.1.0", "agent": agent, "track": "MAP",
           "routes_file": "scenarios/workzoneplan228.xml", "repetitions": ds.shape[0], "base_seed": 0}
    doc.update(header or {})
    (out / "results.json").write_text(json.dumps(doc, indent=1))
    return out
