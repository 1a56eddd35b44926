"""BF++ training: AdamW (wd 0.05), clipping 1.0, Gaussian image noise 0.02, validation each epoch with the
open-loop metrics, checkpoints every epoch and `--resume`; the camera+LiDAR schedule of docs/bfpp.md.

    wzbench-train bfpp --config tiny --data DATA --out RUN [--epochs N] [--resume]
    wzbench-train bfpp --config tiny --lidar --init RUN_CAM/best.pt --data DATA --out RUN_LIDAR
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from agents.bfpp.decode import ANCHORS, decode, to_boundaries
from agents.bfpp.loss import OBJECTNESS_TARGETS, bfpp_loss
from agents.bfpp.model import BFPP, BFPPConfig, make_config, parameter_count
from agents.training import (IMAGE_NOISE, EpochProgress, atomic_save, cosine_lr, epoch_order, normalise,
                             order_loader, to_torch_targets)
from wzbench.errors import InputError
from wzbench.wave.dataset import ConcatWave, WaveDataset, collate, spread_indices

LIDAR_STAGE1_EPOCHS = 3  # epochs 0-2: LiDAR branch + gate only, at lr; then decoder/heads/refiner at lr / 4


def set_trainable(model: BFPP, stage: str) -> list[torch.nn.Parameter]:
    """Which parameters train: `all` (camera model), `lidar` (branch + gate), `lidar_decoder` (+ decoder,
    heads, refiners); the trunk stays frozen in both LiDAR stages."""
    for p in model.parameters():
        p.requires_grad_(stage == "all")
    if stage in ("lidar", "lidar_decoder"):
        mods = [model.lidar]
        if stage == "lidar_decoder":
            mods += [model.decoder, model.boundary_head, model.traj_head, model.refiners, model.query_embed,
                     model.type_embed, model.prior_embed]
        for m in mods:
            for p in m.parameters():
                p.requires_grad_(True)
        model.gate.requires_grad_(True)
    return [p for p in model.parameters() if p.requires_grad]


def save_checkpoint(path: Path, model: BFPP, opt, epoch: int, step: int, history: list, extra: dict) -> None:
    """Atomic checkpoint: `epoch` is the last completed epoch; `extra` may hold a mid-epoch `partial` state."""
    atomic_save({"config": model.cfg.to_dict(), "model": model.state_dict(), "optimizer": opt.state_dict(),
                 "epoch": epoch, "step": step, "history": history, "rng": torch.get_rng_state(), **extra}, path)


def load_model(path: str | Path, map_location="cpu") -> tuple[BFPP, dict]:
    try:
        ck = torch.load(path, map_location=map_location, weights_only=False)
    except FileNotFoundError:
        raise InputError(str(path), "<file>", "checkpoint not found") from None
    model = BFPP(BFPPConfig.from_dict(ck["config"]))
    model.load_state_dict(ck["model"])
    return model.eval(), ck


@torch.no_grad()
def evaluate(model: BFPP, loader, max_batches: int | None = None, objectness: str = "binary",
             match_objectness: float = 0.0) -> dict:
    """Validation loss terms (with the run's objectness target) and the open-loop metrics (wzbench.openloop)
    on decoded predictions."""
    from wzbench.openloop.metrics import evaluate_frames

    model.eval()
    sums: dict[str, float] = {}
    n = 0
    preds, gts = [], []
    for bi, batch in enumerate(loader):
        if max_batches is not None and bi >= max_batches:
            break
        out = model(normalise(batch["image"]), batch.get("raster") if model.cfg.use_lidar else None)
        _, logs = bfpp_loss(out, [to_torch_targets(t) for t in batch["targets"]], objectness=objectness,
                            match_objectness=match_objectness)
        for k, v in logs.items():
            sums[k] = sums.get(k, 0.0) + v * len(batch["targets"])
        n += len(batch["targets"])
        for b, doc in enumerate(batch["annotation"]):
            preds.append({"boundaries": to_boundaries(decode(out, b))})
            gts.append(doc)
    metrics = evaluate_frames(zip(preds, gts), anchors=ANCHORS) if gts else {}
    return {"loss": {k: v / max(n, 1) for k, v in sums.items()}, "metrics": metrics, "frames": n}


def multi_option_frames(ds) -> np.ndarray:
    """Bool per frame: its annotation has two or more trajectory options (a fork or exit ahead)."""
    out = np.zeros(len(ds), dtype=bool)
    for i in range(len(ds)):
        opts = {b.get("option_id") for b in ds.annotation(i)["boundaries"]
                if b.get("boundary_type") == "driving_center_line"}
        out[i] = len(opts) >= 2
    return out


def train(cfg: BFPPConfig, train_ds, val_ds, out_dir: str | Path, epochs: int, batch_size: int = 12,
          lr: float = 1e-3, resume: bool = False, init: str | None = None, threads: int | None = None,
          val_batches: int | None = None, seed: int = 0, log=print, oversample_multi: float = 1.0,
          save_every: int | None = None, objectness: str = "binary", match_objectness: float = 0.0) -> Path:
    """Train; checkpoints `last.pt` each epoch and, with `save_every`, every that many steps inside an epoch
    (resumable mid-epoch: same frame order, same random state), and `best.pt` (best validation total loss).

    `oversample_multi` > 1 draws frames with two trajectory options that many times more often (a seeded
    weighted sampler with replacement, epoch length unchanged): they are ~1 % of WAVE frames, too few for the
    second option's confidence, which the route command needs to choose a branch.

    `objectness` is the matched queries' objectness target (agents.bfpp.loss.objectness_target: "binary" as
    in the paper, or "quality") and `match_objectness` the weight of objectness in the lane / work-zone
    matching cost (0 as in the paper); each epoch's history record names both, and a resume must keep them."""
    loss_setting = {"objectness": objectness, "match_objectness": float(match_objectness)}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if threads:
        torch.set_num_threads(threads)
    torch.manual_seed(seed)
    model = BFPP(cfg)
    start_epoch, step, history, partial = 0, 0, [], None
    last = out / "last.pt"
    if init and not (resume and last.exists()):
        parent = torch.load(init, map_location="cpu", weights_only=False)
        missing, unexpected = model.load_state_dict(parent["model"], strict=False)
        if unexpected:
            raise InputError(init, "model", f"unexpected weights {unexpected[:3]}")
        log(f"initialised from {init} (new: {len(missing)} tensors)")
    stage = lambda e: "all" if not cfg.use_lidar else ("lidar" if e < LIDAR_STAGE1_EPOCHS else "lidar_decoder")  # noqa: E731
    stage_lr = lambda e: lr if not cfg.use_lidar or e < LIDAR_STAGE1_EPOCHS else lr / 4  # noqa: E731
    opt = torch.optim.AdamW(set_trainable(model, stage(0)), lr=stage_lr(0), weight_decay=0.05)
    if resume and last.exists():
        ck = torch.load(last, map_location="cpu", weights_only=False)
        model.load_state_dict(ck["model"])
        start_epoch, step, history = ck["epoch"] + 1, ck["step"], ck["history"]
        partial = ck.get("partial")  # a checkpoint taken inside epoch ck["epoch"] + 1
        if ck.get("rng") is not None:
            torch.set_rng_state(ck["rng"])
        opt = torch.optim.AdamW(set_trainable(model, stage(start_epoch)), lr=stage_lr(start_epoch), weight_decay=0.05)
        if stage(partial["epoch"] if partial else ck["epoch"]) == stage(start_epoch):  # the state's own stage
            opt.load_state_dict(ck["optimizer"])
        for key, default in (("objectness", "binary"), ("match_objectness", 0.0)):
            ran = {ck.get(key, default)} | {h.get(key, default) for h in history}
            if ran - {loss_setting[key]}:
                raise InputError(str(last), key, f"the run trained with {sorted(ran)[0]!r}; resume with "
                                 f"--{key.replace('_', '-')} {sorted(ran)[0]}")
        log(f"resumed from {last} at epoch {start_epoch}" + (f", batch {partial['batches']}" if partial else ""))
    log(f"BF++ {cfg.name}{'+LiDAR' if cfg.use_lidar else ''}: {parameter_count(model) / 1e6:.2f}M parameters, "
        f"{len(train_ds)} train / {len(val_ds)} val frames")
    g = torch.Generator().manual_seed(seed)
    best = min((h["val"]["loss"]["total"] for h in history), default=math.inf)
    for epoch in range(start_epoch, epochs):
        if epoch > start_epoch and stage(epoch) != stage(epoch - 1):
            opt = torch.optim.AdamW(set_trainable(model, stage(epoch)), lr=stage_lr(epoch), weight_decay=0.05)
        g.manual_seed(seed * 1000 + epoch)
        weights = None
        if oversample_multi != 1.0:
            if epoch == start_epoch:
                multi = multi_option_frames(train_ds)
                log(f"oversampling {int(multi.sum())} two-option frames x{oversample_multi:g}")
            weights = torch.from_numpy(np.where(multi, float(oversample_multi), 1.0))
        order = epoch_order(len(train_ds), batch_size, g, weights)
        progress = EpochProgress(epoch, partial)  # picks up a mid-epoch checkpoint of this epoch
        partial = None
        loader = order_loader(train_ds, order, progress.batches, batch_size, collate, seed)
        model.train()
        total_steps = epochs * math.ceil(len(order) / batch_size)
        try:
            from tqdm import tqdm

            it = tqdm(loader, desc=f"epoch {epoch}", leave=False, mininterval=5, initial=progress.batches,
                      total=progress.batches + len(loader))
        except ImportError:
            it = loader
        for batch in it:
            for group in opt.param_groups:  # cosine decay over the whole run, on top of the stage's base rate
                group["lr"] = cosine_lr(stage_lr(epoch), step, total_steps)
            image = batch["image"] + IMAGE_NOISE * torch.randn_like(batch["image"])
            outp = model(normalise(image.clamp(0, 1)), batch.get("raster") if cfg.use_lidar else None)
            loss, logs = bfpp_loss(outp, [to_torch_targets(t) for t in batch["targets"]], **loss_setting)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_([p for p in model.parameters() if p.requires_grad], 1.0)
            opt.step()
            step += 1
            progress.add(logs, len(batch["targets"]))
            if hasattr(it, "set_postfix"):
                it.set_postfix(loss=f"{logs['total']:.2f}")
            if save_every and progress.batches % save_every == 0 and progress.batches * batch_size < len(order):
                save_checkpoint(last, model, opt, epoch - 1, step, history,
                                {**loss_setting, "partial": progress.state()})
        train_logs, seen = progress.means(), progress.seen
        val = evaluate(model, DataLoader(val_ds, batch_size=batch_size, collate_fn=collate), val_batches,
                       **loss_setting)
        rec = {"epoch": epoch, **loss_setting, "train": train_logs, "val": val,
               "seconds": progress.seconds(), "frames_per_hour": seen / max(1e-6, progress.seconds()) * 3600}
        history.append(rec)
        f1 = val["metrics"].get("overall", {}).get("0.5", {}).get("f1")
        log(f"epoch {epoch}: train {train_logs.get('total', 0):.3f} val {val['loss'].get('total', 0):.3f} "
            f"F1@0.5 {f1 if f1 is not None else float('nan'):.3f} ({rec['frames_per_hour']:.0f} frames/h)")
        save_checkpoint(last, model, opt, epoch, step, history, loss_setting)
        if val["loss"].get("total", math.inf) < best:
            best = val["loss"]["total"]
            save_checkpoint(out / "best.pt", model, opt, epoch, step, history, loss_setting)
        (out / "history.json").write_text(json.dumps(history, indent=1, default=float))
    return out / "best.pt"


def spread_dataset(data: str | Path, split: str | None, limit: int | None, cfg: BFPPConfig) -> WaveDataset:
    """`limit` evenly spread frames of `split` (all frames when split is None) at the model's resolution."""
    res = (cfg.image_width, cfg.image_height)
    ds = WaveDataset(data, split, resolution=res, raster=cfg.use_lidar)
    names = [ds.names[i] for i in spread_indices(len(ds.names), limit)]
    return WaveDataset(data, resolution=res, raster=cfg.use_lidar, names=names)


def make_datasets(data: str, cfg: BFPPConfig, limit: int | None = None):
    """Train / val splits; `limit` keeps an evenly spread subset of that many training frames.

    `data` may name several folders, comma-separated: training reads the train split of each (one ConcatWave);
    validation is the first folder's val split, so validation numbers stay comparable across mixes."""
    roots = [d for d in str(data).split(",") if d]
    if not roots:
        raise InputError("--data", repr(data), "expected a dataset folder or a comma list of them")
    limit = limit if limit is not None and limit > 0 else None
    res = (cfg.image_width, cfg.image_height)
    parts = [WaveDataset(r, "train", resolution=res, raster=cfg.use_lidar) for r in roots]
    keep = set(spread_indices(sum(len(p) for p in parts), limit))  # spread over the folders together
    subsets, start = [], 0
    for r, part in zip(roots, parts):
        names = [n for j, n in enumerate(part.names) if start + j in keep]
        start += len(part)
        if names:
            subsets.append(WaveDataset(r, resolution=res, raster=cfg.use_lidar, names=names))
    train_ds = subsets[0] if len(subsets) == 1 else ConcatWave(subsets)
    return train_ds, WaveDataset(roots[0], "val", resolution=res, raster=cfg.use_lidar)


def add_parser(sub) -> None:
    """`wzbench-train bfpp ...` (mounted by agents.train_cli)."""
    b = sub.add_parser("bfpp", help="train BF++-Camera or, with --lidar, BF++-Camera+LiDAR")
    b.add_argument("--config", default="tiny", help="tiny (CPU default) or full")
    b.add_argument("--data", required=True,
                   help="dataset folder written by `wzbench wave generate`, or a comma list of folders (e.g. "
                        "plus `wzbench wave dagger` frames): train = every folder's train split, val = the first's")
    b.add_argument("--out", required=True, help="run folder (checkpoints, history.json)")
    b.add_argument("--epochs", type=int, default=8)
    b.add_argument("--batch-size", type=int, default=12)
    b.add_argument("--lr", type=float, default=1e-3)
    b.add_argument("--lidar", action="store_true", help="camera+LiDAR variant (gated LiDAR raster branch)")
    b.add_argument("--init", help="checkpoint to start from (the camera model for --lidar)")
    b.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    b.add_argument("--threads", type=int, default=None)
    b.add_argument("--val-batches", type=int, default=None, help="cap validation batches per epoch")
    b.add_argument("--resolution", default=None, help="WxH model input (default: the config's)")
    b.add_argument("--limit", type=int, default=None, help="train on an evenly spread subset of N frames")
    b.add_argument("--save-every", type=int, default=200,
                   help="also checkpoint last.pt every N steps inside an epoch (0: at epoch ends only)")
    b.add_argument("--oversample-multi", type=float, default=1.0,
                   help="draw frames with two trajectory options K times more often (forks / exits)")
    b.add_argument("--objectness", choices=OBJECTNESS_TARGETS, default="binary",
                   help="objectness target of matched lane / work-zone queries: 1 (binary, the paper's) or "
                        "2^-(cost/0.5 m)^2 (quality); trajectory options keep 1")
    b.add_argument("--match-objectness", type=float, default=0.0,
                   help="weight W of objectness in the lane / work-zone matching cost, distance (m) - W x "
                        "objectness (DETR's; 0 = distance only, the paper's)")
    b.set_defaults(func=cmd_train)


def cmd_train(args) -> int:
    overrides = {}
    if args.resolution:
        try:
            w, h = (int(v) for v in args.resolution.lower().split("x"))
        except ValueError:
            raise InputError("--resolution", args.resolution, "expected WIDTHxHEIGHT like 192x108") from None
        overrides.update(image_width=w, image_height=h)
    try:
        cfg = make_config(args.config, use_lidar=args.lidar, **overrides)
    except ValueError as exc:
        raise InputError("--config", args.config, str(exc)) from None
    if args.lidar and not args.init and not args.resume:
        raise InputError("--init", "<missing>", "the camera+LiDAR model starts from a BF++-Camera checkpoint")
    train_ds, val_ds = make_datasets(args.data, cfg, args.limit)
    if not args.oversample_multi > 0:
        raise InputError("--oversample-multi", str(args.oversample_multi), "must be > 0")
    if not args.match_objectness >= 0:
        raise InputError("--match-objectness", str(args.match_objectness), "must be >= 0")
    train(cfg, train_ds, val_ds, args.out, args.epochs, args.batch_size, args.lr, args.resume, args.init,
          args.threads, args.val_batches, oversample_multi=args.oversample_multi, save_every=args.save_every,
          objectness=args.objectness, match_objectness=args.match_objectness)
    return 0
