"""BF training / evaluation, leave-one-scenario-out fine-tuning on KITTI-format data, and the BF ablation table.

Same loop shape as BF++ (agents/bfpp/train.py): AdamW (weight decay 0.05), gradient clipping 1.0, Gaussian
image noise 0.02, cosine decay, validation every epoch with the open-loop metrics (50 samples per curve, the
BF protocol), ``last.pt`` every epoch (``--resume``), ``best.pt`` on the best validation loss, history.json.
Two parameter groups: backbone at ``lr * backbone_lr_mult``, everything else at ``lr``.

    wzbench-train bf --model bf-distinct|bf-integrated --data DATA --out RUN [--config tiny|full] [--resume]
    wzbench-train finetune --model bf-distinct|bf-integrated|bfpp --init CKPT --data KITTI --holdout-scenario N --out RUN
    wzbench-train bf-ablation --data DATA --run bf_integrated=RUN_I/best.pt --run bf_distinct=RUN_D/best.pt \
        [--run bfpp_cam=agents/weights/bfpp_cam_tiny.pt] [--closed bf_distinct=results/bf_distinct ...] --out DIR

DATA is a `wzbench wave generate` folder (splits train / val) or a KITTI-format folder
(wzbench.wave.kitti): with ``--holdout-scenario N`` it trains on every other scenario and validates on N,
otherwise it uses the fixed 90/10 hash split. Fine-tuning follows the paper (Supplementary S4.2): the complete
network for 8 epochs, backbone learning rate 0.1x the heads, batch 12, AdamW, weight decay 0.05.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import torch
from torch.utils.data import DataLoader, Subset

from agents.bf.decode import decode as bf_decode
from agents.bf.loss import LAMBDA_TRAJ, bf_loss, targets_from_annotation
from agents.bf.model import BF, BFConfig, make_config, parameter_count
from agents.training import (IMAGE_NOISE, EpochProgress, atomic_save, cosine_lr, epoch_order, normalise,
                             order_loader, to_torch_targets)
from wzbench.errors import InputError
from wzbench.wave.dataset import WaveDataset, collate, spread_indices

MODELS = {"bf-integrated": "integrated", "bf-distinct": "distinct"}
FINETUNE_EPOCHS = 8
FINETUNE_BACKBONE_MULT = 0.1


# ------------------------------------------------------------------------------------ model plumbing
def model_kind(model) -> str:
    return "bf" if isinstance(model, BF) else "bfpp"


def backbone_of(model):
    return model.backbone if isinstance(model, BF) else model.trunk


def forward(model, batch, image=None):
    image = batch["image"] if image is None else image
    if isinstance(model, BF):
        return model(normalise(image))
    return model(normalise(image), batch.get("raster") if model.cfg.use_lidar else None)


def compute_loss(model, out, batch, lambda_traj: float = LAMBDA_TRAJ):
    if isinstance(model, BF):
        return bf_loss(out, [targets_from_annotation(d) for d in batch["annotation"]], model.cfg.variant,
                       lambda_traj)
    from agents.bfpp.loss import bfpp_loss

    return bfpp_loss(out, [to_torch_targets(t) for t in batch["targets"]])


def predicted_docs(model, out, n: int) -> list[dict]:
    if isinstance(model, BF):
        return [{"boundaries": bf_decode(out, b, model.cfg.variant)} for b in range(n)]
    from agents.bfpp.decode import decode, to_boundaries

    return [{"boundaries": to_boundaries(decode(out, b))} for b in range(n)]


def load_any(path: str | Path, map_location="cpu"):
    """A BF or BF++ checkpoint -> (model in eval mode, checkpoint dict)."""
    try:
        ck = torch.load(path, map_location=map_location, weights_only=False)
    except FileNotFoundError:
        raise InputError(str(path), "<file>", "checkpoint not found") from None
    cfg = ck.get("config", {})
    if "variant" in cfg:
        model = BF(BFConfig.from_dict(cfg))
    else:
        from agents.bfpp.model import BFPP, BFPPConfig

        model = BFPP(BFPPConfig.from_dict(cfg))
    model.load_state_dict(ck["model"])
    return model.eval(), ck


def load_model(path: str | Path, map_location="cpu") -> tuple[BF, dict]:
    model, ck = load_any(path, map_location)
    if not isinstance(model, BF):
        raise InputError(str(path), "config", "not a BF checkpoint (train with `wzbench-train bf`)")
    return model, ck


def save_checkpoint(path: Path, model, opt, epoch: int, step: int, history: list, extra: dict) -> None:
    """Atomic checkpoint: `epoch` is the last completed epoch; `extra` may hold a mid-epoch `partial` state."""
    atomic_save({"config": model.cfg.to_dict(), "model": model.state_dict(), "optimizer": opt.state_dict(),
                 "epoch": epoch, "step": step, "history": history, "rng": torch.get_rng_state(), **extra}, path)


def make_optimizer(model, lr: float, backbone_lr_mult: float):
    bb = {id(p) for p in backbone_of(model).parameters()}
    groups = [{"params": [p for p in model.parameters() if id(p) in bb], "lr": lr * backbone_lr_mult, "base": lr * backbone_lr_mult},
              {"params": [p for p in model.parameters() if id(p) not in bb], "lr": lr, "base": lr}]
    return torch.optim.AdamW(groups, lr=lr, weight_decay=0.05)


# ------------------------------------------------------------------------------------------ evaluation
@torch.no_grad()
def evaluate(model, loader, max_batches: int | None = None, with_predictions: bool = False) -> dict:
    """Validation loss terms and the open-loop metrics (wzbench.openloop, 50 samples per curve)."""
    from wzbench.openloop.metrics import evaluate_frames

    model.eval()
    sums: dict[str, float] = {}
    n = 0
    preds, gts = [], []
    for bi, batch in enumerate(loader):
        if max_batches is not None and bi >= max_batches:
            break
        out = forward(model, batch)
        _, logs = compute_loss(model, out, batch)
        k = len(batch["annotation"])
        for key, v in logs.items():
            sums[key] = sums.get(key, 0.0) + v * k
        n += k
        preds += predicted_docs(model, out, k)
        gts += batch["annotation"]
    metrics = evaluate_frames(zip(preds, gts)) if gts else {}
    res = {"loss": {k: v / max(n, 1) for k, v in sums.items()}, "metrics": metrics, "frames": n}
    if with_predictions:
        res["predictions"] = preds
    return res


# -------------------------------------------------------------------------------------------- training
def train(model, train_ds, val_ds, out_dir: str | Path, epochs: int, batch_size: int = 12, lr: float = 1e-3,
          backbone_lr_mult: float = 1.0, resume: bool = False, init: str | None = None, threads: int | None = None,
          val_batches: int | None = None, seed: int = 0, lambda_traj: float = LAMBDA_TRAJ, log=print,
          extra: dict | None = None, save_every: int | None = None) -> Path:
    """Train `model` (BF or BF++); `last.pt` each epoch and, with `save_every`, every that many steps inside an
    epoch (resumable mid-epoch: same frame order, optimizer and random state), `best.pt` on the validation
    loss."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if threads:
        torch.set_num_threads(threads)
    torch.manual_seed(seed)
    start_epoch, step, history, partial = 0, 0, [], None
    last = out / "last.pt"
    if init and not (resume and last.exists()):
        parent = torch.load(init, map_location="cpu", weights_only=False)
        missing, unexpected = model.load_state_dict(parent["model"], strict=False)
        if unexpected:
            raise InputError(init, "model", f"unexpected weights {unexpected[:3]}")
        log(f"initialised from {init} (new: {len(missing)} tensors)")
    opt = make_optimizer(model, lr, backbone_lr_mult)
    if resume and last.exists():
        ck = torch.load(last, map_location="cpu", weights_only=False)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        start_epoch, step, history = ck["epoch"] + 1, ck["step"], ck["history"]
        partial = ck.get("partial")  # a checkpoint taken inside epoch ck["epoch"] + 1
        if ck.get("rng") is not None:
            torch.set_rng_state(ck["rng"])
        log(f"resumed from {last} at epoch {start_epoch}" + (f", batch {partial['batches']}" if partial else ""))
    name = (f"BF-{model.cfg.variant} {model.cfg.name}" if isinstance(model, BF) else f"BF++ {model.cfg.name}")
    log(f"{name}: {parameter_count(model) / 1e6:.2f}M parameters "
        f"(backbone {parameter_count(backbone_of(model)) / 1e6:.2f}M at {backbone_lr_mult:g}x lr), "
        f"{len(train_ds)} train / {len(val_ds)} val frames")
    g = torch.Generator().manual_seed(seed)
    best = min((h["val"]["loss"]["total"] for h in history), default=math.inf)
    for epoch in range(start_epoch, epochs):
        g.manual_seed(seed * 1000 + epoch)
        order = epoch_order(len(train_ds), batch_size, g)  # the shuffling loader's order, resumable
        progress = EpochProgress(epoch, partial)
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
            for group in opt.param_groups:
                group["lr"] = cosine_lr(group["base"], step, total_steps)
            image = (batch["image"] + IMAGE_NOISE * torch.randn_like(batch["image"])).clamp(0, 1)
            outp = forward(model, batch, image)
            loss, logs = compute_loss(model, outp, batch, lambda_traj)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            step += 1
            progress.add(logs, len(batch["annotation"]))
            if hasattr(it, "set_postfix"):
                it.set_postfix(loss=f"{logs['total']:.2f}")
            if save_every and progress.batches % save_every == 0 and progress.batches * batch_size < len(order):
                save_checkpoint(last, model, opt, epoch - 1, step, history,
                                {**(extra or {}), "partial": progress.state()})
        train_logs, seen = progress.means(), progress.seen
        val = evaluate(model, DataLoader(val_ds, batch_size=batch_size, collate_fn=collate), val_batches)
        rec = {"epoch": epoch, "train": train_logs, "val": val, "seconds": progress.seconds(),
               "frames_per_hour": seen / max(1e-6, progress.seconds()) * 3600}
        history.append(rec)
        f1 = val["metrics"].get("overall", {}).get("0.5", {}).get("f1")
        log(f"epoch {epoch}: train {train_logs.get('total', 0):.3f} val {val['loss'].get('total', 0):.3f} "
            f"F1@0.5 {f1 if f1 is not None else float('nan'):.3f} ({rec['frames_per_hour']:.0f} frames/h)")
        save_checkpoint(last, model, opt, epoch, step, history, extra or {})
        if val["loss"].get("total", math.inf) < best:
            best = val["loss"]["total"]
            save_checkpoint(out / "best.pt", model, opt, epoch, step, history, extra or {})
        (out / "history.json").write_text(json.dumps(history, indent=1, default=float))
    return out / "best.pt"


# ---------------------------------------------------------------------------------------------- data
def spread_subset(ds, limit: int | None):
    """`limit` frames spread evenly over `ds` (all of them without a limit)."""
    if limit is None or limit >= len(ds):
        return ds
    return Subset(ds, spread_indices(len(ds), limit))


def make_datasets(data: str, resolution: tuple[int, int], raster: bool = False, holdout=None,
                  limit: int | None = None, val_limit: int | None = None):
    """(train, val): KITTI layout (leave-one-scenario-out with `holdout`, else the 90/10 hash split) or a
    generated dataset's train / val splits."""
    from wzbench.wave.kitti import KittiDataset, kitti_root

    if kitti_root(data) is not None:
        tr = KittiDataset(data, "train", resolution=resolution, raster=raster, holdout=holdout)
        va = KittiDataset(data, "test" if holdout is not None else "val", resolution=resolution, raster=raster,
                          holdout=holdout)
    else:
        if holdout is not None:
            raise InputError("--holdout-scenario", str(holdout), f"{data} is not a KITTI-format folder "
                             "(export one with `wzbench wave export-kitti`)")
        tr = WaveDataset(data, "train", resolution=resolution, raster=raster)
        va = WaveDataset(data, "val", resolution=resolution, raster=raster)
    return spread_subset(tr, limit), spread_subset(va, val_limit)


def _resolution(value: str | None):
    if not value:
        return {}
    try:
        w, h = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise InputError("--resolution", value, "expected WIDTHxHEIGHT like 192x108") from None
    return {"image_width": w, "image_height": h}


def bfpp_geometry_from_calib(calib: dict, width: int) -> dict:
    """BF++ camera-geometry config fields (fov, mount height / x, pitch) from a KITTI calibration (fx only:
    the BF++ ground model assumes square pixels)."""
    from wzbench.wave.kitti import camera_pose_from_calib

    pose = camera_pose_from_calib(calib)
    fx = float(calib["P2"][0][0])
    return {"fov_deg": math.degrees(2 * math.atan(width / (2 * fx))), "cam_height": pose["z"], "cam_x": pose["x"],
            "cam_pitch_deg": pose["pitch_deg"]}


# ------------------------------------------------------------------------------------------------ CLI
def _common(p, finetune: bool) -> None:
    p.add_argument("--data", required=True, help="generated dataset or KITTI-format folder")
    p.add_argument("--out", required=True, help="run folder (checkpoints, history.json)")
    p.add_argument("--epochs", type=int, default=FINETUNE_EPOCHS)
    p.add_argument("--batch-size", type=int, default=12)
    p.add_argument("--lr", type=float, default=1e-4 if finetune else 1e-3, help="head learning rate")
    p.add_argument("--backbone-lr-mult", type=float, default=None,
                   help=f"backbone lr / head lr (default 1.0; {FINETUNE_BACKBONE_MULT} when fine-tuning)")
    p.add_argument("--holdout-scenario", default=None,
                   help="KITTI data: leave scenario N out (train on the others, validate on N)")
    p.add_argument("--init", required=finetune, help="checkpoint to start from")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--val-batches", type=int, default=None, help="cap validation batches per epoch")
    p.add_argument("--limit", type=int, default=None, help="train on N frames spread over the split (smoke runs)")
    p.add_argument("--val-limit", type=int, default=None, help="validate on N frames spread over the split")
    p.add_argument("--lambda-traj", type=float, default=LAMBDA_TRAJ, help="weight of L_traj (distinct)")
    p.add_argument("--save-every", type=int, default=200,
                   help="also checkpoint last.pt every N steps inside an epoch (0: at epoch ends only)")


def add_parser(sub) -> None:
    """`wzbench-train bf ...` and `wzbench-train finetune ...` (mounted by agents.train_cli)."""
    b = sub.add_parser("bf", help="train BF-IntegratedPlanner or BF-DistinctPlanner")
    b.add_argument("--model", required=True, choices=sorted(MODELS))
    b.add_argument("--config", default="tiny", help="tiny (CPU default) or full (Swin-T)")
    b.add_argument("--resolution", default=None, help="WxH model input (default: the config's)")
    _common(b, finetune=False)
    b.set_defaults(func=cmd_bf)
    f = sub.add_parser("finetune", help="fine-tune a BF / BF++ checkpoint (leave-one-scenario-out on KITTI data)")
    f.add_argument("--model", required=True, choices=sorted(MODELS) + ["bfpp"])
    _common(f, finetune=True)
    f.set_defaults(func=cmd_finetune)


def holdout_value(v):
    """--holdout-scenario: a KITTI scenario number, or a name."""
    if v is None:
        return None
    try:
        return int(v)
    except ValueError:
        return v


def cmd_bf(args) -> int:
    try:
        cfg = make_config(args.config, MODELS[args.model], **_resolution(args.resolution))
    except ValueError as exc:
        raise InputError("--config", args.config, str(exc)) from None
    holdout = holdout_value(args.holdout_scenario)
    mult = args.backbone_lr_mult if args.backbone_lr_mult is not None else (
        FINETUNE_BACKBONE_MULT if (holdout is not None and args.init) else 1.0)
    tr, va = make_datasets(args.data, (cfg.image_width, cfg.image_height), False, holdout, args.limit, args.val_limit)
    train(BF(cfg), tr, va, args.out, args.epochs, args.batch_size, args.lr, mult, args.resume, args.init,
          args.threads, args.val_batches, lambda_traj=args.lambda_traj, save_every=args.save_every,
          extra={"holdout_scenario": holdout, "data": str(args.data)})
    return 0


def cmd_finetune(args) -> int:
    parent, _ = load_any(args.init)
    holdout = holdout_value(args.holdout_scenario)
    if args.model == "bfpp":
        from agents.bfpp.model import BFPP, BFPPConfig
        from wzbench.wave.kitti import kitti_root

        if isinstance(parent, BF):
            raise InputError(args.init, "config", "a BF checkpoint cannot start --model bfpp")
        cfgd = parent.cfg.to_dict()
        if kitti_root(args.data) is not None:  # the real camera: geometry from the calibration
            from wzbench.wave.kitti import KittiDataset

            probe = KittiDataset(args.data, None)
            cfgd.update(bfpp_geometry_from_calib(probe.calib(0, (cfgd["image_width"], cfgd["image_height"])),
                                                 cfgd["image_width"]))
        model = BFPP(BFPPConfig.from_dict(cfgd))
        raster = model.cfg.use_lidar
    else:
        if not isinstance(parent, BF) or parent.cfg.variant != MODELS[args.model]:
            raise InputError(args.init, "config", f"not a {args.model} checkpoint")
        model = BF(parent.cfg)
        raster = False
    mult = args.backbone_lr_mult if args.backbone_lr_mult is not None else FINETUNE_BACKBONE_MULT
    tr, va = make_datasets(args.data, (model.cfg.image_width, model.cfg.image_height), raster, holdout, args.limit,
                           args.val_limit)
    train(model, tr, va, args.out, args.epochs, args.batch_size, args.lr, mult, args.resume, args.init,
          args.threads, args.val_batches, lambda_traj=args.lambda_traj, save_every=args.save_every,
          extra={"holdout_scenario": holdout, "data": str(args.data), "finetuned_from": str(args.init)})
    return 0
