"""The GNet data set on disk: written by `v2c data gnet` (``synth.gnet_scenes.write_example``),
read by ``Example`` (the training batches are made by ``gnet.train.GNetDataset``).

Layout: one directory, five files per image ``NNNNNN`` (the image index, 6 digits):

- ``NNNNNN_rgb.png``: 480x360 (W x H) colour image, 8-bit RGB.
- ``NNNNNN_depth.png``: depth along the camera's optical axis, 16-bit unsigned, millimetres,
  0 = no reading (a hole).
- ``NNNNNN_class.png``: 8-bit class index per pixel, 0 = background (table), category
  ``labels.CATEGORY_NAMES[c - 1]`` for c in 1..17.
- ``NNNNNN_instance.png``: 16-bit instance id per pixel, 0 = background, k = ``objects[k-1]``.
- ``NNNNNN.json``, written last (its presence marks the image complete)::

    {"index": 12, "seed": 0, "split": "train" | "val" | "test",
     "width": 480, "height": 360,
     "shifts": ["camera", ...] (only in a held-out shifted set: ``v2c_drake.shifts``; training
               refuses it),
     "camera": {"X_WC": 4x4 row-major (camera pose in the world; camera +z forward, +x right,
                        +y down), "fx", "fy", "cx", "cy" (pixels)},
     "objects": [{"category": "red_block", "class_index": 5, "instance": 1,
                  "xyz": [x, y, z] (m, model frame = footprint centre, world), "yaw": rad,
                  "scale": size factor, "resting_on": instance below it or 0 (the table),
                  "pixels": visible pixel count,
                  "box": [x, y, w, h] axis-aligned box of the visible pixels (centre and size,
                         pixels; ``colour_mask.mask_box``) or null when hidden,
                  "grasp": ground-truth Grasp dict (``grasps_from_instance_image``: min-area
                           rectangle of the largest visible cluster) or null when hidden}, ...]}

The split is a seeded rule per image (``image_split``, ``data.splits``): about 60/10/30
train/val/test. Every file is written atomically; a re-run skips images whose JSON exists.
"""

from __future__ import annotations

import json
import pathlib

import cv2
import numpy as np

from v2c_drake.data.splits import GNET_STREAM, SPLIT_NAMES, split_of
from v2c_drake.errors import InputError

SPLITS = (*SPLIT_NAMES, "all")


def image_split(seed: int, index: int) -> str:
    """Image ``index``'s split ("train", "val" or "test": ``data.splits``) in the set made with
    ``seed``."""
    return split_of(seed, index, GNET_STREAM)


def stem(root: pathlib.Path, index: int) -> pathlib.Path:
    return pathlib.Path(root) / f"{index:06d}"


def is_complete(root: pathlib.Path, index: int) -> bool:
    """True when image ``index`` was written completely (its JSON, written last, exists)."""
    return stem(root, index).with_suffix(".json").is_file()


class Example:
    """One image read back: rgb HxWx3 uint8, depth HxW float32 metres (0 = hole), classes HxW
    uint8, instances HxW uint16, record (the JSON dict)."""

    def __init__(self, root: pathlib.Path, index: int):
        s = stem(root, index)
        self.record = read_record(s.with_suffix(".json"))
        self.rgb = cv2.cvtColor(_read(s.with_name(s.name + "_rgb.png"), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        self.depth = _read(s.with_name(s.name + "_depth.png"), cv2.IMREAD_UNCHANGED).astype(np.float32) / 1000.0
        self.classes = _read(s.with_name(s.name + "_class.png"), cv2.IMREAD_UNCHANGED)
        self.instances = _read(s.with_name(s.name + "_instance.png"), cv2.IMREAD_UNCHANGED)

    def objects_with(self, min_pixels: int) -> list[dict]:
        """The objects with a ground-truth grasp and at least ``min_pixels`` visible pixels
        (``gnet.grasp.visible_objects``: the grasp generator's noise threshold)."""
        return [o for o in self.record["objects"] if o["grasp"] is not None and o["pixels"] >= min_pixels]

# The keys every image record has, and every object of it (see the module docstring).
RECORD_KEYS = ("index", "seed", "split", "width", "height", "camera", "objects")
OBJECT_KEYS = ("category", "class_index", "instance", "pixels", "box", "grasp")
GRASP_KEYS = ("x", "y", "theta", "width", "height")


def read_record(path: pathlib.Path) -> dict:
    """An image's JSON record, checked for the keys readers rely on; a truncated or incomplete
    file is an InputError naming it (the image can be rendered again: delete the JSON)."""
    fix = "delete it and re-run `v2c data gnet` to render the image again"
    try:
        record = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(f"{path}: not a readable image record ({type(error).__name__}); {fix}") from None
    if not isinstance(record, dict):
        raise InputError(f"{path}: an image record is a JSON object; {fix}")
    missing = [k for k in RECORD_KEYS if k not in record]
    if missing:
        raise InputError(f"{path}: the image record has no {missing[0]!r}; {fix}")
    if record["split"] not in SPLIT_NAMES or not isinstance(record["objects"], list):
        raise InputError(f"{path}: split must be one of {', '.join(SPLIT_NAMES)} and objects a list; {fix}")
    for i, obj in enumerate(record["objects"]):
        missing = [k for k in OBJECT_KEYS if not isinstance(obj, dict) or k not in obj]
        if missing:
            raise InputError(f"{path}: objects[{i}] has no {missing[0]!r}; {fix}")
        grasp = obj["grasp"]
        if grasp is not None and not (isinstance(grasp, dict) and all(k in grasp for k in GRASP_KEYS)):
            raise InputError(f"{path}: objects[{i}].grasp needs {', '.join(GRASP_KEYS)}; {fix}")
    return record


def _read(path: pathlib.Path, flags: int) -> np.ndarray:
    image = cv2.imread(str(path), flags)
    if image is None:
        raise InputError(f"{path}: missing or unreadable image; re-run `v2c data gnet` to complete the set")
    return image


def dataset_indices(root: str | pathlib.Path, split: str = "all", images: int | None = None) -> list[int]:
    """Indices of the complete images of the set at ``root`` in ``split`` (train, val, test,
    all), among its first ``images`` images (None: all); InputError if it holds none."""
    root = pathlib.Path(root)
    if split not in SPLITS:
        raise InputError(f"split {split!r}: allowed {', '.join(SPLITS)}")
    if not root.is_dir():
        raise InputError(f"{root}: no such data directory; make one with `v2c data gnet --out {root} --images N`")
    indices = []
    for path in sorted(root.glob("[0-9][0-9][0-9][0-9][0-9][0-9].json")):
        if split == "all" or read_record(path)["split"] == split:
            indices.append(int(path.stem))
    if indices and images is not None:
        indices = [i for i in indices if i < images]
        if not indices:
            raise InputError(f"{root}: no images in split {split!r} among its first {images}")
    if not indices:
        raise InputError(f"{root}: no complete GNet images in split {split!r}; "
                         f"make some with `v2c data gnet --out {root} --images N`"
                         + (" (a set rendered before the val split has none: render it again)"
                            if split == "val" else ""))
    return indices
