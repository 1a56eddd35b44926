"""`wzbench report DIR...`: a leaderboard table (Markdown) over any number of run directories.

Reads each run's `summary.json` (and `routes.csv` for the wall time per route); the mean is always over all
scheduled routes, and the table says how many were missing or crashed.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

from wzbench.errors import InputError

COLUMNS = ("agent", "track", "DS", "RC", "IP", "SR %", "Perfect %", "collisions", "device strikes",
           "routes (missing / crashed)", "wall s / route")


def load_summary(run_dir: str | Path) -> dict:
    path = Path(run_dir) / "summary.json"
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(str(path), "<file>", "no summary.json (run `wzbench run ... --out DIR` first)") from None
    except json.JSONDecodeError as exc:
        raise InputError(str(path), f"<json line {exc.lineno}>", f"not valid JSON ({exc.msg})") from None
    for key in ("driving_score", "route_completion", "infraction_penalty", "success_rate", "routes"):
        if not isinstance(doc.get(key), (int, float)):
            raise InputError(str(path), key, "missing or not a number")
    return doc


def wall_per_route(run_dir: str | Path) -> float | None:
    path = Path(run_dir) / "routes.csv"
    if not path.exists():
        return None
    with path.open() as fh:
        vals = [float(r["duration_system"]) for r in csv.DictReader(fh) if r.get("duration_system")]
    return sum(vals) / len(vals) if vals else None


def leaderboard_rows(dirs: list[str | Path]) -> list[dict]:
    rows = []
    for d in dirs:
        s = load_summary(d)
        wall = wall_per_route(d)
        rows.append({
            "agent": s.get("agent", Path(d).name), "track": s.get("track", "-"),
            "DS": f"{s['driving_score']:.2f} +- {s.get('driving_score_std', 0.0):.2f}",
            "RC": f"{s['route_completion']:.2f}", "IP": f"{s['infraction_penalty']:.3f}",
            "SR %": f"{s['success_rate']:.1f}", "Perfect %": f"{s.get('perfect_rate', 0.0):.1f}",
            "collisions": str(s.get("collisions", "-")), "device strikes": str(s.get("device_strikes", "-")),
            "routes (missing / crashed)": f"{s['routes']} ({s.get('missing', 0)} / {s.get('crashed', 0)})",
            "wall s / route": "-" if wall is None else f"{wall:.2f}", "_ds": s["driving_score"]})
    rows.sort(key=lambda r: -r["_ds"])
    return rows


def leaderboard_markdown(dirs: list[str | Path]) -> str:
    rows = leaderboard_rows(dirs)
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(r[c] for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines)


def add_report_parser(subparsers) -> None:
    p = subparsers.add_parser("report", help="leaderboard table (Markdown) over run directories")
    p.add_argument("dirs", nargs="+", metavar="DIR", help="run directories with summary.json")
    p.add_argument("--out", default=None, help="also write the table to this file")
    p.set_defaults(func=cmd_report)


def cmd_report(args) -> int:
    text = leaderboard_markdown(args.dirs)
    print(text)
    if args.out:
        from wzbench.scenarios.layout_io import atomic_write_text

        atomic_write_text(args.out, text + "\n")
    return 0
