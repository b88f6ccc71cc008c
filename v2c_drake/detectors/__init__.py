"""The paper's competing grasp detectors and GR-ConvNet: networks, targets, decoding, training.

The four detectors, by the names the command line and scenarios use (``DETECTORS``):

- ``grconvnet``: GR-ConvNet (Kumra, Joshi and Sahin 2020), RGB-D, a grasp at every pixel
  (``detectors.grconvnet``);
- ``multimodal``: Multi-Modal Grasp (Kumra and Kanan 2017), RGB-D, one grasp regressed for a
  crop around one object (``detectors.multimodal``);
- ``hybrid``: Hybrid Grasp's visual detector (Guo et al. 2017), RGB, many grasps
  (``detectors.hybrid``);
- ``multiobject``: Multi-Object Grasp (Chu, Xu and Vela 2018), RG-D, many grasps
  (``detectors.multiobject``).

None of them names the objects it grasps, so they are used under the oracle-localisation
protocol (``detectors.localisation``). All are trained from scratch on the GNet data set
(``detectors.train``, `v2c train detector`): the papers start from ImageNet weights, which
cannot be had here. This module imports no torch; ``network_class`` and ``load_detector`` load
the networks' modules when called.
"""

from __future__ import annotations

import os
import pathlib

from v2c_drake.errors import InputError
from v2c_drake.paths import WEIGHTS_DIR, resolve

DETECTORS = ("grconvnet", "multimodal", "hybrid", "multiobject")
TITLES = {"grconvnet": "GR-ConvNet", "multimodal": "Multi-Modal Grasp", "hybrid": "Hybrid Grasp",
          "multiobject": "Multi-Object Grasp"}
INPUTS = {"grconvnet": "rgbd", "multimodal": "rgbd", "hybrid": "rgb", "multiobject": "rgbd"}  # what each sees


def check_name(name: str, field: str = "--detector") -> str:
    """``name`` if it is one of ``DETECTORS``, else an InputError naming ``field``."""
    if name not in DETECTORS:
        raise InputError(f"{field}: unknown detector {name!r}; allowed: {', '.join(DETECTORS)}")
    return name


def default_weights(name: str) -> pathlib.Path:
    """Where `v2c` looks for detector ``name``'s weights when none are given:
    ``models/weights/<name>.pt``, the shipped weights (made by ``configs/<name>.yaml``: `v2c train
    detector --detector <name> --data data/gnet --out models/weights/<name>.pt`)."""
    return WEIGHTS_DIR / f"{check_name(name)}.pt"


def weights_path(name: str, weights: str | os.PathLike | None = None) -> pathlib.Path:
    """``weights`` found as the project finds paths (``paths.resolve``), or ``default_weights``
    when None or empty."""
    return resolve(weights) if weights else default_weights(name)


def network_class(name: str) -> type:
    """The torch module class of detector ``name`` (imports torch)."""
    check_name(name)
    from v2c_drake.detectors.grconvnet import GRConvNet
    from v2c_drake.detectors.hybrid import HybridGrasp
    from v2c_drake.detectors.multimodal import MultiModalGrasp
    from v2c_drake.detectors.multiobject import MultiObjectGrasp

    return {"grconvnet": GRConvNet, "multimodal": MultiModalGrasp, "hybrid": HybridGrasp,
            "multiobject": MultiObjectGrasp}[name]


def load_detector(name: str, weights: str | os.PathLike | None = None):
    """Detector ``name`` from its weights file (``weights_path``), in eval mode on the CPU; an
    InputError (one line naming the file and how to train one) when the file is missing or holds
    no such network."""
    return network_class(name).load(weights_path(name, weights))
