"""Open-loop metrics per dataset condition: `wzbench openloop eval --anchors` on the frames of each time of day
(named by the closed-loop weather `wave dagger` maps it to: day -> clear_day, dusk -> foggy_dusk, night ->
storm_night) and of each of the 9 conditions, for one or more (predictions, annotations) pairs.

    python benchmarks/openloop_by_condition.py PRED_A GT_A [PRED_B GT_B ...] [--out DIR]

Prints one Markdown row per group: frames, then Lane / WZ / Traj / Overall F1@0.5 and Route-ADE, the pairs'
values joined by " / " in the order given. `--out DIR` writes each pair's and group's full metrics JSON
(DIR/<pair index>_<group>.json). The evaluator is the CLI's (wzbench.openloop: pair_files, OpenLoopEvaluator).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SIM_NAME = {"day": "clear_day", "dusk": "foggy_dusk", "night": "storm_night"}  # wzbench.wave.dagger.SIM_WEATHER


def groups_of(metadata: dict) -> list[str]:
    """The groups a frame counts in: all, its time of day and its condition."""
    return ["all", metadata["Time"], metadata["condition"]]


def evaluate_groups(pred: str, gt: str) -> dict[str, dict]:
    """Group -> the summary `wzbench openloop eval --anchors` prints for that group's frames."""
    from wzbench.openloop import OpenLoopEvaluator, pair_files
    from wzbench.wave.anchors import ANCHORS_X
    from wzbench.wave.schema import read_annotation

    evaluators: dict[str, OpenLoopEvaluator] = {}
    pairs, _ = pair_files(pred, gt)
    for p, g in pairs:
        gdoc = read_annotation(g, strict=False)
        pdoc = read_annotation(p, strict=False) if p is not None else None
        for group in groups_of(gdoc["metadata"]):
            evaluators.setdefault(group, OpenLoopEvaluator(anchors=ANCHORS_X)).add(pdoc, gdoc)
    return {group: ev.summary() for group, ev in evaluators.items()}


def cells(summary: dict) -> list[float]:
    """Lane, work-zone, trajectory and overall F1@0.5, route-selected ADE (m)."""
    per = summary["per_type"]
    return [per["lane_boundary"]["0.5"]["f1"], per["workzone_boundary"]["0.5"]["f1"],
            per["driving_center_line"]["0.5"]["f1"], summary["overall"]["0.5"]["f1"],
            summary["trajectory"]["route_ade"]]


def label(group: str) -> str:
    return f"{group} ({SIM_NAME[group]})" if group in SIM_NAME else group


def main(argv=None) -> int:
    from wzbench.wave.schema import CONDITIONS, TIMES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pairs", nargs="+", help="PRED GT [PRED GT ...]")
    ap.add_argument("--out", default=None, help="write each pair's and group's metrics JSON here")
    args = ap.parse_args(argv)
    if len(args.pairs) % 2:
        ap.error("give predictions and annotations in pairs")
    results = [evaluate_groups(p, g) for p, g in zip(args.pairs[::2], args.pairs[1::2])]
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        for i, res in enumerate(results):
            for group, summary in res.items():
                (out / f"{i}_{group}.json").write_text(json.dumps(summary, indent=1))
    print("| condition | frames | Lane F1@0.5 | WZ F1@0.5 | Traj F1@0.5 | Overall F1@0.5 | Route-ADE (m) |")
    print("|---|---|---|---|---|---|---|")
    for group in ("all", *TIMES, *CONDITIONS):
        if group not in results[0]:
            continue
        frames = " / ".join(sorted({str(r[group]["frames"]) for r in results}))
        values = list(zip(*(cells(r[group]) for r in results)))
        print(f"| {label(group)} | {frames} | " + " | ".join(" / ".join(f"{v:.3f}" for v in col) for col in values)
              + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
