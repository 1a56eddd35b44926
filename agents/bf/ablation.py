"""The BF ablation table (the paper's Experiment 1 shape) and its figures.

Open loop: every checkpoint (BF-IntegratedPlanner, BF-DistinctPlanner, optionally BF++) is evaluated on the
same frames with wzbench.openloop (50 samples per curve, greedy matching per type at 0.1 / 0.3 / 0.5 m): P / R /
F1 per class and threshold, MAE / RMSE at 0.5 m, type confusion, trajectory-option metrics. Closed loop: the
summary.json of `wzbench run` folders (DS, RC, IP, SR, collisions). Writes ``ablation.md``, ``ablation.json``,
``f1_thresholds.png`` (per-class F1 across thresholds, like the paper's Fig. 5: distinct blue circles,
integrated red squares) and ``localization.png`` (MAE / RMSE at 0.5 m per class, like its Fig. 6).
"""
from __future__ import annotations

import json
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from agents.bf.train import evaluate, holdout_value, load_any, spread_subset
from wzbench.errors import InputError
from wzbench.openloop.metrics import format_table
from wzbench.runner.results import summary_path
from wzbench.wave.dataset import collate

CLASSES = (("lane_boundary", "Lane"), ("workzone_boundary", "Work zone"), ("driving_center_line", "Trajectory"))
STYLE = {"bf_distinct": ("tab:blue", "o"), "bf_integrated": ("tab:red", "s"), "bfpp_cam": ("tab:green", "^"),
         "bfpp_lidar": ("tab:purple", "v"),
         "bfpp_camlidar": ("tab:purple", "v")}  # the older name of bfpp_lidar


def evaluate_checkpoint(ckpt: str, data: str, split: str | None, holdout, limit: int | None, batch_size: int) -> dict:
    from wzbench.wave.dataset import WaveDataset
    from wzbench.wave.kitti import KittiDataset, kitti_root

    model, ck = load_any(ckpt)
    res = (model.cfg.image_width, model.cfg.image_height)
    raster = bool(getattr(model.cfg, "use_lidar", False))
    if kitti_root(data) is not None:
        ds = KittiDataset(data, "test" if holdout is not None else split, resolution=res, raster=raster,
                          holdout=holdout)
    else:
        ds = WaveDataset(data, split, resolution=res, raster=raster)
    ds = spread_subset(ds, limit)
    with torch.no_grad():
        ev = evaluate(model, DataLoader(ds, batch_size=batch_size, collate_fn=collate))
    from agents.bf.model import BF, parameter_count

    kind = f"BF-{model.cfg.variant}" if isinstance(model, BF) else ("BF++-Camera+LiDAR" if raster else "BF++-Camera")
    return {"checkpoint": str(ckpt), "model": kind, "config": model.cfg.name, "parameters": parameter_count(model),
            "epoch": ck.get("epoch"), "frames": ev["frames"], "loss": ev["loss"], "metrics": ev["metrics"]}


def _closed(run_dir: str) -> dict:
    p = Path(run_dir)
    p = p if p.name == "summary.json" else summary_path(p)
    try:
        s = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(str(p), "summary", f"cannot read closed-loop summary ({exc})") from None
    return {k: s.get(k) for k in ("routes", "evaluated", "driving_score", "route_completion", "infraction_penalty",
                                  "success_rate", "collisions", "device_strikes", "crashed")}


def _f(v, pct=False):
    if v is None:
        return "-"
    return f"{100 * v:.1f}" if pct else f"{v:.3f}"


def markdown(open_loop: dict, closed: dict, data: str) -> str:
    lines = [f"### BF ablation (open loop on `{data}`)", ""]
    if open_loop:
        lines += ["P / R / F1 in %, MAE / RMSE in m over the matched pairs at 0.5 m (50 samples per curve).", "",
                  "| model | class | P@0.1 | R@0.1 | F1@0.1 | P@0.3 | R@0.3 | F1@0.3 | P@0.5 | R@0.5 | F1@0.5 "
                  "| MAE | RMSE |", "|---|---|" + "---|" * 11]
        for name, r in open_loop.items():
            m = r["metrics"]
            for key, label in list(CLASSES) + [("overall", "**Overall**")]:
                src = m["overall"] if key == "overall" else m["per_type"][key]
                row = [name, label]
                for t in ("0.1", "0.3", "0.5"):
                    row += [_f(src[t]["precision"], True), _f(src[t]["recall"], True), _f(src[t]["f1"], True)]
                lo = m["localization"].get(key, {})
                row += [_f(lo.get("mae")), _f(lo.get("rmse"))]
                lines.append("| " + " | ".join(row) + " |")
        lines += ["", "| model | params | frames | type accuracy @0.5 | route ADE (m) | top-1 ADE (m) | coverage@0.5 "
                  "| option precision@0.5 |", "|---|---|---|---|---|---|---|---|"]
        for name, r in open_loop.items():
            m = r["metrics"]
            tr = m["trajectory"]
            lines.append(f"| {name} | {r['parameters'] / 1e6:.2f}M | {r['frames']} | "
                         f"{_f(type_accuracy(m['confusion']), True)} | {_f(tr['route_ade'])} | {_f(tr['top1_ade'])} | "
                         f"{_f(tr['coverage'].get('0.5'), True)} | {_f(tr['option_precision'].get('0.5'), True)} |")
    if closed:
        lines += ["", "### Closed loop (`wzbench run`)", "",
                  "| model | routes | DS | RC | IP | SR % | collisions | device strikes | crashed |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for name, c in closed.items():
            def g(k, fmt="{:.2f}"):
                return "-" if c.get(k) is None else fmt.format(c[k])
            lines.append(f"| {name} | {c.get('evaluated')}/{c.get('routes')} | {g('driving_score')} | "
                         f"{g('route_completion')} | {g('infraction_penalty', '{:.3f}')} | {g('success_rate', '{:.1f}')} | "
                         f"{g('collisions', '{}')} | {g('device_strikes', '{}')} | {g('crashed', '{}')} |")
    return "\n".join(lines) + "\n"


def type_accuracy(conf: dict) -> float | None:
    """Share of type-agnostic matches at 0.5 m whose predicted type is the annotated one."""
    real = [k for k in conf if k != "none"]
    tot = sum(conf[g][p] for g in real for p in real)
    return sum(conf[g][g] for g in real) / tot if tot else None


def plot(open_loop: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4), sharey=True)
    ths = [0.1, 0.3, 0.5]
    for ax, (key, label) in zip(axes, CLASSES):
        for name, r in open_loop.items():
            colour, marker = STYLE.get(name, (None, "d"))
            f1 = [r["metrics"]["per_type"][key][f"{t:g}"]["f1"] for t in ths]
            ax.plot(ths, f1, marker=marker, color=colour, label=name)
        ax.set_title(label)
        ax.set_xlabel("matching threshold (m)")
        ax.set_xticks(ths)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("F1")
    axes[0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    p = out / "f1_thresholds.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    fig, ax = plt.subplots(figsize=(6, 3.4))
    names = list(open_loop)
    width = 0.8 / max(1, 2 * len(names))
    for i, name in enumerate(names):
        loc = open_loop[name]["metrics"]["localization"]
        for j, (metric, hatch) in enumerate((("mae", ""), ("rmse", "//"))):
            vals = [loc[k][metric] or 0.0 for k, _ in CLASSES]
            xs = [c + (2 * i + j) * width - 0.4 + width / 2 for c in range(len(CLASSES))]
            ax.bar(xs, vals, width, color=STYLE.get(name, ("grey", ""))[0], hatch=hatch, alpha=0.85,
                   label=f"{name} {metric.upper()}")
    ax.set_xticks(range(len(CLASSES)))
    ax.set_xticklabels([lbl for _, lbl in CLASSES])
    ax.set_ylabel("error @0.5 m (m)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = out / "localization.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    return paths


def write_ablation(data: str, runs: list[tuple[str, str]], closed: list[tuple[str, str]], out: str | Path,
                   split: str | None = "val", holdout=None, limit: int | None = None, batch_size: int = 12) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    open_loop = {name: evaluate_checkpoint(ck, data, split, holdout, limit, batch_size) for name, ck in runs}
    closed_loop = {name: _closed(d) for name, d in closed}
    md = markdown(open_loop, closed_loop, data)
    (out / "ablation.md").write_text(md)
    (out / "ablation.json").write_text(json.dumps({"data": str(data), "split": split, "holdout": holdout,
                                                   "open_loop": open_loop, "closed_loop": closed_loop}, indent=1,
                                                  default=float))
    for name, r in open_loop.items():
        (out / f"{name}_openloop.txt").write_text(format_table(r["metrics"]) + "\n")
    figs = plot(open_loop, out) if open_loop else []
    return {"markdown": str(out / "ablation.md"), "json": str(out / "ablation.json"), "figures": [str(p) for p in figs]}


def add_parser(sub) -> None:
    """`wzbench-train bf-ablation ...` (mounted by agents.train_cli)."""
    a = sub.add_parser("bf-ablation", help="BF ablation table (per-class P/R/F1 at 0.1/0.3/0.5 m) and its plots")
    a.add_argument("--data", required=True, help="dataset to evaluate (generated or KITTI-format)")
    a.add_argument("--split", default="val", help="split of a generated dataset (default val)")
    a.add_argument("--holdout-scenario", default=None, help="KITTI data: evaluate on scenario N")
    a.add_argument("--run", action="append", default=[], metavar="NAME=CKPT",
                   help="a model to evaluate (BF or BF++ checkpoint); repeat")
    a.add_argument("--closed", action="append", default=[], metavar="NAME=RUN_DIR",
                   help="closed-loop results folder of `wzbench run` (summary.json); repeat")
    a.add_argument("--limit", type=int, default=None, help="evaluate N frames spread over the split")
    a.add_argument("--batch-size", type=int, default=12)
    a.add_argument("--threads", type=int, default=None)
    a.add_argument("--out", required=True, help="folder for ablation.md / ablation.json / the plots")
    a.set_defaults(func=cmd_ablation)


def _pairs(items: list[str], flag: str) -> list[tuple[str, str]]:
    out = []
    for s in items:
        name, sep, path = s.partition("=")
        if not sep or not name or not path:
            raise InputError(flag, s, "expected NAME=PATH")
        out.append((name, path))
    return out


def cmd_ablation(args) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    runs = _pairs(args.run, "--run")
    closed = _pairs(args.closed, "--closed")
    if not runs and not closed:
        raise InputError("--run", "<missing>", "give at least one --run NAME=CKPT or --closed NAME=RUN_DIR")
    res = write_ablation(args.data, runs, closed, args.out, split=args.split,
                         holdout=holdout_value(args.holdout_scenario),
                         limit=args.limit, batch_size=args.batch_size)
    print(Path(res["markdown"]).read_text())
    return 0
