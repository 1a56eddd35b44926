"""`wzbench report DIR... [--out FILE] [--costs JSON] [--seeds RUN...] [--html OUT]`: the leaderboard table
(wzbench.stats.report) or, with --html, the static report site (wzbench.site.build). docs/report.md describes
both."""
from __future__ import annotations

import sys

from wzbench.errors import InputError
from wzbench.scenarios.layout_io import atomic_write_text
from wzbench.site.build import build_site
from wzbench.stats.report import leaderboard_markdown


def add_report_parser(subparsers) -> None:
    p = subparsers.add_parser("report", help="leaderboard table (Markdown) over run directories; --html: a "
                                             "self-contained site with route replays")
    p.add_argument("dirs", nargs="+", metavar="DIR", help="run directories with summary.json")
    p.add_argument("--out", default=None, help="also write the table to this file")
    p.add_argument("--html", default=None, metavar="OUT", help="write the HTML report site into this folder "
                   "(overview, comparison, a page per route; open OUT/index.html)")
    p.add_argument("--layouts", default="scenarios/layouts", help="layout folder for the route maps (--html)")
    p.add_argument("--resamples", type=int, default=10000, help="bootstrap resamples of the comparison (--html)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed of the comparison (--html)")
    p.add_argument("--recordings", nargs="+", default=None, metavar="RUN",
                   help="runs recorded with --videos whose routes stand in for the unrecorded routes of the "
                        "reported runs where the trajectory hashes are equal (--html)")
    p.add_argument("--costs", default=None, metavar="JSON",
                   help="parameters and ms per decision per agent (benchmarks/agent_latency.py --out)")
    p.add_argument("--seeds", nargs="+", default=None, metavar="RUN",
                   help="runs of the same agents made with --repetitions K: adds each one's DS over its K seeds "
                        "(mean +- sd across seeds)")
    p.set_defaults(func=cmd_report)


def _warn_isolation(dirs) -> None:
    """One line on stderr per run made with --isolation none, and where each run's agent ran."""
    from wzbench.stats.cli import isolation_warnings, run_isolation

    isolation = run_isolation(dirs)
    print("isolation: " + ", ".join(f"{name} {iso}" for name, iso in isolation.items()), file=sys.stderr)
    for w in isolation_warnings(dirs):
        print(f"warning: {w}", file=sys.stderr)


def cmd_report(args) -> int:
    if args.html:
        if args.resamples < 1:
            raise InputError("--resamples", str(args.resamples), "must be a positive integer")
        index = build_site(args.dirs, args.html, args.layouts, args.resamples, args.seed, args.recordings)
        _warn_isolation(args.dirs)
        print(f"wrote the report site to {args.html} (open {index})")
        return 0
    text = leaderboard_markdown(args.dirs, args.costs, args.seeds)
    print(text)
    _warn_isolation(args.dirs)
    if args.out:
        atomic_write_text(args.out, text + "\n")
    return 0
