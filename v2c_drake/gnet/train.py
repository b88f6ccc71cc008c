"""Training GNet on a `v2c data gnet` set: L = L_seg + L_cls (paper eqs. 3-5), by SGD with momentum
(the paper) or Adam.

Each step takes ``batch_size`` training images (the paper: 10), the pixel-wise cross entropy of
the segmentation, and the classifier's cross entropy on the colour-mask crops of the images'
visible objects (ground-truth instance masks; at most ``max_crops`` of them per step, drawn at
random, which bounds the step's cost). The learning rate warms up linearly over the first
``warmup_steps`` and then follows a cosine to zero at the last step.

``optimizer`` "sgd" is the paper's (momentum 0.9, weight decay 5e-4, peak ``lr``); "adam"
(AdamW, peak ``adam_lr``, weight decay 1e-4) is what the shipped weights were trained with: on
2 CPU cores only a few hundred steps fit, and there SGD was still predicting background
everywhere after 280 steps (val foreground IoU 0.0 after 1-2 epochs of the 2000-image set, at
lr 0.03 and 0.05) while Adam segments objects within tens of steps.

The trained network labels pixels with categories (``SegNetConfig.num_classes`` 18, our
improvement over the paper's binary mask: clusters are taken per category, so a fruit on a plate
and two blocks side by side stay apart); its grasp labels still come from the classifier.

After every epoch the whole state (weights, optimiser, epoch, history) goes atomically to
``<out>.ckpt``; ``train`` resumes from it when it exists (with the same settings, except that
the epoch count may grow, which stretches the learning-rate schedule), and the final
weights are written with ``GNet.save`` to ``out``. Per-epoch metrics: the mean loss parts and a
quick foreground IoU on up to ``val_images`` test-split images at the network's resolution.
"""

from __future__ import annotations

import math
import pathlib
import time
from dataclasses import asdict, dataclass

import torch
from tqdm import tqdm

from v2c_drake.data.gnet_dataset import GNetDataset, collate
from v2c_drake.errors import InputError
from v2c_drake.gnet.model import INPUT_CHANNELS, GNet, GNetConfig
from v2c_drake.gnet.segnet import SegNetConfig
from v2c_drake.io import atomic_path
from v2c_drake.labels import NUM_CLASSES


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 10
    batch_size: int = 10  # images per step (the paper's 10)
    optimizer: str = "sgd"  # "sgd" (the paper) or "adam"
    lr: float = 0.05  # peak learning rate of SGD
    momentum: float = 0.9
    weight_decay: float = 5e-4
    adam_lr: float = 2e-3  # peak learning rate of Adam
    adam_weight_decay: float = 1e-4
    warmup_steps: int = 20
    max_crops: int = 24  # classifier crops per step, a random subset of the batch's objects
    val_images: int = 24  # test-split images for the per-epoch foreground IoU
    seed: int = 0


def model_config(input: str) -> GNetConfig:
    """The shipped GNet: slim SegNet (16..128) at 180x240 with per-category masks."""
    if input not in INPUT_CHANNELS:
        raise InputError(f"--input {input!r}: allowed {', '.join(INPUT_CHANNELS)}")
    return GNetConfig(input=input, segnet=SegNetConfig(in_channels=INPUT_CHANNELS[input],
                                                         num_classes=NUM_CLASSES + 1))


def checkpoint_path(out: str | pathlib.Path) -> pathlib.Path:
    out = pathlib.Path(out)
    return out.with_name(out.name + ".ckpt")


def _lr(peak: float, warmup: int, step: int, total: int) -> float:
    """Linear warm-up to ``peak`` over ``warmup`` steps, then a cosine to 0 at step ``total``."""
    if step < warmup:
        return peak * (step + 1) / warmup
    progress = (step - warmup) / max(1, total - warmup)
    return peak * 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))


@torch.no_grad()
def quick_foreground_iou(model: GNet, data: GNetDataset, count: int) -> float:
    """Foreground IoU (any object vs background, object where P(background) < 1/2, as
    ``GNet.detect``) over the first ``count`` items of ``data``, at the network's resolution."""
    model.eval()
    inter = union = 0
    for i in range(min(count, len(data))):
        item = data[i]
        pred = model.segnet(item["image"][None])[0].softmax(0)[0] < 0.5  # as GNet.detect
        truth = item["seg_target"] > 0
        inter += int((pred & truth).sum())
        union += int((pred | truth).sum())
    model.train()
    return inter / max(union, 1)


def train(data: str | pathlib.Path, out: str | pathlib.Path, input: str = "rgbd",
          config: TrainConfig = TrainConfig(), gnet_config: GNetConfig | None = None,
          progress: bool = True, log=print) -> list[dict]:
    """Trains a GNet on the set at ``data`` and saves it to ``out`` (resuming from ``out``.ckpt
    when present). Returns the per-epoch history (dicts of floats)."""
    gnet_config = model_config(input) if gnet_config is None else gnet_config
    if config.epochs < 1 or config.batch_size < 1:
        raise InputError(f"--epochs and --batch-size must be >= 1, got {config.epochs}, {config.batch_size}")
    if config.optimizer not in ("sgd", "adam"):
        raise InputError(f"--optimizer {config.optimizer!r}: allowed sgd, adam")
    train_set = GNetDataset(data, gnet_config, "train", cache=True)
    try:
        val_set = GNetDataset(data, gnet_config, "test", cache=True)
    except InputError:  # a tiny set may have no test image; validate on training images then
        val_set = train_set
    torch.manual_seed(config.seed)
    model = GNet(gnet_config)
    if config.optimizer == "sgd":
        optimizer = torch.optim.SGD(model.parameters(), lr=config.lr, momentum=config.momentum,
                                    weight_decay=config.weight_decay)
        peak = config.lr
    else:
        optimizer = torch.optim.AdamW(model.parameters(), lr=config.adam_lr,
                                      weight_decay=config.adam_weight_decay)
        peak = config.adam_lr
    steps_per_epoch = math.ceil(len(train_set) / config.batch_size)
    total_steps = steps_per_epoch * config.epochs
    ckpt_path = checkpoint_path(out)
    history, start_epoch = [], 0
    settings = {"model": asdict(gnet_config), "train": asdict(config), "images": len(train_set)}
    if ckpt_path.is_file():
        try:
            ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=True)
            saved = ckpt["settings"]
        except Exception as e:
            raise InputError(f"{ckpt_path}: unreadable training checkpoint ({type(e).__name__}); delete it to start over") from e
        if _comparable(saved) != _comparable(_jsonable(settings)):
            raise InputError(f"{ckpt_path}: a checkpoint of a run with other settings; delete it to start over")
        model.load_state_dict(ckpt["state_dict"])
        optimizer.load_state_dict(ckpt["optimizer"])
        history, start_epoch = ckpt["history"], ckpt["epoch"]
        log(f"resuming from {ckpt_path} after epoch {start_epoch}")
    model.train()
    for epoch in range(start_epoch, config.epochs):
        t0 = time.time()
        order = torch.randperm(len(train_set), generator=torch.Generator().manual_seed(config.seed * 1000 + epoch))
        crop_gen = torch.Generator().manual_seed(config.seed * 1000 + epoch + 1)
        sums = {"total": 0.0, "seg": 0.0, "cls": 0.0}
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}/{config.epochs}", unit="step",
                   disable=not progress)
        for s in bar:
            step = epoch * steps_per_epoch + s
            for group in optimizer.param_groups:
                group["lr"] = _lr(peak, config.warmup_steps, step, total_steps)
            idx = order[s * config.batch_size:(s + 1) * config.batch_size].tolist()
            batch = collate([train_set[i] for i in idx])
            n = len(batch["crops"])
            if n > config.max_crops:
                keep = torch.randperm(n, generator=crop_gen)[:config.max_crops]
                batch["crops"], batch["crop_labels"] = batch["crops"][keep], batch["crop_labels"][keep]
            loss, parts = model.loss(batch)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            for k in sums:
                sums[k] += parts[k]
            bar.set_postfix(loss=f"{parts['total']:.3f}", seg=f"{parts['seg']:.3f}", cls=f"{parts['cls']:.3f}")
        bar.close()
        record = {"epoch": epoch + 1, **{f"loss_{k}": v / steps_per_epoch for k, v in sums.items()},
                  "val_foreground_iou": quick_foreground_iou(model, val_set, config.val_images),
                  "seconds": time.time() - t0}
        history.append(record)
        log(f"epoch {epoch + 1}: loss {record['loss_total']:.4f} (seg {record['loss_seg']:.4f}, "
            f"cls {record['loss_cls']:.4f}), val foreground IoU {record['val_foreground_iou']:.4f}, "
            f"{record['seconds']:.0f} s")
        with atomic_path(ckpt_path) as tmp:
            torch.save({"settings": _jsonable(settings), "state_dict": model.state_dict(),
                        "optimizer": optimizer.state_dict(), "epoch": epoch + 1, "history": history}, tmp)
    model.save(out)
    return history


def _comparable(settings: dict) -> dict:
    """The settings a resumed run must share with the checkpoint's: all but the epoch count
    (a run may be extended by more epochs)."""
    return {**settings, "train": {k: v for k, v in settings["train"].items() if k != "epochs"}}


def _jsonable(x):
    """Tuples -> lists, recursively, so settings compare equal after a save/load round trip."""
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x
