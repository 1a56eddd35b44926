"""Pairing prediction and annotation directories by file name."""
from __future__ import annotations

from pathlib import Path

from wzbench.errors import InputError
from wzbench.openloop.metrics import OpenLoopEvaluator
from wzbench.wave.schema import read_annotation


def _annotation_files(root: Path, what: str) -> dict[str, Path]:
    if not root.exists():
        raise InputError(str(root), what, "does not exist")
    if root.is_file():
        return {root.stem: root}
    # the paper's released layout keeps the JSON under annotations/
    base = root / "annotations" if (root / "annotations").is_dir() else root
    files = {}
    for p in sorted(base.rglob("*.json")):
        if p.name in ("manifest.json", "splits.json", "eval.json"):
            continue
        key = str(p.relative_to(base).with_suffix(""))
        files[key] = p
    if not files:
        raise InputError(str(root), what, "holds no annotation JSON files")
    return files


def pair_files(pred: str | Path, gt: str | Path) -> tuple[list[tuple[Path | None, Path]], list[str]]:
    """(pred path or None, gt path) for every annotation; and the prediction keys without an annotation."""
    gts = _annotation_files(Path(gt), "--gt")
    preds = _annotation_files(Path(pred), "--pred")
    if Path(gt).is_file() and Path(pred).is_file():
        return [(Path(pred), Path(gt))], []
    pairs = [(preds.get(k), g) for k, g in gts.items()]
    extra = sorted(set(preds) - set(gts))
    return pairs, extra


def evaluate_dirs(pred: str | Path, gt: str | Path, progress: bool = False, **kw) -> dict:
    pairs, extra = pair_files(pred, gt)
    ev = OpenLoopEvaluator(**kw)
    it = pairs
    if progress:
        from tqdm import tqdm

        it = tqdm(pairs, desc="openloop eval", unit="frame", leave=False)
    missing = 0
    for p, g in it:
        gdoc = read_annotation(g, strict=False)
        pdoc = read_annotation(p, strict=False) if p is not None else None
        missing += p is None
        ev.add(pdoc, gdoc)
    out = ev.summary()
    out["missing_predictions"] = missing
    out["unmatched_prediction_files"] = len(extra)
    return out
