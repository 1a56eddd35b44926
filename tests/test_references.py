"""References are law: committed reference routes give their committed trajectory hashes on this install.

For every agent with a reference run under results/reference/, a spread sample of its routes is driven again
and each trajectory hash must equal the committed one. Privileged and rule-based agents: the quickest route
(fewest ticks in the reference) of each of 12 equal slices of the route ids; learned agents: the quickest route
of each half. A change that moves a reference regenerates it in the same commit (docs/reproducibility.md).

The 3-seed runs under results/reference/seeds/ (the README's "DS over seeds" column) extend a reference with
repetitions 1..K-1: repetition 0 must be the reference itself, the run must be finished, and the quickest route of
a later repetition is driven again and must give its committed hash.
"""
import json
from pathlib import Path

import pytest

from wzbench.runner.run import RunOptions, run_benchmark

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "results" / "reference"
SEEDS = REFERENCE / "seeds"
SEED_RUNS = sorted(p.parent.name for p in SEEDS.glob("*/results.json"))  # agents with a committed 3-seed run
SLICES = {"expert": 12, "map_follower": 12, "rules": 12, "bfpp_cam": 2, "bfpp_lidar": 2, "tfpp_style": 2,
          "bf_integrated": 2, "bf_distinct": 2}


def reference_records(agent: str) -> list[dict]:
    return json.loads((REFERENCE / agent / "results.json").read_text())["_checkpoint"]["records"]


def sample(records: list[dict], slices: int) -> list[dict]:
    """The record with the fewest ticks in each of `slices` equal slices of the records (in route order)."""
    n = len(records)
    return [min(records[k * n // slices:(k + 1) * n // slices], key=lambda r: (r["ticks"], r["index"]))
            for k in range(slices)]


def test_every_reference_agent_is_sampled():
    have = sorted(p.parent.name for p in REFERENCE.glob("*/results.json"))
    assert have == sorted(SLICES)


@pytest.mark.parametrize("agent", sorted(SLICES))
def test_reference_routes_reproduce_their_hashes(tmp_path, agent):
    records = reference_records(agent)
    picked = sample(records, SLICES[agent])
    ids = ",".join(str(r["route_id"].split("_")[1]) for r in picked)
    doc = json.loads((REFERENCE / agent / "results.json").read_text())
    run_benchmark(RunOptions(agent=agent, route_ids=ids, out=str(tmp_path), workers=2, progress=False,
                             seed=doc.get("base_seed", 0), tick_cap=doc.get("tick_cap", 4000)))
    got = {r["route_id"]: r for r in json.loads((tmp_path / "results.json").read_text())["_checkpoint"]["records"]}
    moved = {r["route_id"]: (r["scores"]["score_composed"], got[r["route_id"]]["scores"]["score_composed"])
             for r in picked if got[r["route_id"]]["trajectory_hash"] != r["trajectory_hash"]}
    assert moved == {}, f"{agent}: routes whose hash moved (reference DS, now DS): {moved}"


def route_number(record: dict) -> str:
    return record["route_id"].split("_")[1]


def test_every_seeds_run_extends_a_reference():
    assert SEED_RUNS and set(SEED_RUNS) <= set(SLICES), SEED_RUNS


@pytest.mark.parametrize("agent", SEED_RUNS)
def test_seeds_runs_extend_their_reference_and_reproduce(tmp_path, agent):
    doc = json.loads((SEEDS / agent / "results.json").read_text())
    records, k = doc["_checkpoint"]["records"], doc["repetitions"]
    reference = {r["route_id"]: r["trajectory_hash"] for r in reference_records(agent)}
    assert k >= 2 and len(records) == k * len(reference), f"{agent}: {len(records)} records, not finished"
    assert {r["route_id"]: r["trajectory_hash"] for r in records if r["repetition"] == 0} == reference
    later = min((r for r in records if r["repetition"] > 0), key=lambda r: (r["ticks"], r["index"]))
    kept = [r for r in records if route_number(r) == route_number(later) and r is not later]
    (tmp_path / "results.json").write_text(json.dumps({**doc, "_checkpoint": {"records": kept}}))
    run_benchmark(RunOptions(agent=agent, route_ids=route_number(later), repetitions=k, resume=True,
                             out=str(tmp_path), workers=0, progress=False, seed=doc["base_seed"],
                             tick_cap=doc["tick_cap"]))
    got = {r["route_id"]: r for r in json.loads((tmp_path / "results.json").read_text())["_checkpoint"]["records"]}
    assert got[later["route_id"]]["trajectory_hash"] == later["trajectory_hash"], (
        f"{agent} {later['route_id']}: DS {later['scores']['score_composed']} committed, "
        f"{got[later['route_id']]['scores']['score_composed']} now")
