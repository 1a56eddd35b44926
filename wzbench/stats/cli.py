"""`wzbench compare DIR_A DIR_B [...] [--intersect] [--resamples N] [--seed S] --out DIR`."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from wzbench.errors import InputError
from wzbench.stats import paired


def add_compare_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "compare", help="paired comparison of result directories (t-tests, layout-blocked bootstrap, tables, plots)",
        description="Compare runs on the same routes: the first directory is the baseline A, each other one B "
                    "(differences B - A). Writes compare.json, compare.md and PNG plots to --out.")
    p.add_argument("dirs", nargs="+", metavar="DIR", help="result directories (results.json or routes.csv)")
    p.add_argument("--intersect", action="store_true",
                   help="compare only the routes all runs have (reports how many were dropped)")
    p.add_argument("--resamples", type=int, default=paired.DEFAULT_RESAMPLES,
                   help="bootstrap resamples (default 10000)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    p.add_argument("--out", default=None, help="output directory (default results/compare_<a>_vs_<b>)")
    p.add_argument("--layouts", default="scenarios/layouts", help="layout files for the heat map")
    p.add_argument("--no-plots", action="store_true", help="write compare.json and compare.md only")
    p.set_defaults(func=cmd_compare)
    return p


def compare_dirs(dirs, out, intersect=False, resamples=paired.DEFAULT_RESAMPLES, seed=0, layouts="scenarios/layouts",
                 plots=True) -> dict:
    from wzbench.stats.compare import run_compare, to_markdown, write_json
    from wzbench.stats.load import align, load_result_dir

    if len(dirs) < 2:
        raise InputError("<arguments>", "DIR", "compare needs at least two result directories")
    if resamples < 1:
        raise InputError("--resamples", "N", f"{resamples} must be at least 1")
    runs = [load_result_dir(d) for d in dirs]
    al = align(runs, intersect=intersect)
    doc, samples = run_compare(al, resamples=resamples, seed=seed)
    doc["provenance_warnings"] = provenance_warnings(dirs)
    doc["isolation"] = run_isolation(dirs)
    out = Path(out or f"results/compare_{Path(dirs[0]).name}_vs_{Path(dirs[1]).name}")
    if out.exists() and not out.is_dir():
        raise InputError(str(out), "--out", "exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    if plots:
        from wzbench.stats.plots import make_plots

        paths, notes = make_plots(doc, samples, al.runs, out, Path(layouts))
        doc["notes"].extend(notes)
        doc["plots"] = [p.name for p in paths]
    write_json(doc, out / "compare.json")
    (out / "compare.md").write_text(to_markdown(doc, [str(p) for p in paths]))
    doc["out"] = str(out)
    return doc


def recorded_provenance(run_dir):
    """The `provenance` a run's results.json records, or None (no file, unreadable, not recorded)."""
    path = Path(run_dir) / "results.json"
    try:
        return json.loads(path.read_text()).get("provenance") if path.is_file() else None
    except (OSError, ValueError, AttributeError):
        return None


def isolation_warnings(dirs) -> list[str]:
    """One line per run made with --isolation none (wzbench.provenance.isolation_warning)."""
    from wzbench.provenance import isolation_warning

    return [w for w in (isolation_warning(Path(d).name, recorded_provenance(d)) for d in dirs) if w]


def provenance_warnings(dirs) -> list[str]:
    """The isolation warnings, then one line per way in which each run after the first was made differently from
    the first (wzbench.provenance: catalogue, code, packages, machine, pins; an agent's own weights are expected to
    differ)."""
    from wzbench.provenance import differences

    first = recorded_provenance(dirs[0])
    out = isolation_warnings(dirs)
    for d in dirs[1:]:
        out += [f"{Path(d).name} vs {Path(dirs[0]).name}: {line}"
                for line in differences(first, recorded_provenance(d))]
    return out


def run_isolation(dirs) -> dict[str, str]:
    """Each run's isolation (wzbench.provenance.isolation_of), by folder name."""
    from wzbench.provenance import isolation_of

    return {Path(d).name: isolation_of(recorded_provenance(d)) for d in dirs}


def cmd_compare(args) -> int:
    doc = compare_dirs(args.dirs, args.out, intersect=args.intersect, resamples=args.resamples, seed=args.seed,
                       layouts=args.layouts, plots=not args.no_plots)
    for w in doc["provenance_warnings"]:
        print(f"warning: provenance: {w}", file=sys.stderr)
    print("isolation: " + ", ".join(f"{name} {iso}" for name, iso in doc["isolation"].items()))
    for n in doc["notes"]:
        print(f"note: {n}")
    for c in doc["comparisons"]:
        t, b = c["metrics"]["DS"]["ttest"], c["metrics"]["DS"]["bootstrap_layout"]
        print(f"{c['b']} - {c['a']}: dDS {t['mean_diff']:+.2f} over {c['routes']} routes "
              f"(paired t p={t['p']:.4f}); layout-blocked 95% CI [{b['ci_low']:+.2f}, {b['ci_high']:+.2f}], "
              f"p={b['p']:.4f}")
    print(f"wrote {doc['out']}/compare.json, compare.md" + (f" and {len(doc.get('plots', []))} plots"
                                                           if doc.get("plots") else ""))
    return 0
