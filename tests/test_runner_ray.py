"""--executor ray on a local Ray instance gives the same records as the local pool (needs the `ray` extra)."""
import json
from pathlib import Path

import pytest

from wzbench.runner.results import without_wall_clock
from wzbench.runner.run import RunOptions, run_benchmark

ray = pytest.importorskip("ray", reason="the optional extra `ray` is not installed")

ROOT = Path(__file__).resolve().parents[1]
ROUTES = str(ROOT / "scenarios" / "workzoneplan228.xml")


def records(out):
    return without_wall_clock(json.loads((Path(out) / "results.json").read_text()))["_checkpoint"]["records"]


def test_ray_executor_matches_in_process(tmp_path):
    _, code = run_benchmark(RunOptions(agent="expert", routes=ROUTES, route_ids="0,4", executor="ray", workers=2,
                                       out=str(tmp_path / "ray"), progress=False))
    assert code == 0
    run_benchmark(RunOptions(agent="expert", routes=ROUTES, route_ids="0,4", workers=0, out=str(tmp_path / "local"),
                             progress=False))
    got = records(tmp_path / "ray")
    assert [r["route_id"] for r in got] == ["RouteScenario_0_rep0", "RouteScenario_4_rep0"]
    assert got == records(tmp_path / "local")
