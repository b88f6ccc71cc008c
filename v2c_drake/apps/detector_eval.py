"""`v2c eval detector`: any grasp detector's rectangles on held-out images of a `v2c data gnet` set.

The metric is the project's rectangle metric, exactly as `v2c eval gnet` computes it (its
matching, ``gnet_eval._match``: a ground-truth object is *found* when a predicted rectangle
matches its rectangle, IoU > 0.25 and closing angles within 30 degrees, one prediction per
object, greedily by IoU; ``rectangle_accuracy`` counts symmetric objects' equivalent closing
directions, ``rectangle_accuracy_strict`` does not). GNet finds and names the objects itself;
the four class-agnostic detectors are evaluated under the oracle-localisation protocol
(``detectors.localisation``): told each visible object's true instance mask, Multi-Modal Grasp
regresses one grasp for the crop around it, the others keep their best-scored rectangle whose
centre lies on it. So for them the metric scores the grasp geometry alone.

Report keys: ``detector``, ``localisation`` ("oracle instance masks", or null for GNet),
``split``, ``images``, ``objects``, ``predictions``, ``false_positives`` (predictions matching no
object), ``rectangle_accuracy``, ``rectangle_accuracy_strict``, ``per_category`` (for each
category: ``objects``, ``found``, ``rectangle_accuracy``, ``rectangle_accuracy_strict``) and
``ms_per_image``, the median over the images of the milliseconds the detector took for one
(network, decoding and localisation; for Multi-Modal Grasp one crop per visible object), after
an untimed warm-up on the first image.
"""

from __future__ import annotations

import pathlib
import time
from collections.abc import Callable

import numpy as np
import torch

from v2c_drake.apps.gnet_eval import _match as match_objects  # `v2c eval gnet`'s own matching
from v2c_drake.data.gnet_dataset import Example, dataset_indices
from v2c_drake.detectors import check_name, load_detector
from v2c_drake.detectors.localisation import localised_grasps
from v2c_drake.gnet.grasp import Grasp, visible_objects
from v2c_drake.kit.devices import cpu_interface
from v2c_drake.labels import CATEGORY_NAMES
from v2c_drake.progress import progress_bar

LOCALISATION = "oracle instance masks"


def example_objects(ex: Example) -> list[tuple[str, np.ndarray]]:
    """(category, true instance mask) of each visible object of a data-set image (those the
    metric counts, ``gnet.grasp.visible_objects``)."""
    return [(o["category"], ex.instances == o["instance"]) for o in visible_objects(ex)]


def detector_for(name: str, weights: str | pathlib.Path | None = None,
                 gnet_input: str = "rgbd", device: str | torch.device = "cpu") -> Callable[[Example], list[Grasp]]:
    """The grasps of detector ``name`` for a data-set image: GNet's own (weights: ``weights`` or
    the shipped ``gnet_input`` network), or a class-agnostic detector's under the localisation
    protocol (weights: ``weights`` or ``detectors.default_weights``); the network on ``device``.
    InputError for an unknown name or weights that cannot be loaded."""
    if name == "gnet":
        from v2c_drake.gnet.model import GNet
        from v2c_drake.paths import gnet_weights, resolve

        model = GNet.load(resolve(weights) if weights else gnet_weights(gnet_input)).to(device)
        uses_depth = model.config.input == "rgbd"

        def detect(ex: Example) -> list[Grasp]:
            with cpu_interface(model.segnet, model.classifier):
                return list(model.detect(ex.rgb, ex.depth if uses_depth else None).grasps)

        return detect
    model = load_detector(check_name(name), weights).to(device)
    return lambda ex: localised_grasps(model, ex.rgb, ex.depth, example_objects(ex))


def evaluate(name: str, detect: Callable[[Example], list[Grasp]], data: str | pathlib.Path,
             split: str = "test", progress: bool = True) -> dict:
    """The report (module docstring) of ``detect`` (``detector_for``) over the images of
    ``split`` ("test", "val" or "all") of the set at ``data``; ``name`` is the detector's."""
    indices = dataset_indices(data, split)
    counts = {c: {"objects": 0, "found": 0, "found_strict": 0} for c in CATEGORY_NAMES}
    predictions = false_positives = 0
    times = []
    detect(Example(pathlib.Path(data), indices[0]))  # warm-up: first-call costs are not the detector's speed
    for index in progress_bar(indices, desc=f"eval {name}", unit="img", disable=not progress):
        ex = Example(pathlib.Path(data), index)
        start = time.perf_counter()
        grasps = detect(ex)
        times.append(time.perf_counter() - start)
        objects = visible_objects(ex)
        matched = match_objects(grasps, objects, symmetric=True)
        strict = match_objects(grasps, objects, symmetric=False)
        predictions += len(grasps)
        false_positives += len(grasps) - len(matched)
        for j, o in enumerate(objects):
            c = counts[o["category"]]
            c["objects"] += 1
            c["found"] += j in matched
            c["found_strict"] += j in strict
    ratio = lambda a, b: a / b if b else None  # None (JSON null) when there is nothing to count
    total = {k: sum(c[k] for c in counts.values()) for k in ("objects", "found", "found_strict")}
    return {
        "detector": name,
        "localisation": None if name == "gnet" else LOCALISATION,
        "split": split,
        "images": len(indices),
        "objects": total["objects"],
        "predictions": predictions,
        "false_positives": false_positives,
        "rectangle_accuracy": ratio(total["found"], total["objects"]),
        "rectangle_accuracy_strict": ratio(total["found_strict"], total["objects"]),
        "per_category": {
            c: {"objects": n["objects"], "found": n["found"], "rectangle_accuracy": ratio(n["found"], n["objects"]),
                "rectangle_accuracy_strict": ratio(n["found_strict"], n["objects"])}
            for c, n in counts.items()
        },
        "ms_per_image": float(np.median(times) * 1000.0),
    }


def format_table(result: dict) -> str:
    """The report as a text table: totals, then one row per category with objects ("-" where
    undefined)."""
    f = lambda v, width=0: f"{v:>{width}.4f}" if v is not None else f"{'-':>{width}}"
    lines = [
        f"{result['detector']} ({result['localisation'] or 'finds and names the objects itself'}): "
        f"images {result['images']}, objects {result['objects']}, predictions {result['predictions']}, "
        f"false positives {result['false_positives']}, {result['ms_per_image']:.1f} ms per image (median)",
        f"rectangle accuracy  {f(result['rectangle_accuracy'])} "
        f"(strict, no symmetry: {f(result['rectangle_accuracy_strict'])})",
        f"{'category':<14} {'objects':>7} {'found':>6} {'rect acc':>9} {'strict':>9}",
    ]
    for name, c in result["per_category"].items():
        if c["objects"]:
            lines.append(f"{name:<14} {c['objects']:>7} {c['found']:>6} {f(c['rectangle_accuracy'], 9)} "
                         f"{f(c['rectangle_accuracy_strict'], 9)}")
    return "\n".join(lines)
