"""Reference numbers of a route subset, from the committed 228-route reference runs (no new runs).

A route's seed depends only on the base seed, its id and its repetition (wzbench.runner.run.derive_seed), so a
run of the subset gives the same records as those routes of the reference run. This script takes those records
from every `results/reference/<agent>/results.json`, aggregates them with the runner's own summary
(wzbench.runner.scoring.summary, the numbers `wzbench run` prints and `wzbench report` tabulates) and prints a
Markdown table, with each agent's DS over all 228 routes beside it.

    python benchmarks/subset_reference.py [--subset scenarios/subsets/mini.txt] [--reference results/reference]
                                          [--readme README.md]

`--readme` rewrites the table between the `<!-- mini-reference:begin -->` and `<!-- mini-reference:end -->`
lines of that file (run it after regenerating a reference run).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

BEGIN = "<!-- mini-reference:begin -->"
END = "<!-- mini-reference:end -->"
COLUMNS = ("agent", "track", "DS", "RC", "IP", "SR %", "Perfect %", "collisions", "device strikes",
           "routes (missing / crashed)", "wall s / route", "DS, all 228 routes")


def read_subset(path: str | Path) -> list[int]:
    """Route ids of a subset file: one line of comma-separated integers."""
    text = Path(path).read_text().strip()
    return [int(tok) for tok in text.split(",") if tok.strip()]


def subset_schedule(ids: list[int], routes_xml: Path) -> list[dict]:
    """The runner's schedule entries (repetition 0) of the subset's routes, as `wzbench run` builds them."""
    from wzbench.runner import scoring
    from wzbench.scenarios.routes_xml import load_routes

    layouts = routes_xml.parent / "layouts"
    schedule = []
    for e in load_routes(routes_xml, ",".join(map(str, ids))):
        meta = json.loads((layouts / f"{e.layout_id}.json").read_text())
        schedule.append({"route_id": scoring.route_key(e.route_id, 0), "weather_id": e.weather_id,
                         "town_name": e.town, "family": meta["family"], "device_type": meta["device_type"]})
    return schedule


def subset_row(run_dir: Path, schedule: list[dict]) -> dict:
    """One table row: the runner's summary over the scheduled records of one reference run (missing ones count
    as missing, as in a run)."""
    from wzbench.runner import scoring
    from wzbench.runner.results import summary_path

    doc = json.loads((run_dir / "results.json").read_text())
    wanted = {s["route_id"] for s in schedule}
    records = [r for r in doc["_checkpoint"]["records"] if r["route_id"] in wanted]
    s = scoring.summary(records, schedule)
    full = json.loads(summary_path(run_dir).read_text())
    walls = [r["meta"]["duration_system"] for r in records]
    return {
        "agent": doc.get("agent", run_dir.name), "track": doc.get("track") or "-",
        "DS": f"{s['driving_score']:.2f} +- {s['driving_score_std']:.2f}", "RC": f"{s['route_completion']:.2f}",
        "IP": f"{s['infraction_penalty']:.3f}", "SR %": f"{s['success_rate']:.1f}",
        "Perfect %": f"{s['perfect_rate']:.1f}", "collisions": str(s["collisions"]),
        "device strikes": str(s["device_strikes"]),
        "routes (missing / crashed)": f"{s['routes']} ({s['missing']} / {s['crashed']})",
        "wall s / route": f"{sum(walls) / len(walls):.2f}" if walls else "-",
        "DS, all 228 routes": f"{full['driving_score']:.2f}", "_ds": s["driving_score"]}


def table(reference: Path, ids: list[int], routes_xml: Path) -> str:
    from wzbench.runner.results import summary_path

    runs = sorted(d for d in reference.iterdir() if (d / "results.json").is_file() and summary_path(d).is_file())
    schedule = subset_schedule(ids, routes_xml)
    rows = sorted((subset_row(d, schedule) for d in runs), key=lambda r: -r["_ds"])
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(r[c] for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines)


def replace_block(text: str, block: str) -> str:
    head, sep, rest = text.partition(BEGIN)
    _, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        raise SystemExit(f"error: the file has no {BEGIN} ... {END} block")
    return f"{head}{BEGIN}\n{block}\n{END}{tail}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--subset", default=str(ROOT / "scenarios/subsets/mini.txt"))
    p.add_argument("--reference", default=str(ROOT / "results/reference"))
    p.add_argument("--routes", default=str(ROOT / "scenarios/workzoneplan228.xml"))
    p.add_argument("--readme", default=None, help="rewrite the mini-reference block of this Markdown file")
    a = p.parse_args(argv)
    text = table(Path(a.reference), read_subset(a.subset), Path(a.routes))
    print(text)
    if a.readme:
        path = Path(a.readme)
        path.write_text(replace_block(path.read_text(), text))
        print(f"wrote the table into {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
