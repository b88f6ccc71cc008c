"""Where a network runs: ``resolve_device`` ("auto", "cpu", "cuda", "cuda:N"), ``cpu_interface``
(CPU-facing inference code running a module on a GPU, with ``map_tensors``), and
``seed_everything`` (torch, numpy and python ``random``, and a run's own generator)."""

from __future__ import annotations

import contextlib
import random
from collections.abc import Callable

import numpy as np
import torch

from v2c_drake.devices import DEVICE_NAMES, is_device_name
from v2c_drake.errors import InputError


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

