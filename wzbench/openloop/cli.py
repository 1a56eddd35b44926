"""`wzbench openloop eval --pred P --gt G [--out eval.json] [--anchors]`."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("openloop", help="open-loop metrics (F1 at 0.1/0.3/0.5 m, trajectory options)")
    sub = p.add_subparsers(dest="openloop_command", required=True, parser_class=type(p))
    e = sub.add_parser("eval", help="score prediction JSON against annotation JSON (paper's schema)",
                       description="Both --pred and --gt take a directory of annotation JSON (or the paper's "
                                   "layout with an annotations/ folder); files pair by relative name.")
    e.add_argument("--pred", required=True, help="predictions: directory of annotation JSON")
    e.add_argument("--gt", required=True, help="ground truth: directory of annotation JSON")
    e.add_argument("--out", default=None, help="write the metrics JSON here (default: print only)")
    e.add_argument("--anchors", action="store_true",
                   help="compare at the 38 BF++ anchors inside the overlap instead of 50 samples")
    e.add_argument("--score-threshold", type=float, default=0.0,
                   help="drop predicted curves whose `score` is below this (default 0)")
    e.add_argument("--json", action="store_true", help="print the JSON instead of the table")
    e.set_defaults(func=cmd_eval)
    return p


def cmd_eval(args) -> int:
    from wzbench.openloop import evaluate_dirs, format_table

    kw = {"score_threshold": args.score_threshold}
    if args.anchors:
        from wzbench.wave.anchors import ANCHORS_X

        kw["anchors"] = ANCHORS_X
    summary = evaluate_dirs(args.pred, args.gt, progress=sys.stderr.isatty(), **kw)
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(summary, indent=1))
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"frames={summary['frames']} missing_predictions={summary['missing_predictions']}")
        print(format_table(summary))
    return 0
