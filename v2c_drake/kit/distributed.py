"""Training processes: ``start_process`` gives this process's ``Process``, one of several under
torchrun (``torchrun --nproc_per_node N -m v2c_drake train ...``, DistributedDataParallel): each
takes its share of every global batch, so N processes train as one would, and only the main one
writes files and logs; mixed precision on CUDA only. ``AllReducedBatchNorm`` takes a CPU
process group's batch statistics over the global batch.
"""

from __future__ import annotations

import atexit
import contextlib
import os
from dataclasses import dataclass

import torch
from torch.distributed.nn.functional import all_reduce as all_reduce_with_grad  # before any group: start_process

from v2c_drake.errors import InputError
from v2c_drake.kit.devices import resolve_device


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

