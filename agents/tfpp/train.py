"""TF++-style training: AdamW (wd 0.01), cosine decay, clipping 1.0, Gaussian image noise 0.02, command dropout
0.5 on single-option frames, validation each epoch (path L1, speed CE, ADE / FDE of the checkpoints, speed-class
accuracy), `last.pt` every epoch and every --save-every steps (resumable mid-epoch), `best.pt` on validation
loss.

    wzbench-train tfpp --data DATA --out RUN [--epochs N] [--resume] [--limit N]
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from agents.training import IMAGE_NOISE, atomic_save, cosine_lr, export_weights, normalise
from agents.tfpp.data import TFPPDataset, collate_tfpp
from agents.tfpp.model import TFPP, TFPPConfig, parameter_count, tfpp_loss
from wzbench.errors import InputError


def save_checkpoint(path: Path, model: TFPP, opt, epoch: int, step: int, history: list, done: bool) -> None:
    atomic_save({"config": model.cfg.to_dict(), "model": model.state_dict(), "optimizer": opt.state_dict(),
                 "epoch": epoch, "step": step, "epoch_done": done, "history": history}, path)


def load_model(path: str | Path, map_location="cpu") -> tuple[TFPP, dict]:
    try:
        ck = torch.load(path, map_location=map_location, weights_only=False)
    except FileNotFoundError:
        raise InputError(str(path), "<file>", "checkpoint not found") from None
    model = TFPP(TFPPConfig.from_dict(ck["config"]))
    model.load_state_dict(ck["model"])
    return model.eval(), ck


@torch.no_grad()
def evaluate(model: TFPP, loader, max_batches: int | None = None) -> dict:
    model.eval()
    sums: dict[str, float] = {}
    n = 0
    for bi, batch in enumerate(loader):
        if max_batches is not None and bi >= max_batches:
            break
        out = model(normalise(batch["image"]), batch["bev"], batch["cmd"])
        _, logs = tfpp_loss(out, batch)
        err = (out["path"] - batch["path"]).norm(dim=-1)
        valid = batch["path_valid"]
        logs["ade"] = float((err * valid).sum() / valid.sum().clamp(min=1))
        logs["fde"] = float((err[:, -1] * valid[:, -1]).sum() / valid[:, -1].sum().clamp(min=1))
        logs["speed_acc"] = float((out["speed_logits"].argmax(-1) == batch["speed_label"].argmax(-1)).float().mean())
        logs["speed_mae"] = float((out["speed"] - batch["speed"]).abs().mean())
        k = len(batch["name"])
        for key, v in logs.items():
            sums[key] = sums.get(key, 0.0) + v * k
        n += k
    return {"loss": {k: v / max(n, 1) for k, v in sums.items()}, "frames": n}


def train(cfg: TFPPConfig, train_ds, val_ds, out_dir: str | Path, epochs: int, batch_size: int = 16,
          lr: float = 5e-4, resume: bool = False, threads: int | None = None, val_batches: int | None = None,
          seed: int = 0, save_every: int = 200, max_steps: int | None = None, log=print) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if threads:
        torch.set_num_threads(threads)
    torch.manual_seed(seed)
    model = TFPP(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=0.01)
    start_epoch, step, history, skip = 0, 0, [], 0
    last = out / "last.pt"
    steps_per_epoch = math.ceil(len(train_ds) / batch_size)
    if resume and last.exists():
        ck = torch.load(last, map_location="cpu", weights_only=False)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        step, history = ck["step"], ck["history"]
        start_epoch = ck["epoch"] + 1 if ck.get("epoch_done", True) else ck["epoch"]
        skip = 0 if ck.get("epoch_done", True) else step - ck["epoch"] * steps_per_epoch
        log(f"resumed from {last} at epoch {start_epoch} step {step}")
    log(f"TF++-style {cfg.name}: {parameter_count(model) / 1e6:.2f}M parameters, {len(train_ds)} train / "
        f"{len(val_ds)} val frames")
    best = min((h["val"]["loss"]["total"] for h in history), default=math.inf)
    total_steps = epochs * steps_per_epoch
    for epoch in range(start_epoch, epochs):
        g = torch.Generator().manual_seed(seed * 1000 + epoch)  # the same order when an epoch is resumed
        loader = DataLoader(train_ds, batch_size=batch_size, shuffle=True, generator=g, collate_fn=collate_tfpp,
                            num_workers=0)
        model.train()
        t0, sums, seen = time.time(), {}, 0
        for bi, batch in enumerate(loader):
            if bi < skip:
                continue
            for group in opt.param_groups:
                group["lr"] = cosine_lr(lr, step, total_steps)
            image = (batch["image"] + IMAGE_NOISE * torch.randn_like(batch["image"])).clamp(0, 1)
            outp = model(normalise(image), batch["bev"], batch["cmd"])
            loss, logs = tfpp_loss(outp, batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            step += 1
            seen += len(batch["name"])
            for k, v in logs.items():
                sums[k] = sums.get(k, 0.0) + v * len(batch["name"])
            if save_every and step % save_every == 0:
                save_checkpoint(last, model, opt, epoch, step, history, False)
                log(f"step {step}: loss {logs['total']:.3f} (path {logs['path_l1']:.3f}, speed {logs['speed_ce']:.3f})")
            if max_steps is not None and step >= max_steps:
                break
        skip = 0
        train_logs = {k: v / max(seen, 1) for k, v in sums.items()}
        val = evaluate(model, DataLoader(val_ds, batch_size=batch_size, collate_fn=collate_tfpp), val_batches)
        rec = {"epoch": epoch, "step": step, "train": train_logs, "val": val, "seconds": time.time() - t0,
               "frames_per_hour": seen / max(1e-6, time.time() - t0) * 3600}
        history.append(rec)
        vl = val["loss"]
        log(f"epoch {epoch}: train {train_logs.get('total', 0):.3f} val {vl.get('total', 0):.3f} "
            f"ADE {vl.get('ade', float('nan')):.2f} m FDE {vl.get('fde', float('nan')):.2f} m "
            f"speed acc {vl.get('speed_acc', float('nan')):.2f} ({rec['frames_per_hour']:.0f} frames/h)")
        save_checkpoint(last, model, opt, epoch, step, history, True)
        if vl.get("total", math.inf) < best:
            best = vl["total"]
            save_checkpoint(out / "best.pt", model, opt, epoch, step, history, True)
        (out / "history.json").write_text(json.dumps(history, indent=1, default=float))
        if max_steps is not None and step >= max_steps:
            break
    return out / "best.pt"


def _subset(ds, limit: int | None, seed: int):
    if not limit or limit >= len(ds):
        return ds
    idx = np.random.default_rng(seed).choice(len(ds), size=limit, replace=False)
    return Subset(ds, sorted(int(i) for i in idx))


def add_parser(sub) -> None:
    """`wzbench-train tfpp ...` (mounted by agents.train_cli)."""
    t = sub.add_parser("tfpp", help="train the TF++-style baseline (camera + LiDAR BEV, path + target speed)")
    t.add_argument("--data", required=True, help="dataset folder written by `wzbench wave generate`")
    t.add_argument("--out", required=True, help="run folder (checkpoints, history.json)")
    t.add_argument("--epochs", type=int, default=8)
    t.add_argument("--batch-size", type=int, default=16)
    t.add_argument("--lr", type=float, default=5e-4)
    t.add_argument("--resume", action="store_true", help="continue from OUT/last.pt (mid-epoch too)")
    t.add_argument("--threads", type=int, default=None)
    t.add_argument("--val-batches", type=int, default=None, help="cap validation batches per epoch")
    t.add_argument("--limit", type=int, default=None, help="random subset of N training frames (smoke runs)")
    t.add_argument("--val-limit", type=int, default=None, help="random subset of N validation frames")
    t.add_argument("--max-steps", type=int, default=None, help="stop after N optimiser steps")
    t.add_argument("--save-every", type=int, default=200, help="also write last.pt every N steps")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--export", help="after training, write the stripped best.pt here (agents/weights/tfpp_tiny.pt)")
    t.set_defaults(func=cmd_train)


def cmd_train(args) -> int:
    cfg = TFPPConfig()
    res = (cfg.image_width, cfg.image_height)
    train_ds = TFPPDataset(args.data, "train", resolution=res, command_dropout=0.5, seed=args.seed)
    val_ds = TFPPDataset(args.data, "val", resolution=res)
    best = train(cfg, _subset(train_ds, args.limit, args.seed), _subset(val_ds, args.val_limit, args.seed + 1),
                 args.out, args.epochs, args.batch_size, args.lr, args.resume, args.threads, args.val_batches,
                 args.seed, args.save_every, args.max_steps)
    if args.export:
        Path(args.export).parent.mkdir(parents=True, exist_ok=True)
        export_weights(best if best.exists() else Path(args.out) / "last.pt", args.export)
        print(f"exported {args.export}")
    return 0
