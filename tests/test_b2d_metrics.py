"""Bench2Drive's tools on a wzbench run folder: only results.json at the top, per-route metric_info.json at 10 Hz in
Bench2Drive's layout, min-speed events that leave the driving score alone, and Driving Efficiency / Smoothness in
the summary equal to Bench2Drive's formulas recomputed here from the files. Bench2Drive's own tools are run
against a folder by benchmarks/check_bench2drive_tools.py (it needs a Bench2Drive checkout, which is not ours to
ship)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import savgol_filter

from wzbench.runner.b2d import MIN_SPEED_TEXT, B2DRecorder
from wzbench.runner.results import summary_path
from wzbench.runner.records import RouteRecord

ROOT = Path(__file__).resolve().parents[1]
KEYS = {"acceleration", "angular_velocity", "forward_vector", "right_vector", "location", "rotation", "speed",
        "surrounding_speeds"}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from wzbench.runner.run import RunOptions, run_benchmark

    out = tmp_path_factory.mktemp("b2d")
    run_benchmark(RunOptions(agent="expert", routes=str(ROOT / "scenarios" / "workzoneplan228.xml"), route_ids="0,3",
                             out=str(out), workers=0, progress=False))
    return out, json.loads((out / "results.json").read_text())["_checkpoint"]["records"]


def _efficiency(records) -> float:
    per = []
    for r in records:
        vals = [float(m.rstrip("%")) for t in r["infractions"]["min_speed_infractions"]
                for m in re.findall(r"\d+\.?\d*%", t)]
        vals = [v for v in vals if v <= 1000]
        if vals:
            per.append(np.mean(vals))
    return float(np.mean(per))


def _comfort(rows) -> bool:
    """nuPlan's comfort bounds on savgol-filtered signals, as Bench2Drive applies them (window 7, order 2)."""
    w = min(7, len(rows))
    acc = np.array([r["acceleration"][:2] for r in rows])
    f, rt = np.array([r["forward_vector"][:2] for r in rows]), np.array([r["right_vector"][:2] for r in rows])
    z = np.unwrap(np.array([r["angular_velocity"][2] for r in rows]), period=2 * np.pi)
    sg = lambda v, d=0: savgol_filter(v, w, 2, deriv=d, delta=0.1)  # noqa: E731
    lon, lat, mag = sg(np.sum(acc * f, 1)), sg(np.sum(acc * rt, 1)), sg(np.linalg.norm(acc, axis=1))
    checks = [(lon, -4.05, 2.40), (lat, -4.89, 4.89), (sg(mag, 1), -8.37, 8.37), (sg(lon, 1), -4.13, 4.13),
              (sg(z), -1.93, 1.93), (sg(z), -0.95, 0.95)]
    return all(np.all((v > lo) & (v < hi)) for v, lo, hi in checks)


def _smoothness(out: Path, records) -> float:
    shares = []
    for r in records:
        rows = list(json.loads((out / r["save_name"] / "metric_info.json").read_text()).values())
        if len(rows) <= 20:
            shares.append(float(_comfort(rows)))
        else:
            segs = [rows[i:i + 20] for i in range(0, len(rows) - 19, 20)]
            shares.append(np.mean([_comfort(s) for s in segs]))
    return float(np.mean(shares))


def test_folder_layout_and_metric_info(run):
    out, records = run
    assert sorted(p.name for p in out.glob("*.json")) == ["results.json"]
    for r in records:
        info = json.loads((out / r["save_name"] / "metric_info.json").read_text())
        ticks = [int(k) for k in info]
        assert set(np.diff(ticks)) == {2}  # 10 Hz of the 20 Hz ticks
        first = next(iter(info.values()))
        assert set(first) == KEYS and len(first["rotation"]) == 3
        last = list(info.values())[-1]
        assert np.hypot(*last["forward_vector"][:2]) == pytest.approx(1.0)
        assert r["infractions"]["min_speed_infractions"]
        assert all(re.search(r"\b\d+\.?\d*%", t) for t in r["infractions"]["min_speed_infractions"])


def test_summary_equals_bench2drives_formulas(run):
    out, records = run
    s = json.loads(summary_path(out).read_text())
    assert s["driving_efficiency"] == pytest.approx(_efficiency(records), rel=1e-9)
    assert s["driving_smoothness"] == pytest.approx(_smoothness(out, records), rel=1e-9)


def test_min_speed_checkpoints_against_the_traffic():
    """Ego at 5 m/s along a 100 m route beside traffic at 10 m/s: every checkpoint reads 50 %."""
    route = np.column_stack([np.arange(0.0, 101.0), np.zeros(101)])
    rec = B2DRecorder(route, checkpoints=4)
    x, tick = 0.0, 0
    while x < 100.0:
        tick += 1
        x += 5.0 * 0.05
        rec.update(tick, x, 0.0, 0.0, 5.0, [10.0, 10.0])
    events = rec.min_speed_events()
    assert events == [MIN_SPEED_TEXT.format(50.0)] * 4
    alone = B2DRecorder(route, checkpoints=4)
    for t in range(1, 500):
        alone.update(t, min(100.0, t * 0.25), 0.0, 0.0, 5.0, [])
    assert alone.min_speed_events() == [MIN_SPEED_TEXT.format(100.0)] * 4


def test_min_speed_events_leave_score_and_status_alone():
    base = dict(route_id=0, repetition=0, scenario_name="WorkZone_0", weather_id="clear_day", town="town01",
                rc=100.0, outside_pct=0.0, target_reached=True, failure=None, route_length=500.0, duration_game=40.0,
                duration_system=1.0)
    a = RouteRecord(infractions={}, **base).to_b2d()
    b = RouteRecord(infractions={"min_speed_infractions": [MIN_SPEED_TEXT.format(42.0)]}, **base).to_b2d()
    assert a["scores"] == b["scores"] and a["status"] == b["status"] == "Perfect"
    assert b["num_infractions"] == 1  # counted, as Bench2Drive counts it


def test_summary_leaves_the_metrics_out_of_a_run_mixing_old_and_new_records(run):
    from wzbench.runner.results import b2d_summary

    _, recs = run
    assert b2d_summary(recs)["driving_smoothness"] is not None
    old = [{k: v for k, v in r.items() if k != "bench2drive"} if i == 0 else r for i, r in enumerate(recs)]
    assert b2d_summary(old) == {"driving_efficiency": None, "driving_smoothness": None}
    never_driven = [{**r, "ticks": 0} if i == 0 else r for i, r in enumerate(old)]  # a fault record: no metrics
    assert b2d_summary(never_driven)["driving_smoothness"] is not None
