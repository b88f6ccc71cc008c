"""``fit``: the one training loop every network trains by. A network brings its data set, a step
function (a batch -> its losses) and an evaluation function (-> its val metrics); ``fit`` owns
the rest: each epoch's order of the items, drawn from the run's generator; each process's share
of every global batch, read by a DataLoader; the learning rate of every step (``Schedule``); the
backward pass with the loss scaler of mixed precision and the gradient's clip
(``Process.step``); the epoch's mean losses over the processes; the evaluation in the main
process; the checkpoint after every epoch and the bit-exact resume from it; the progress bar and
one log line an epoch.

A run (``start_run``) may train in several ``Phase``s one after the other, each with its own
optimiser over its own parameters (GNet: the whole network, then its classifier alone). Its
checkpoint names the phase it was written in (its ``stage``), and a rerun resumes there
(``TrainingRun.resume``): the phases before it are done, and may not grow.

A step gets a ``Batch``: this process's share of a global batch, as the data set's collate
makes it, and the global batch's item indices (from which a step draws what the whole batch
shares, such as its augmentations, from ``TrainingRun.generator``, so every process draws
alike). It returns this process's part of the global batch's losses, a dict whose "loss" is
what the backward pass takes and whose other entries are logged (``loss_<name>``): each the
share's sums divided by the global batch's counts, so that the processes' parts add up to the
batch's (``Process``). The step marks its forward pass with ``Process.autocast`` (float16 on
CUDA, nothing on the CPU), so that what it computes before, such as an augmentation, stays in
float32.
"""

from __future__ import annotations

import math
import pathlib
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import torch

from v2c_drake.errors import InputError
from v2c_drake.kit.checkpoints import load_checkpoint, restore, save_checkpoint
from v2c_drake.kit.devices import map_tensors, seed_everything
from v2c_drake.kit.distributed import Process
from v2c_drake.kit.optim import OptimizerConfig, Schedule, ScheduleConfig, make_optimizer
from v2c_drake.progress import progress_bar


@dataclass(frozen=True)
class Phase:
    """``epochs`` epochs over a data set, ``batch_size`` items a global batch, by ``optimizer``
    at the rates of ``schedule``; ``clip``: the gradient's norm is clipped to it (None: not).
    ``name`` is the checkpoint's stage and labels the phase's records, progress and log."""

    name: str
    epochs: int
    batch_size: int
    optimizer: OptimizerConfig
    schedule: ScheduleConfig
    clip: float | None = None


@dataclass(frozen=True)
class Batch:
    """A step's input: ``data``, this process's share of the global batch as the data set's
    collate makes it (on the CPU; an empty share's tensors have no rows), and ``indices``, the
    global batch's items (positions in the data set) in order."""

    data: Any
    indices: torch.Tensor


class TrainingRun:
    """A run's state: its network ``model`` on ``proc``'s device, the loss ``scaler``, the
    ``generator`` the run draws from, the per-epoch ``history`` and the phase in progress (its
    ``optimizer`` and the ``epoch``s of it done). ``start_run`` makes it; ``fit`` trains it."""

    def __init__(self, model: torch.nn.Module, generator: torch.Generator, proc: Process,
                 ckpt_path: pathlib.Path, settings: dict, recipe: dict, ckpt: dict | None, log: Callable):
        self.model, self.generator, self.proc = model, generator, proc
        self.scaler = proc.grad_scaler()
        self.ckpt_path, self.settings, self.recipe, self.log = ckpt_path, settings, recipe, log
        self.fresh = ckpt is None  # no checkpoint to resume: the weights are those ``build`` made
        self.history: list[dict] = []
        self.phase: str | None = None
        self.optimizer: torch.optim.Optimizer | None = None
        self.epoch = 0
        self._ckpt = ckpt  # until the phase it was written in resumes

    def resume(self, phase: Phase, parameters: Iterable[torch.nn.Parameter] | None = None) -> int:
        """Starts ``phase`` (once; again a no-op): its optimiser over ``parameters`` (None: the
        model's). Returns the epochs of it done: when the checkpoint was written in this phase,
        its (the weights, the optimiser, every random state and the history put back); when it
        was written in a later phase, all that this phase had (InputError if ``phase`` asks for
        more); else 0."""
        if self.phase == phase.name:
            return self.epoch
        self.phase, self.epoch = phase.name, 0
        self.optimizer = make_optimizer(self.model.parameters() if parameters is None else parameters,
                                        phase.optimizer)
        ckpt = self._ckpt
        if ckpt is None:
            return 0
        if ckpt["stage"] == phase.name:
            restore(ckpt, self.model, self.optimizer, self.generator, self.scaler)
            self.epoch, self.history, self._ckpt = ckpt["epoch"], ckpt["history"], None
            self.log(f"resuming {self.ckpt_path} in phase {phase.name} after epoch {self.epoch}")
            return self.epoch
        self.epoch = sum(h.get("phase") == phase.name for h in ckpt["history"])
        if not self.epoch:
            raise InputError(f"{self.ckpt_path}: a checkpoint of phase {ckpt['stage']!r}, not {phase.name!r}; "
                             "delete it to start over")
        if phase.epochs > self.epoch:
            raise InputError(f"{self.ckpt_path}: its {ckpt['stage']} phase has begun, so its {self.epoch} "
                             f"{phase.name} epochs cannot grow to {phase.epochs}; delete it to start over")
        return self.epoch

    def save(self) -> None:
        """The run's state after an epoch to its checkpoint, by the main process."""
        if self.proc.main:
            save_checkpoint(self.ckpt_path, model=self.model, optimizer=self.optimizer, stage=self.phase,
                            epoch=self.epoch, history=self.history, settings=self.settings, recipe=self.recipe,
                            generator=self.generator, scaler=self.scaler)


def start_run(ckpt_path: pathlib.Path, settings: dict, recipe: dict, seed: int,
              build: Callable[[], torch.nn.Module], proc: Process, log: Callable = print) -> TrainingRun:
    """A run, fresh or to resume: the checkpoint at ``ckpt_path`` read first (refused when its
    ``settings`` differ: ``load_checkpoint``), then every random state seeded with ``seed`` and
    the network made by ``build()`` on ``proc``'s device. ``recipe``: the recipe dict the
    checkpoints record; ``log``: where the run says its resume and its epochs."""
    ckpt = load_checkpoint(ckpt_path, settings)
    generator = seed_everything(seed)
    return TrainingRun(proc.prepare(build()), generator, proc, ckpt_path, settings, recipe, ckpt, log)


def fit(run: TrainingRun, phase: Phase, data: torch.utils.data.Dataset, step: Callable[[Batch], dict],
        evaluate: Callable[[], dict] | None = None, *, trains: torch.nn.Module | None = None,
        collate: Callable | None = None, loader_workers: int = 0, progress: bool = True) -> list[dict]:
    """Trains ``run`` through ``phase``'s epochs not yet done (``TrainingRun.resume``) over
    ``data`` (items collated by ``collate``; None: torch's default) and returns the run's history.

    Each epoch: ``trains`` (the part of the model the phase trains, its parameters the
    optimiser's; None: the whole model) in training mode, the rest in eval mode; the items in an
    order drawn from the run's generator, cut into global batches of ``phase.batch_size``, this process's share of
    each read by a DataLoader of ``loader_workers`` worker processes (0: this one); for each, the
    step's rate set, ``step(Batch)``'s "loss" back-propagated and stepped; then the model in eval
    mode without gradients for ``evaluate()`` (main process only), and a record appended to the
    history: {"phase", "epoch", "loss" and "loss_<name>" (the means over the epoch's items, over
    all processes), the evaluation's entries, "steps" (optimiser steps), "seconds"},
    checkpointed and logged (``run.log``)."""
    proc = run.proc
    done = run.resume(phase, None if trains is None else trains.parameters())
    module = run.model if trains is None else trains
    steps = math.ceil(len(data) / phase.batch_size)
    schedule = Schedule(phase.schedule, phase.optimizer.lr, steps, phase.epochs)
    for epoch in range(done, phase.epochs):
        t0 = time.time()
        run.model.eval()  # what the phase does not train computes as at inference
        module.train()
        order = torch.randperm(len(data), generator=run.generator)
        batches = [order[s * phase.batch_size:(s + 1) * phase.batch_size] for s in range(steps)]
        shares = [proc.share(b) for b in batches]
        # an empty share reads the batch's first item, cut to no rows below; the loader draws its
        # workers' seeds from a generator of its own, not from torch's
        loader = torch.utils.data.DataLoader(
            data, batch_sampler=[(m if len(m) else b[:1]).tolist() for b, m in zip(batches, shares)],
            num_workers=loader_workers, collate_fn=collate, pin_memory=proc.device.type == "cuda",
            generator=torch.Generator())
        sums: dict[str, float] = {}
        bar = progress_bar(loader, desc=f"{phase.name} {epoch + 1}/{phase.epochs}", unit="step",
                           disable=not progress)
        for s, share in enumerate(bar):
            if not len(shares[s]):
                share = map_tensors(share, lambda t: t[:0])
            schedule.apply(run.optimizer, epoch, s)
            losses = step(Batch(share, batches[s]))
            proc.step(losses["loss"], run.optimizer, run.scaler, clip=phase.clip)
            names = ["loss", *(name for name in losses if name != "loss")]
            totals = proc.total(torch.stack([losses[name].detach().float() for name in names])).tolist()
            for name, value in zip(names, totals):
                sums[name] = sums.get(name, 0.0) + value * len(batches[s])
            bar.set_postfix(loss=f"{totals[0]:.3f}")
        bar.close()
        metrics = {}
        if evaluate is not None and proc.main:
            run.model.eval()
            with torch.no_grad():
                metrics = evaluate()
        record = {"phase": phase.name, "epoch": epoch + 1,
                  **{(name if name == "loss" else f"loss_{name}"): v / len(data) for name, v in sums.items()},
                  **metrics, "steps": steps, "seconds": time.time() - t0}
        run.history, run.epoch = run.history + [record], epoch + 1
        run.save()
        run.log(describe(record, phase.epochs))
    return run.history


def describe(record: dict, epochs: int) -> str:
    """A history record as a log line: "joint epoch 3/10: loss 0.4127 (seg 0.3012, cls 0.1115),
    val_foreground_iou 0.6021, 41 s"."""
    parts = ", ".join(f"{k[5:]} {v:.4f}" for k, v in record.items() if k.startswith("loss_"))
    metrics = "".join(f", {k} {'-' if v is None else f'{v:.4f}'}" for k, v in record.items()
                      if k not in ("phase", "epoch", "loss", "steps", "seconds") and not k.startswith("loss_"))
    return (f"{record['phase']} epoch {record['epoch']}/{epochs}: loss {record['loss']:.4f}"
            f"{f' ({parts})' if parts else ''}{metrics}, {record['seconds']:.0f} s")
