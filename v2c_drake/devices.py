"""The names of the devices a network can run on: "auto" (the first CUDA GPU if there is one,
else the CPU), "cpu", "cuda" and "cuda:N". Checking a name needs no torch
(``kit.devices.resolve_device`` turns one into a torch.device, and finds whether the GPU is there).
"""

from __future__ import annotations

import re

DEVICE_NAMES = "auto, cpu, cuda, cuda:N"


def is_device_name(text: str) -> bool:
    """Whether ``text`` is one of the names (``DEVICE_NAMES``)."""
    return text in ("auto", "cpu", "cuda") or re.fullmatch(r"cuda:\d+", text) is not None
