"""GNet on held-out images of a `v2c data gnet` set: segmentation, rectangles, classes.

Metrics (``evaluate``):

- ``foreground_iou``: intersection over union of GNet's object mask and the true one (any
  object vs background), pixels pooled over all images, at full size (360x480).
- ``rectangle_accuracy``: the fraction of ground-truth objects that are *found*: some predicted
  rectangle matches the object's ground-truth rectangle by ``grasp.rectangle_matches`` (the
  Cornell/Jacquard test: IoU > 0.25, closing angles within 30 degrees). Ground truth is every
  object with at least the grasp generator's noise threshold of visible pixels (200 at 360x480).
  Each prediction is matched to at most one object (greedily, best IoU first). As in Jacquard,
  where a symmetric object has several ground-truth rectangles, equivalent closing directions
  count: when the true rectangle is within 15% of square, its copy turned by 90 degrees also
  counts (a block is grasped across either pair of faces), and when the object is moreover round
  in view (its visible pixels fill under 88% of the rectangle, as a disk fills 79%) every
  closing direction counts (plates, cups, apples, oranges and pears seen from above).
  ``rectangle_accuracy_strict`` is the same without this symmetry rule.
- ``class_accuracy``: over the found objects, the fraction whose matching rectangle carries the
  object's category (the classifier's label).
- ``per_category``: for each category, ``objects``, ``found``, ``rectangle_accuracy``,
  ``class_accuracy`` and ``read_as`` (the wrong labels its found objects were given: label ->
  count, most frequent first).
- ``images``, ``objects``, ``predictions`` and ``false_positives`` (predictions matching no
  object) as counts.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from collections import Counter

from v2c_drake.data.gnet_dataset import Example, dataset_indices
from v2c_drake.gnet.grasp import Grasp, rectangle_iou, rectangle_matches, visible_objects
from v2c_drake.gnet.model import GNet
from v2c_drake.kit.devices import cpu_interface
from v2c_drake.labels import CATEGORY_NAMES
from v2c_drake.progress import progress_bar

SQUARE_ASPECT = 0.85  # short / long side at or above this: the 90-degree turn is equivalent
ROUND_FILL = 0.88  # visible pixels / rectangle area below this (and square): any angle


def truth_matches(pred: Grasp, truth: Grasp, pixels: int, symmetric: bool = True) -> bool:
    """Whether ``pred`` matches the ground-truth rectangle ``truth`` of an object with ``pixels``
    visible pixels (see the module docstring for the symmetry rule)."""
    if rectangle_matches(pred, truth):
        return True
    if not symmetric or min(truth.width, truth.height) < SQUARE_ASPECT * max(truth.width, truth.height):
        return False
    if pixels < ROUND_FILL * truth.width * truth.height:  # round: any closing direction
        # Grasp.closing_angle is theta when width <= height, theta + pi/2 otherwise
        turned = dataclasses.replace(truth, theta=pred.closing_angle if truth.width <= truth.height
                                     else pred.closing_angle - math.pi / 2)
    else:
        turned = dataclasses.replace(truth, theta=truth.theta + math.pi / 2)
    return rectangle_matches(pred, turned)


def _match(preds: list[Grasp], objects: list[dict], symmetric: bool) -> dict[int, Grasp]:
    """Greedy one-to-one matching, best IoU first: object position -> its predicted rectangle."""
    pairs = []
    for j, o in enumerate(objects):
        truth = Grasp.from_dict(o["grasp"])
        for i, p in enumerate(preds):
            if truth_matches(p, truth, o["pixels"], symmetric):
                pairs.append((rectangle_iou(p, truth), j, i))
    matched, used = {}, set()
    for _, j, i in sorted(pairs, reverse=True):
        if j not in matched and i not in used:
            matched[j] = preds[i]
            used.add(i)
    return matched


def evaluate(model: GNet, data: str | pathlib.Path, split: str = "test", progress: bool = True) -> dict:
    """GNet's metrics on the images of ``split`` ("test", "val" or "all") of the set at ``data``, the
    networks run on the device of ``model``'s weights."""
    indices = dataset_indices(data, split)
    inter = union = 0
    counts = {name: {"objects": 0, "found": 0, "found_strict": 0, "correct": 0, "read_as": Counter()}
              for name in CATEGORY_NAMES}  # read_as: the wrong labels given to the category's objects
    predictions = false_positives = 0
    for index in progress_bar(indices, desc="eval gnet", unit="img", disable=not progress):
        ex = Example(pathlib.Path(data), index)
        with cpu_interface(model.segnet, model.classifier):
            det = model.detect(ex.rgb, ex.depth if model.config.input == "rgbd" else None)
        truth_mask = ex.classes > 0
        inter += int((det.object_mask & truth_mask).sum())
        union += int((det.object_mask | truth_mask).sum())
        objects = visible_objects(ex)
        matched = _match(det.grasps, objects, symmetric=True)
        strict = _match(det.grasps, objects, symmetric=False)
        predictions += len(det.grasps)
        false_positives += len(det.grasps) - len(matched)
        for j, o in enumerate(objects):
            c = counts[o["category"]]
            c["objects"] += 1
            c["found_strict"] += j in strict
            if j in matched:
                c["found"] += 1
                if matched[j].label == o["category"]:
                    c["correct"] += 1
                else:
                    c["read_as"][matched[j].label] += 1
    total = {k: sum(c[k] for c in counts.values()) for k in ("objects", "found", "found_strict", "correct")}
    ratio = lambda a, b: a / b if b else None  # None (JSON null) when there is nothing to count
    return {
        "foreground_iou": ratio(inter, union),
        "class_accuracy": ratio(total["correct"], total["found"]),
        "rectangle_accuracy": ratio(total["found"], total["objects"]),
        "rectangle_accuracy_strict": ratio(total["found_strict"], total["objects"]),
        "images": len(indices),
        "objects": total["objects"],
        "predictions": predictions,
        "false_positives": false_positives,
        "per_category": {
            name: {"objects": c["objects"], "found": c["found"],
                   "rectangle_accuracy": ratio(c["found"], c["objects"]),
                   "class_accuracy": ratio(c["correct"], c["found"]),
                   "read_as": dict(c["read_as"].most_common())}
            for name, c in counts.items()
        },
    }


def format_table(result: dict) -> str:
    """The metrics as a text table: totals, then one row per category ("-" where undefined)."""
    f = lambda v, width=0: f"{v:>{width}.4f}" if v is not None else f"{'-':>{width}}"
    lines = [
        f"images {result['images']}, objects {result['objects']}, predictions {result['predictions']}, "
        f"false positives {result['false_positives']}",
        f"foreground IoU      {f(result['foreground_iou'])}",
        f"class accuracy      {f(result['class_accuracy'])}",
        f"rectangle accuracy  {f(result['rectangle_accuracy'])} "
        f"(strict, no symmetry: {f(result['rectangle_accuracy_strict'])})",
        f"{'category':<14} {'objects':>7} {'found':>6} {'rect acc':>9} {'class acc':>10}  read as",
    ]
    for name, c in result["per_category"].items():
        misread = ", ".join(f"{label} {n}" for label, n in c["read_as"].items())
        lines.append(f"{name:<14} {c['objects']:>7} {c['found']:>6} {f(c['rectangle_accuracy'], 9)} "
                     f"{f(c['class_accuracy'], 10)}  {misread}".rstrip())
    return "\n".join(lines)
