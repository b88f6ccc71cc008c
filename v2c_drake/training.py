"""The training toolkit GNet's and CNet's trainers share (``gnet.train``, ``cnet.train``).

- Recipes: a network's training settings as a dataclass, read from a YAML file in ``configs/``
  by ``load_recipe`` (an unknown key or a wrong type is an InputError naming the file and the
  field), and recorded as a dict (``recipe_dict``) with its sha256 (``recipe_sha256``) in every
  checkpoint and weights file training writes.
- ``seed_everything`` (torch, numpy and python ``random``, and the run's own generator for data
  order and augmentation).
- Devices and processes: ``resolve_device`` ("auto", "cpu", "cuda", "cuda:N") and
  ``start_process``, a ``Process`` on that device, one of several under torchrun
  (``torchrun --nproc_per_node N -m v2c_drake train ...``, DistributedDataParallel): each
  process takes its share of every global batch, so N processes train as one would, and only
  the main one writes files and logs. Mixed precision on CUDA only. ``cpu_interface`` lets
  CPU-facing inference code run a module on a GPU.
- ``OptimizerConfig`` / ``make_optimizer``, and ``ScheduleConfig`` / ``Schedule``: the learning
  rate of every optimiser step, in one of two shapes, "cosine" (a linear warm-up, then a cosine
  to 0 at the last step, or per epoch) or "one_cycle" (torch's ``OneCycleLR`` with its
  parameters, Adam's beta1 or SGD's momentum cycled against the rate).
- Checkpoints: ``save_checkpoint`` writes ``CHECKPOINT_KEYS`` to ``<out>.ckpt`` atomically after
  every epoch; ``load_checkpoint`` refuses one written by a run with other settings (the epoch
  counts are not settings: a run may be extended, which stretches its schedule) and ``restore``
  puts back the weights, the optimiser and every random state, so a run killed after an epoch
  and resumed ends with the weights of one never interrupted, bit for bit in one CPU process
  (on CUDA the dropout masks, drawn from the GPU's generator, differ; several processes sum in
  another order). A checkpoint holds nothing of one process's: any number of processes
  resumes it.
- Weights files: ``save_weights`` / ``load_weights``, {"config", "state_dict", "recipe",
  "recipe_sha256"}, the one format of every network the project ships (files without the
  recipe keys, as written before recipes existed, load too).

Every ``torch.load`` here is ``weights_only=True``.
"""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import hashlib
import json
import math
import os
import pathlib
import random
import re
import types
import typing
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import torch
import yaml
from torch.distributed.nn.functional import all_reduce as all_reduce_with_grad  # before any group: start_process

from v2c_drake.devices import DEVICE_NAMES, is_device_name
from v2c_drake.errors import InputError
from v2c_drake.io import atomic_path

T = typing.TypeVar("T")

# ---------------------------------------------------------------------------------------------
# Recipes


def load_recipe(path: str | os.PathLike, schema: type[T]) -> T:
    """The recipe file at ``path`` as a ``schema`` dataclass. Fields the file leaves out keep
    the dataclass's defaults; InputError naming the file and the field for an unknown key, a
    wrong type or a value the dataclass refuses."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such recipe file")
    try:
        data = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not a YAML file ({' '.join(str(e).split())})") from None
    return _build(schema, {} if data is None else data, "", str(path))


def _build(tp, value, where: str, source: str):
    """``value`` (parsed YAML) checked against the type ``tp`` and built into it; ``where`` is
    the field's path in the file (``train.optimizer.lr``, ``stages[1].name``)."""
    def fail(expected: str):
        raise InputError(f"{source}: {where or 'the file'}: expected {expected}, got {value!r}")

    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):  # X | None, the only union recipes use
        if value is None:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _build(inner, value, where, source)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            fail(f"a mapping of {tp.__name__}'s fields")
        hints = typing.get_type_hints(tp)
        names = [f.name for f in dataclasses.fields(tp) if f.init]
        for key in value:
            if key not in names:
                raise InputError(f"{source}: {_join(where, key)}: unknown field; allowed: {', '.join(names)}")
        kwargs = {k: _build(hints[k], v, _join(where, k), source) for k, v in value.items()}
        try:
            return tp(**kwargs)
        except (ValueError, TypeError) as e:  # the dataclass's own checks (__post_init__)
            raise InputError(f"{source}: {where or 'the file'}: {' '.join(str(e).split())}") from None
    if origin in (tuple, list):
        if not isinstance(value, list):
            fail("a list")
        if origin is tuple and args[-1] is not Ellipsis:
            if len(value) != len(args):
                fail(f"a list of {len(args)}")
            items = [_build(a, v, f"{where}[{i}]", source) for i, (a, v) in enumerate(zip(args, value))]
        else:
            items = [_build(args[0], v, f"{where}[{i}]", source) for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if tp is bool:
        if not isinstance(value, bool):
            fail("true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail("an integer")
        return value
    if tp is float:
        if isinstance(value, str) and re.fullmatch(r"[-+]?\d+(\.\d*)?[eE][-+]?\d+", value):
            fail(f"a number (YAML reads {value} as text: write it with a decimal point, as 1.0e-3)")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail("a number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            fail("a string")
        return value
    raise TypeError(f"recipe field type {tp!r} is not supported")


def with_flags(recipe: T, **flags) -> T:
    """``recipe`` with each flag given (not None) in place of the field of its name: command-line
    flags over a recipe file."""
    return dataclasses.replace(recipe, **{k: v for k, v in flags.items() if v is not None})


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def recipe_dict(recipe) -> dict:
    """A recipe dataclass as plain data (dicts, lists, numbers, strings, None)."""
    return _plain(dataclasses.asdict(recipe))


def recipe_sha256(recipe: dict | None) -> str | None:
    """The sha256 (hex) of a ``recipe_dict``'s canonical JSON (sorted keys, no spaces)."""
    if recipe is None:
        return None
    return hashlib.sha256(json.dumps(recipe, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _plain(x):
    """Tuples -> lists, recursively, so data compares equal after a save/load round trip."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


# ---------------------------------------------------------------------------------------------
# Seeding, devices and processes


def seed_everything(seed: int) -> torch.Generator:
    """Seeds torch's CPU generator, numpy's and python's with ``seed``; returns a new
    torch.Generator seeded with it for the run's data order and augmentation (its state goes
    into every checkpoint with the others)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)


def resolve_device(name: str = "auto") -> torch.device:
    """"auto" (the first CUDA GPU if there is one, else the CPU), "cpu", "cuda" or "cuda:N" ->
    torch.device; InputError for another name or a GPU this machine does not have."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cpu":
        return torch.device("cpu")
    if not is_device_name(name):
        raise InputError(f"device {name!r}: allowed {DEVICE_NAMES}")
    count = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if count == 0:
        raise InputError(f"device {name!r}: no CUDA device here")
    if int(name.partition(":")[2] or 0) >= count:
        raise InputError(f"device {name!r}: this machine has {count} CUDA GPU(s)")
    return torch.device(name)


def is_main_process() -> bool:
    """False in the processes torchrun starts but the first (RANK > 0): they print nothing."""
    return int(os.environ.get("RANK", "0")) == 0


@dataclass(frozen=True)
class Process:
    """Where a training run's process works: its ``device`` and, under torchrun, its ``rank``
    among ``world_size`` processes (``start_process``).

    Every process draws the same data order and augmentation from the run's generator (they are
    seeded alike), so all hold the same global batches; each computes its ``share`` of every
    global batch, and its loss is that share's part of the global batch's loss (sums over its
    items divided by the global batch's counts), so the processes' losses add up to the global
    batch's and ``step``'s gradient is the one a single process would take. The main process
    (rank 0) writes checkpoints and weights and logs. On CUDA the forward pass runs under
    automatic mixed precision (float16, ``autocast``) with a ``grad_scaler``; on the CPU
    neither, so a CPU run computes what it always has, bit for bit.
    """

    device: torch.device = torch.device("cpu")
    rank: int = 0
    world_size: int = 1

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def amp(self) -> bool:
        """Whether mixed precision is on: on CUDA only."""
        return self.device.type == "cuda"

    def share(self, batch: torch.Tensor) -> torch.Tensor:
        """This process's items of a global batch (a tensor of indices, or of anything): every
        ``world_size``-th one from its ``rank`` on, as torch's DistributedSampler splits a data
        set; the whole batch in a single process."""
        return batch[self.rank::self.world_size]

    def prepare(self, module: torch.nn.Module) -> torch.nn.Module:
        """``module`` on this process's device; with several processes, its batch norms take
        their statistics over the global batch (torch's SyncBatchNorm on CUDA,
        ``AllReducedBatchNorm`` on the CPU), as a single process's do. Call it before making
        the module's optimiser (it may replace batch-norm layers)."""
        if self.world_size > 1:
            module = (torch.nn.SyncBatchNorm.convert_sync_batchnorm(module) if self.device.type == "cuda"
                      else AllReducedBatchNorm.convert(module))
        return module.to(self.device)

    def parallel(self, module: torch.nn.Module, find_unused_parameters: bool = False) -> torch.nn.Module:
        """``module`` wrapped in DistributedDataParallel (its gradients averaged over the
        processes in the backward pass) when there are several; else ``module`` itself.
        ``find_unused_parameters``: some steps leave part of it unused (DDP then reduces zeros
        for that part)."""
        if self.world_size == 1:
            return module
        device_ids = [self.device.index] if self.device.type == "cuda" else None
        return torch.nn.parallel.DistributedDataParallel(module, device_ids=device_ids,
                                                         find_unused_parameters=find_unused_parameters)

    def autocast(self):
        """The forward pass's context: float16 autocast on CUDA, nothing on the CPU."""
        return torch.autocast(self.device.type, dtype=torch.float16, enabled=self.amp)

    def grad_scaler(self) -> torch.amp.GradScaler:
        """A loss scaler for float16 gradients on CUDA; on the CPU a disabled one (every call a
        no-op, ``optimizer.step`` plain)."""
        return torch.amp.GradScaler(self.device.type, enabled=self.amp)

    def step(self, loss: torch.Tensor, optimizer: torch.optim.Optimizer, scaler: torch.amp.GradScaler,
             clip: float | None = None) -> None:
        """One optimiser step on ``loss``, this process's part of the global batch's loss: its
        gradient times ``world_size`` (DDP averages the processes' gradients, so the step takes
        the global batch's gradient), scaled by ``scaler``; with ``clip``, the gradient's norm
        clipped to it first."""
        optimizer.zero_grad()
        scaler.scale(loss * self.world_size).backward()
        if clip is not None:
            scaler.unscale_(optimizer)
            torch.nn.utils.clip_grad_norm_([p for g in optimizer.param_groups for p in g["params"]], clip)
        scaler.step(optimizer)
        scaler.update()

    def total(self, values: torch.Tensor) -> torch.Tensor:
        """``values`` summed over the processes (``values`` itself in a single process)."""
        if self.world_size > 1:
            values = values.clone()
            torch.distributed.all_reduce(values)
        return values

    def barrier(self) -> None:
        """Waits for every process to get here (nothing to wait for in a single process)."""
        if self.world_size > 1:
            torch.distributed.barrier()

    @contextlib.contextmanager
    def main_first(self):
        """The block runs in the main process first and then in the others, for work whose
        result the main process leaves on disk for them (a feature cache, weights)."""
        if not self.main:
            self.barrier()
        yield
        if self.main:
            self.barrier()


def start_process(device: str = "cpu") -> Process:
    """This process's ``Process`` on ``device`` (a ``resolve_device`` name). Under torchrun
    (WORLD_SIZE > 1) it joins the run's process group, once per process (gloo on the CPU, nccl
    on CUDA, where each process takes GPU LOCAL_RANK); otherwise a single process.

    The group is destroyed at exit, while Python is still whole: its last reference goes, which
    joins gloo's worker threads after they have freed the collectives still in their hands (some
    hold Python objects; a worker that frees one once Python has begun to shut down aborts the
    process). For that ``torch.distributed.nn`` (``all_reduce_with_grad``) is imported with this
    module, before the group exists: its functions take ``group.WORLD`` as a default argument,
    which, bound after ``init_process_group`` (as DistributedDataParallel's first import of it
    would), holds the group for as long as the process lives."""
    resolved = resolve_device(device)
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size == 1:
        return Process(resolved)
    rank, local_rank = int(os.environ["RANK"]), int(os.environ["LOCAL_RANK"])
    if resolved.type == "cuda":
        if resolved.index not in (None, local_rank):
            raise InputError(f"device {device!r}: under torchrun each process takes GPU LOCAL_RANK; "
                             "give cuda or auto")
        resolved = resolve_device(f"cuda:{local_rank}")
        torch.cuda.set_device(resolved)
    if not torch.distributed.is_initialized():
        torch.distributed.init_process_group("nccl" if resolved.type == "cuda" else "gloo")
        atexit.register(torch.distributed.destroy_process_group)
    return Process(resolved, rank, world_size)


class AllReducedBatchNorm(torch.nn.modules.batchnorm._BatchNorm):
    """Batch norm whose training-mode statistics are the global batch's, for CPU processes
    (gloo; torch's SyncBatchNorm runs on GPUs only): the processes' per-channel sums, and then
    their sums of squared deviations from the global mean, are all-reduced differentiably
    (``torch.distributed.nn``), so the backward pass takes the statistics' gradients over all
    processes too. A process's share may be empty. In eval mode it is plain batch norm. Its
    parameters and buffers are batch norm's, so its state dict loads into one."""

    def _check_input_dim(self, input: torch.Tensor) -> None:
        if input.dim() < 2:
            raise ValueError(f"expected at least 2D input (got {input.dim()}D input)")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training:
            return super().forward(x)
        dims = [0, *range(2, x.dim())]
        shape = (1, -1) + (1,) * (x.dim() - 2)
        sums = all_reduce_with_grad(torch.cat([x.sum(dims), x.new_full((1,), x.numel() // x.shape[1])]))
        count = sums[-1].detach()
        mean = sums[:-1] / count
        centred = x - mean.view(shape)
        var = all_reduce_with_grad((centred * centred).sum(dims)) / count
        y = centred * torch.rsqrt(var + self.eps).view(shape)
        if self.affine:
            y = y * self.weight.view(shape) + self.bias.view(shape)
        if self.track_running_stats:
            self.num_batches_tracked.add_(1)
            momentum = 1.0 / float(self.num_batches_tracked) if self.momentum is None else self.momentum
            with torch.no_grad():
                self.running_mean.lerp_(mean, momentum)
                self.running_var.lerp_(var * count / (count - 1), momentum)
        return y

    @classmethod
    def convert(cls, module: torch.nn.Module) -> torch.nn.Module:
        """``module`` with each batch-norm layer in it (or itself, if it is one) replaced by one
        of these, holding the same parameters and buffers."""
        if isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
            synced = cls(module.num_features, module.eps, module.momentum, module.affine,
                         module.track_running_stats)
            synced.load_state_dict(module.state_dict())
            return synced.train(module.training)
        for name, child in module.named_children():
            setattr(module, name, cls.convert(child))
        return module


def map_tensors(x, f: Callable[[torch.Tensor], torch.Tensor]):
    """``f`` of each tensor of ``x``: a tensor, or tensors nested in dicts, lists and tuples (a
    collated batch, a network's outputs); anything else as it is."""
    if isinstance(x, torch.Tensor):
        return f(x)
    if isinstance(x, dict):
        return {k: map_tensors(v, f) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(map_tensors(v, f) for v in x)
    return x


@contextlib.contextmanager
def cpu_interface(*modules: torch.nn.Module):
    """For the block, each of ``modules``, wherever its parameters are, takes CPU tensors and
    returns CPU tensors: its tensor arguments are moved to its device before its forward and
    its output (a tensor, or a dict, list or tuple of them) back after, so code that feeds it
    CPU tensors (``GNet.segment``, ``GNet.detect``) runs it on a GPU."""
    hooks = []
    for module in modules:
        device = next(module.parameters()).device
        hooks.append(module.register_forward_pre_hook(
            lambda _, args, d=device: map_tensors(tuple(args), lambda t: t.to(d))))
        hooks.append(module.register_forward_hook(lambda _, args, out: map_tensors(out, lambda t: t.to("cpu"))))
    try:
        yield
    finally:
        for hook in hooks:
            hook.remove()


def rng_state(generator: torch.Generator) -> dict:
    """Every random state a training run draws from: torch's CPU generator, numpy's, python's
    and the run's ``generator``, as tensors and numbers (loadable with ``weights_only``)."""
    _, keys, pos, has_gauss, gauss = np.random.get_state()
    version, state, gauss_next = random.getstate()
    return {"torch": torch.get_rng_state(), "generator": generator.get_state(),
            "numpy": {"keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                      "has_gauss": int(has_gauss), "gauss": float(gauss)},
            "python": {"version": version, "state": torch.tensor(state, dtype=torch.int64),
                       "gauss": gauss_next}}


def set_rng_state(state: dict, generator: torch.Generator) -> None:
    """Puts back what ``rng_state`` took."""
    torch.set_rng_state(state["torch"])
    generator.set_state(state["generator"])
    n = state["numpy"]
    np.random.set_state(("MT19937", n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["gauss"]))
    p = state["python"]
    random.setstate((p["version"], tuple(p["state"].tolist()), p["gauss"]))


# ---------------------------------------------------------------------------------------------
# Optimiser and learning-rate schedule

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


# ---------------------------------------------------------------------------------------------
# Checkpoints

CHECKPOINT_KEYS = ("model", "optimizer", "scaler", "stage", "epoch", "history", "settings", "rng", "recipe",
                   "recipe_sha256")


def checkpoint_path(out: str | os.PathLike) -> pathlib.Path:
    """Where the run writing ``out`` keeps its checkpoint: ``<out>.ckpt``."""
    out = pathlib.Path(out)
    return out.with_name(out.name + ".ckpt")


def save_checkpoint(path: str | os.PathLike, *, model: torch.nn.Module, optimizer: torch.optim.Optimizer,
                    stage: str, epoch: int, history: list, settings: dict, recipe: dict,
                    generator: torch.Generator, scaler: torch.amp.GradScaler | None = None) -> None:
    """Writes the run's state to ``path`` atomically: ``model`` and ``optimizer`` state dicts,
    the loss ``scaler``'s (empty on the CPU, where it is disabled, or when there is none), the
    ``stage`` of training it is in and the ``epoch``s done in it, the ``history`` of per-epoch
    records, the ``settings`` a resumed run must share, every random state (``rng``) and the
    recipe with its sha256. Nothing in it belongs to one process of a torchrun run, so any
    number of processes, or one, resumes it."""
    with atomic_path(path) as tmp:
        torch.save({"model": model.state_dict(), "optimizer": optimizer.state_dict(),
                    "scaler": {} if scaler is None else scaler.state_dict(), "stage": stage,
                    "epoch": epoch, "history": history, "settings": _plain(settings),
                    "rng": rng_state(generator), "recipe": recipe, "recipe_sha256": recipe_sha256(recipe)}, tmp)


def load_checkpoint(path: str | os.PathLike, settings: dict | None) -> dict | None:
    """The checkpoint at ``path`` (None when there is none). InputError, saying to delete it,
    when it is unreadable or was written by a run whose ``settings`` differ (naming the first
    setting that does; None: only read and check the file, as a run of several stages does for
    the later stages' checkpoints before the first starts)."""
    path = pathlib.Path(path)
    if not path.is_file():
        return None
    try:
        ckpt = load_tensors(path)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means a bad file
        raise InputError(f"{path}: unreadable training checkpoint ({_reason(e)}); delete it to start over") from None
    missing = [k for k in CHECKPOINT_KEYS if not isinstance(ckpt, dict) or k not in ckpt]
    if missing:
        raise InputError(f"{path}: not a training checkpoint of this version (no {', '.join(missing)}); "
                         "delete it to start over")
    if settings is None:
        return ckpt
    difference = _first_difference(ckpt["settings"], _plain(settings))
    if difference:
        raise InputError(f"{path}: a checkpoint of a run with other settings ({difference}); delete it to start over")
    return ckpt


def restore(ckpt: dict, model: torch.nn.Module, optimizer: torch.optim.Optimizer,
            generator: torch.Generator, scaler: torch.amp.GradScaler | None = None) -> None:
    """Puts ``load_checkpoint``'s weights, optimiser state and random states back, and the loss
    scaler's where both the checkpoint's and ``scaler`` are in use (a run moved between the CPU
    and CUDA starts its scaler afresh)."""
    model.load_state_dict(ckpt["model"])
    optimizer.load_state_dict(ckpt["optimizer"])
    if scaler is not None and scaler.is_enabled() and ckpt["scaler"]:
        scaler.load_state_dict(ckpt["scaler"])
    set_rng_state(ckpt["rng"], generator)


@dataclass
class Run:
    """A training run's state as ``start_run`` makes it: the network (on its process's device),
    its optimiser and loss scaler, the run's generator, the epochs done and their history."""

    model: torch.nn.Module
    optimizer: torch.optim.Optimizer
    scaler: torch.amp.GradScaler
    generator: torch.Generator
    epoch: int
    history: list


def start_run(ckpt_path: pathlib.Path, settings: dict, seed: int, build: Callable[[], torch.nn.Module],
              optimizer: OptimizerConfig, proc: Process) -> Run:
    """A one-stage run, fresh or resumed: every random state seeded with ``seed`` before
    ``build()`` makes the network (``proc.prepare`` puts it on the device), its optimiser and
    loss scaler; then, when ``ckpt_path`` holds a checkpoint of these ``settings``
    (``load_checkpoint``), its weights, optimiser, random states and epochs put back."""
    ckpt = load_checkpoint(ckpt_path, settings)
    generator = seed_everything(seed)
    model = proc.prepare(build())
    run = Run(model, make_optimizer(model.parameters(), optimizer), proc.grad_scaler(), generator, 0, [])
    if ckpt is not None:
        restore(ckpt, run.model, run.optimizer, generator, run.scaler)
        run.epoch, run.history = ckpt["epoch"], ckpt["history"]
    return run


def _first_difference(saved, current, where: str = "") -> str | None:
    """``where: saved in the checkpoint, current now`` for the first leaf that differs, or None."""
    if isinstance(saved, dict) and isinstance(current, dict):
        for key in list(saved) + [k for k in current if k not in saved]:
            found = _first_difference(saved.get(key), current.get(key), _join(where, str(key)))
            if found:
                return found
        return None
    if saved != current:
        return f"{where or 'settings'}: {saved!r} in the checkpoint, {current!r} now"
    return None


def _reason(e: Exception) -> str:
    return " ".join(f"{type(e).__name__}: {e}".split())[:200]


# ---------------------------------------------------------------------------------------------
# Weights files


def save_weights(path: str | os.PathLike, model: torch.nn.Module, recipe: dict | None = None) -> None:
    """Writes ``model`` to ``path`` atomically as {"config": its ``config`` dataclass as a dict,
    "state_dict" (CPU tensors), "recipe": the recipe it was trained by (None when it was not),
    "recipe_sha256"}."""
    with atomic_path(path) as tmp:
        torch.save({"config": _plain(dataclasses.asdict(model.config)),
                    "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
                    "recipe": recipe, "recipe_sha256": recipe_sha256(recipe)}, tmp)


def load_tensors(path: str | os.PathLike):
    """``torch.load(path, weights_only=True)`` onto the CPU: tensors and plain containers only,
    never code. Torch's warning about a file's pickle protocol (such a file is refused, or read,
    all the same) is not printed before the caller's own one line."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Detected pickle protocol")
        return torch.load(path, map_location="cpu", weights_only=True)


def load_weights(path: str | os.PathLike, build: Callable[[dict], torch.nn.Module], what: str,
                 hint: str) -> torch.nn.Module:
    """The network in the ``save_weights`` file at ``path``: ``build(config)``, its weights loaded
    strictly, in eval mode on the CPU. InputError, one line naming the file, the kind of network
    (``what``) and how to make one (``hint``), when the file is missing or does not hold one."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no {what} weights there; {hint}")
    try:
        ckpt = load_tensors(path)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means a bad file
        raise InputError(f"{path}: not a readable {what} weights file (not a torch file of "
                         f"tensors: {type(e).__name__}); {hint}") from None
    if not (isinstance(ckpt, dict) and isinstance(ckpt.get("config"), dict)
            and isinstance(ckpt.get("state_dict"), dict)):
        raise InputError(f"{path}: not a {what} weights file (expected a dict with 'config' and "
                         f"'state_dict'); {hint}")
    try:
        model = build(ckpt["config"])
    except Exception as e:  # noqa: BLE001 - a missing, unknown or refused field: a bad file
        raise InputError(f"{path}: its config is not a {what}'s ({_reason(e)}); {hint}") from None
    try:
        model.load_state_dict(ckpt["state_dict"], strict=True)
    except RuntimeError as e:
        first = str(e).splitlines()[0] if str(e) else "mismatch"
        raise InputError(f"{path}: its weights do not fit its config ({first}); {hint}") from None
    return model.eval()
