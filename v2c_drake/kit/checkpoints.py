"""Checkpoints: ``save_checkpoint`` writes ``CHECKPOINT_KEYS`` to ``<out>.ckpt`` atomically after
every epoch; ``load_checkpoint`` refuses one written by a run with other settings (the epoch
counts are not settings: a run may be extended, which stretches its schedule) and ``restore``
puts back the weights, the optimiser and every random state (``rng_state``), so a run killed
after an epoch and resumed ends with the weights of one never interrupted, bit for bit in one
CPU process (on CUDA the dropout masks, drawn from the GPU's generator, differ; several
processes sum in another order). A checkpoint holds nothing of one process's: any number of
processes resumes it. ``kit.fit`` writes them and resumes from them.
"""

from __future__ import annotations

import os
import pathlib
import random

import numpy as np
import torch

from v2c_drake.errors import InputError
from v2c_drake.io import atomic_path
from v2c_drake.kit.recipes import field_path, plain, recipe_sha256
from v2c_drake.kit.weights import describe_error, load_tensors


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
                    "epoch": epoch, "history": history, "settings": plain(settings),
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
        raise InputError(f"{path}: unreadable training checkpoint ({describe_error(e)}); delete it to start over") from None
    missing = [k for k in CHECKPOINT_KEYS if not isinstance(ckpt, dict) or k not in ckpt]
    if missing:
        raise InputError(f"{path}: not a training checkpoint of this version (no {', '.join(missing)}); "
                         "delete it to start over")
    if settings is None:
        return ckpt
    difference = _first_difference(ckpt["settings"], plain(settings))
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


def _first_difference(saved, current, where: str = "") -> str | None:
    """``where: saved in the checkpoint, current now`` for the first leaf that differs, or None."""
    if isinstance(saved, dict) and isinstance(current, dict):
        for key in list(saved) + [k for k in current if k not in saved]:
            found = _first_difference(saved.get(key), current.get(key), field_path(where, str(key)))
            if found:
                return found
        return None
    if saved != current:
        return f"{where or 'settings'}: {saved!r} in the checkpoint, {current!r} now"
    return None

