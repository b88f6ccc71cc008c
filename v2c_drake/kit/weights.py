"""Weights files: ``save_weights`` / ``load_weights``, {"config", "state_dict", "recipe",
"recipe_sha256"}, the one format of every network the project ships (files without the recipe
keys load too). Every file is read by ``load_tensors``: ``torch.load(weights_only=True)``,
tensors and plain containers only, never code."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import warnings
from collections.abc import Callable

import torch

from v2c_drake.errors import InputError
from v2c_drake.io import atomic_path
from v2c_drake.kit.recipes import plain, recipe_sha256


def save_weights(path: str | os.PathLike, model: torch.nn.Module, recipe: dict | None = None) -> None:
    """Writes ``model`` to ``path`` atomically as {"config": its ``config`` dataclass as a dict,
    "state_dict" (CPU tensors), "recipe": the recipe it was trained by (None when it was not),
    "recipe_sha256"}."""
    with atomic_path(path) as tmp:
        torch.save({"config": plain(dataclasses.asdict(model.config)),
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
        raise InputError(f"{path}: its config is not a {what}'s ({describe_error(e)}); {hint}") from None
    try:
        model.load_state_dict(ckpt["state_dict"], strict=True)
    except RuntimeError as e:
        first = str(e).splitlines()[0] if str(e) else "mismatch"
        raise InputError(f"{path}: its weights do not fit its config ({first}); {hint}") from None
    return model.eval()


def describe_error(e: Exception) -> str:
    return " ".join(f"{type(e).__name__}: {e}".split())[:200]

