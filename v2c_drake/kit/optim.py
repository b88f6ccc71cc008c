"""``OptimizerConfig`` / ``make_optimizer``, and ``ScheduleConfig`` / ``Schedule``: the learning
rate of every optimiser step, in one of two shapes, "cosine" (a linear warm-up, then a cosine to
0 at the last step, or per epoch) or "one_cycle" (torch's ``OneCycleLR`` with its parameters,
Adam's beta1 or SGD's momentum cycled against the rate)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import torch

OPTIMIZERS = ("adam", "sgd")


SCHEDULE_SHAPES = ("cosine", "one_cycle")


@dataclass(frozen=True)
class OptimizerConfig:
    name: str = "adam"  # "adam": AdamW (Adam with decoupled weight decay); "sgd": SGD with momentum
    lr: float = 1e-3  # peak learning rate; the schedule sets the rate of each step
    weight_decay: float = 0.0
    momentum: float = 0.9  # SGD's (unused by adam)

    def __post_init__(self):
        if self.name not in OPTIMIZERS:
            raise ValueError(f"name {self.name!r}: allowed {', '.join(OPTIMIZERS)}")
        if self.lr <= 0 or self.weight_decay < 0:
            raise ValueError(f"need lr > 0 and weight_decay >= 0, got {self.lr}, {self.weight_decay}")


def make_optimizer(parameters: Iterable[torch.nn.Parameter], config: OptimizerConfig) -> torch.optim.Optimizer:
    """The optimiser ``config`` names, over ``parameters``."""
    if config.name == "sgd":
        return torch.optim.SGD(parameters, lr=config.lr, momentum=config.momentum,
                               weight_decay=config.weight_decay)
    return torch.optim.AdamW(parameters, lr=config.lr, weight_decay=config.weight_decay)


@dataclass(frozen=True)
class ScheduleConfig:
    shape: str = "cosine"  # "cosine" or "one_cycle" (see Schedule)
    per: str = "step"  # "step": a new rate every optimiser step; "epoch": one rate per epoch
    warmup: int = 0  # cosine: steps (epochs when per epoch) of linear warm-up to the peak
    pct_start: float = 0.3  # one_cycle: share of the steps spent rising to the peak
    div_factor: float = 25.0  # one_cycle: it starts at peak / div_factor ...
    final_div_factor: float = 1e4  # ... and ends at peak / div_factor / final_div_factor
    momentum: tuple[float, float] = (0.85, 0.95)  # one_cycle: the momentum at the peak, at both ends

    def __post_init__(self):
        if self.shape not in SCHEDULE_SHAPES:
            raise ValueError(f"shape {self.shape!r}: allowed {', '.join(SCHEDULE_SHAPES)}")
        if self.per not in ("step", "epoch"):
            raise ValueError(f"per {self.per!r}: allowed step, epoch")
        if self.warmup < 0 or not 0 < self.pct_start < 1:
            raise ValueError(f"need warmup >= 0 and 0 < pct_start < 1, got {self.warmup}, {self.pct_start}")
        object.__setattr__(self, "momentum", tuple(self.momentum))


class Schedule:
    """The learning rate of a run of ``epochs`` epochs of ``steps_per_epoch`` optimiser steps,
    peak ``lr``, shaped by ``config``:

    - "cosine": ``lr * (i + 1) / warmup`` over the first ``warmup`` steps, then
      ``lr * (1 + cos(pi * (i - warmup) / (total - warmup))) / 2``, 0 at step ``total``; with
      ``per`` "epoch" the steps are epochs (the rate changes at each epoch's start).
    - "one_cycle": torch's ``OneCycleLR`` (cosine annealing, two phases) step for step: from
      ``lr / div_factor`` up to ``lr`` over ``pct_start`` of the steps, then down to
      ``lr / div_factor / final_div_factor``, with Adam's beta1 (SGD's momentum) going from
      ``momentum[1]`` down to ``momentum[0]`` and back against it.
    """

    def __init__(self, config: ScheduleConfig, lr: float, steps_per_epoch: int, epochs: int):
        self.config, self.lr, self.steps_per_epoch = config, lr, steps_per_epoch
        self.total = epochs if config.per == "epoch" else epochs * steps_per_epoch

    def at(self, epoch: int, step: int) -> tuple[float, float | None]:
        """(learning rate, momentum or None) for optimiser step ``step`` (0-based) of epoch
        ``epoch`` (0-based)."""
        c = self.config
        i = epoch if c.per == "epoch" else epoch * self.steps_per_epoch + step
        if c.shape == "cosine":
            if i < c.warmup:
                return self.lr * (i + 1) / c.warmup, None
            progress = (i - c.warmup) / max(1, self.total - c.warmup)
            return self.lr * 0.5 * (1 + math.cos(math.pi * min(1.0, progress))), None
        # one_cycle, as torch.optim.lr_scheduler.OneCycleLR computes it
        peak_end, last = float(c.pct_start * self.total) - 1, self.total - 1
        low, high = c.momentum
        start_lr = self.lr / c.div_factor
        if i <= peak_end:
            pct = i / peak_end
            return _cos_anneal(start_lr, self.lr, pct), _cos_anneal(high, low, pct)
        pct = (i - peak_end) / (last - peak_end)
        return _cos_anneal(self.lr, start_lr / c.final_div_factor, pct), _cos_anneal(low, high, pct)

    def apply(self, optimizer: torch.optim.Optimizer, epoch: int, step: int) -> float:
        """Sets ``optimizer``'s rate (and momentum) for the step; returns the rate."""
        lr, momentum = self.at(epoch, step)
        for group in optimizer.param_groups:
            group["lr"] = lr
            if momentum is not None:
                if "betas" in group:
                    group["betas"] = (momentum, *group["betas"][1:])
                else:
                    group["momentum"] = momentum
        return lr


def _cos_anneal(start: float, end: float, pct: float) -> float:
    return end + (start - end) / 2.0 * (math.cos(math.pi * pct) + 1)

