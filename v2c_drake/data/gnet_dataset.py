"""The GNet data set on disk: written by `v2c data gnet`, read by ``Example`` (the training
batches are made by ``gnet.train.GNetDataset``).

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
from v2c_drake.gnet.colour_mask import mask_box
from v2c_drake.gnet.grasp import scaled_min_cluster_pixels
from v2c_drake.io import atomic_path, write_text_atomic
from v2c_drake.labels import category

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


# zlib level 1 with run-length matching and every row filtered by its difference to the row
# above: the four files of an image take 9.6 ms to encode and 331 KB (on 20 of the set's images),
# against 16.9 ms and 320 KB when libpng tries every filter on every row, its default
PNG_OPTIONS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE,
               cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP]


def _write_png(path: pathlib.Path, image: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), image, PNG_OPTIONS):
            raise OSError(f"could not write {path}")


def write_example(root: pathlib.Path, index: int, seed: int, image, shifts: tuple[str, ...] = ()) -> None:
    """Writes one ``synth.gnet_scenes.RenderedImage`` as image ``index`` (see the module doc),
    rendered with the held-out ``shifts`` (``v2c_drake.shifts``; recorded when not empty)."""
    s = stem(root, index)
    _write_png(s.with_name(s.name + "_rgb.png"), cv2.cvtColor(image.rgb, cv2.COLOR_RGB2BGR))
    depth_mm = np.clip(np.round(image.depth * 1000.0), 0, 65535).astype(np.uint16)
    _write_png(s.with_name(s.name + "_depth.png"), depth_mm)
    _write_png(s.with_name(s.name + "_class.png"), image.classes.astype(np.uint8))
    _write_png(s.with_name(s.name + "_instance.png"), image.instances.astype(np.uint16))
    counts = np.bincount(image.instances.ravel(), minlength=len(image.objects) + 1)
    objects = []
    for p in image.objects:
        pixels = int(counts[p.instance])
        grasp = image.grasps.get(p.instance)
        objects.append({
            "category": p.category, "class_index": category(p.category).class_index,
            "instance": p.instance, "xyz": [float(v) for v in p.xyz], "yaw": float(p.yaw),
            "scale": float(p.scale), "resting_on": p.resting_on, "pixels": pixels,
            "box": list(mask_box(image.instances == p.instance)) if pixels else None,
            "grasp": grasp.to_dict() if grasp is not None else None,
        })
    intr = image.intrinsics
    record = {
        "index": index, "seed": seed, "split": image_split(seed, index),
        "width": intr["width"], "height": intr["height"],
        "camera": {"X_WC": image.X_WC.GetAsMatrix4().tolist(),
                   **{k: float(intr[k]) for k in ("fx", "fy", "cx", "cy")}},
        "objects": objects,
    }
    if shifts:
        record["shifts"] = list(shifts)
    write_text_atomic(s.with_suffix(".json"), json.dumps(record, indent=1) + "\n")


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

    def visible_objects(self, min_pixels: int | None = None) -> list[dict]:
        """The objects with at least ``min_pixels`` visible pixels (default: the grasp generator's
        noise threshold at this image size, so exactly the objects GNet can report)."""
        if min_pixels is None:
            min_pixels = scaled_min_cluster_pixels(*self.rgb.shape[:2])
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
