"""Splice a run on some routes into a reference run, and relabel every record from the current layouts.

    python benchmarks/splice_reference.py results/reference/expert /tmp/expert_changed

Records of RUN replace the reference's records with the same route key (route id + repetition); every record's
`family` and `device_type` are then read again from the layouts its route names (so a relabelled layout's routes
are counted under the right device type); results.json, routes.csv and wzbench/summary.json are rewritten by the
runner's own code (wzbench.runner.results.ResultsStore), so the global record, leaderboard values and every
breakdown are recomputed, never edited by hand. The reference's header is kept; its provenance becomes the run's
and the old one goes to `provenance_previous` (as `--resume` does). RUN must come from the same agent, base seed,
tick cap and repetitions.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from wzbench.errors import InputError  # noqa: E402
from wzbench.runner.results import RESULTS, ROUTES_CSV, SUMMARY, ResultsStore, summary_path  # noqa: E402
from wzbench.scenarios.layout_io import layout_path, layouts_dir_of  # noqa: E402
from wzbench.scenarios.routes_xml import load_routes  # noqa: E402

MATCH = ("agent", "base_seed", "tick_cap", "repetitions")


def _results(folder: Path) -> dict:
    path = folder / RESULTS
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(str(path), "<file>", f"cannot read a results.json here ({exc})") from None


def schedule_for(routes_file: Path, repetitions: int, layouts_dir: Path | None = None) -> list[dict]:
    """The runner's schedule over every route of `routes_file`, with each layout's current family and label."""
    root = layouts_dir or layouts_dir_of(routes_file)
    meta: dict[str, dict] = {}
    out = []
    for e in load_routes(routes_file):
        if e.layout_id not in meta:
            lay = json.loads(layout_path(e.layout_id, root, str(routes_file), "layout").read_text())
            meta[e.layout_id] = {"family": lay["family"], "device_type": lay["device_type"]}
        for rep in range(repetitions):
            out.append({"route_id": f"RouteScenario_{e.route_id}_rep{rep}", "weather_id": e.weather_id,
                        "town_name": e.town, **meta[e.layout_id], "layout_id": e.layout_id})
    return out


def splice(reference: Path, run: Path, root: Path = ROOT) -> list[str]:
    """Splice `run` into `reference` (in place); returns the route keys replaced."""
    ref, new = _results(reference), _results(run)
    for key in MATCH:
        if ref.get(key) != new.get(key):
            raise InputError(str(run / RESULTS), key, f"{new.get(key)!r} but the reference has {ref.get(key)!r} "
                                                      "(allowed: the same)")
    routes_file = root / ref["routes_file"]
    schedule = schedule_for(routes_file, int(ref["repetitions"]))
    by_key = {s["route_id"]: s for s in schedule}
    records = {r["route_id"]: r for r in ref["_checkpoint"]["records"]}
    replaced = []
    for r in new["_checkpoint"]["records"]:
        if r["route_id"] not in by_key:
            raise InputError(str(run / RESULTS), r["route_id"], "not a route of the reference's route file")
        records[r["route_id"]] = r
        replaced.append(r["route_id"])
    for key, rec in records.items():
        rec["family"], rec["device_type"] = by_key[key]["family"], by_key[key]["device_type"]
    header = {k: v for k, v in ref.items() if k not in ("_checkpoint", "entry_status", "eligible", "sensors",
                                                          "values", "labels", "wzbench_version")}
    if new.get("provenance") and new["provenance"] != ref.get("provenance"):
        header["provenance_previous"] = list(ref.get("provenance_previous") or []) + [ref.get("provenance")]
        header["provenance"] = new["provenance"]
    with tempfile.TemporaryDirectory() as tmp:
        store = ResultsStore(tmp, header, [{k: v for k, v in s.items() if k != "layout_id"} for s in schedule],
                             resume=False)
        for key, rec in records.items():
            rec["index"] = store.order[key]
            store.records[key] = rec
        store.sensors = list(ref.get("sensors") or [])
        store.write()
        target = summary_path(reference)  # a folder written before wzbench/summary.json keeps its summary there
        for name, dest in ((RESULTS, reference / RESULTS), (ROUTES_CSV, reference / ROUTES_CSV),
                           (SUMMARY, target)):
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(Path(tmp) / name, dest)
    return replaced


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reference", help="reference run folder (results/reference/<agent>)")
    ap.add_argument("run", nargs="?", default=None, help="run folder whose records replace the reference's (leave "
                                                          "out to relabel only)")
    args = ap.parse_args(argv)
    try:
        run = Path(args.run) if args.run else Path(args.reference)
        replaced = splice(Path(args.reference), run)
    except InputError as exc:
        print(f"splice_reference: error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.reference}: {len(replaced) if args.run else 0} records replaced, labels from the current layouts")
    return 0


if __name__ == "__main__":
    sys.exit(main())
