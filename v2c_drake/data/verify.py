"""Checking a data set on disk (`v2c data verify DIR`): every item complete and readable, and the
split files consistent with the items.

Two kinds of set, told apart by their layout:

- a GNet set (``v2c data gnet``): ``NNNNNN.json`` records and the four PNGs of each image
  (``gnet_dataset``); each record must read (``read_record``) and each PNG decode at the
  record's size and type; PNGs whose record is missing are an image left incomplete;
- a demonstration set (``v2c data demos``): ``clips/<id>.json``, ``.mp4`` and the first and last
  frame's instance PNGs (``demo_clips``), and ``train.txt`` / ``val.txt`` / ``test.txt``
  (``iit_v2c``); each
  video must decode to the record's frame count, each clip be in exactly one split, and each
  annotated clip exist.

``verify`` returns the problems found, one line each naming the file; none means the set is
whole. The evaluations check the split they read the same way before they start
(``check_gnet_split``, ``check_demo_split``). Reading every video of a large set takes a while
(about 4,000 clips a minute here).
"""

from __future__ import annotations

import json
import pathlib
import re

import cv2
import numpy as np

from v2c_drake.data.demo_clips import load_split
from v2c_drake.data.gnet_dataset import dataset_indices, read_record, stem
from v2c_drake.data.iit_v2c import Clip, read_annotations
from v2c_drake.data.splits import SPLIT_NAMES
from v2c_drake.errors import InputError
from v2c_drake.io import native_stderr_silenced
from v2c_drake.progress import progress_bar

GNET_IMAGES = {"rgb": (cv2.IMREAD_COLOR, np.uint8, 3), "depth": (cv2.IMREAD_UNCHANGED, np.uint16, None),
               "class": (cv2.IMREAD_UNCHANGED, np.uint8, None),
               "instance": (cv2.IMREAD_UNCHANGED, np.uint16, None)}
_RECORD = re.compile(r"^[0-9]{6}\.json$")
_IMAGE = re.compile(r"^([0-9]{6})_(rgb|depth|class|instance)\.png$")


def kind_of(root: pathlib.Path) -> str:
    """"gnet" or "demos", from the set's layout; InputError for a folder that is neither."""
    if not root.is_dir():
        raise InputError(f"{root}: no such data set folder")
    if (root / "clips").is_dir():
        return "demos"
    if any(_RECORD.match(p.name) or _IMAGE.match(p.name) for p in root.iterdir()):
        return "gnet"
    raise InputError(f"{root}: neither a GNet set (NNNNNN.json and PNGs) nor a demonstration "
                     f"set (clips/, train.txt, val.txt, test.txt)")


def verify(root: str | pathlib.Path, progress: bool = True) -> tuple[str, int, list[str]]:
    """(kind, items checked, problems) of the data set at ``root``."""
    root = pathlib.Path(root)
    kind = kind_of(root)
    items, problems = (_verify_gnet if kind == "gnet" else _verify_demos)(root, progress)
    return kind, items, problems


def check_gnet_split(root: str | pathlib.Path, split: str, progress: bool = True) -> list[int]:
    """``gnet_dataset.dataset_indices(root, split)``, once every image of the split and the set's
    incomplete images (PNGs without a record) pass ``v2c data verify``'s checks: else an
    InputError naming the first problem and how many there are, before an evaluation starts."""
    root = pathlib.Path(root)
    indices = dataset_indices(root, split)
    problems = _incomplete_images(root)
    for index in progress_bar(indices, desc=f"check {split}", unit="img", disable=not progress):
        problems += _image_problems(root, index)
    _refuse(root, problems)
    return indices


def check_demo_split(root: str | pathlib.Path, split: str, progress: bool = True) -> list[Clip]:
    """``demo_clips.load_split(root, split)``, once every clip of the split has its record and
    its files pass ``v2c data verify``'s checks: else an InputError naming the first problem and
    how many there are, before an evaluation starts."""
    root = pathlib.Path(root)
    clips = load_split(root, split)
    problems = []
    for clip in progress_bar(clips, desc=f"check {split}", unit="clip", disable=not progress):
        if not (root / "clips" / f"{clip.clip_id}.json").is_file():
            problems.append(f"{root / 'clips' / clip.clip_id}.json: missing (the clip is annotated "
                            f"in a split file)")
        else:
            problems += _clip_problems(root / "clips", clip.clip_id)
    _refuse(root, problems)
    return clips


def _refuse(root: pathlib.Path, problems: list[str]) -> None:
    if problems:
        more = f" (and {len(problems) - 1} more problems: `v2c data verify {root}` lists them)"
        raise InputError(problems[0] + (more if len(problems) > 1 else ""))


def _verify_gnet(root: pathlib.Path, progress: bool) -> tuple[int, list[str]]:
    records = sorted(int(p.stem) for p in root.iterdir() if _RECORD.match(p.name))
    problems = _incomplete_images(root)
    for index in progress_bar(records, desc="verify gnet", unit="img", disable=not progress):
        problems += _image_problems(root, index)
    return len(records), problems


def _incomplete_images(root: pathlib.Path) -> list[str]:
    """A line for each image of the GNet set at ``root`` whose PNGs have no record."""
    records = {int(p.stem) for p in root.iterdir() if _RECORD.match(p.name)}
    imaged = {int(m.group(1)) for p in root.iterdir() if (m := _IMAGE.match(p.name))}
    return [f"{stem(root, index)}.json: missing (image {index} is incomplete; re-run `v2c data "
            f"gnet` to finish it)" for index in sorted(imaged - records)]


def _image_problems(root: pathlib.Path, index: int) -> list[str]:
    """What is wrong with GNet image ``index``'s files (its record and four PNGs)."""
    s = stem(root, index)
    try:
        record = read_record(s.with_suffix(".json"))
    except InputError as error:
        return [str(error)]
    problems = []
    for name, (flags, dtype, channels) in GNET_IMAGES.items():
        path = s.with_name(f"{s.name}_{name}.png")
        with native_stderr_silenced():  # a broken PNG is reported here, not by libpng
            image = cv2.imread(str(path), flags) if path.is_file() else None
        shape = (record["height"], record["width"]) + ((channels,) if channels else ())
        if image is None:
            problems.append(f"{path}: {'missing' if not path.is_file() else 'unreadable'}")
        elif image.shape != shape or image.dtype != dtype:
            problems.append(f"{path}: {image.shape} {image.dtype}, expected {shape} "
                            f"{np.dtype(dtype)}")
    return problems


def _verify_demos(root: pathlib.Path, progress: bool) -> tuple[int, list[str]]:
    problems = []
    clips = root / "clips"
    ids = sorted(p.stem for p in clips.glob("*.json"))
    splits: dict[str, list[str]] = {}
    for name in SPLIT_NAMES:
        try:
            splits[name] = [c.clip_id for c in read_annotations(root / f"{name}.txt")]
        except InputError as error:
            problems.append(str(error))
    annotated = [cid for name in splits for cid in splits[name]]
    for cid in sorted({c for c in annotated if annotated.count(c) > 1}):
        problems.append(f"{root}: clip {cid} is in more than one split")
    for cid in sorted(set(annotated) - set(ids)):
        problems.append(f"{clips / cid}.json: missing (the clip is annotated in a split file)")
    if len(splits) == len(SPLIT_NAMES):
        for cid in sorted(set(ids) - set(annotated)):
            problems.append(f"{clips / cid}.json: in no split (re-run `v2c data demos` to write "
                            f"the split files)")
    for cid in progress_bar(ids, desc="verify demos", unit="clip", disable=not progress):
        problems += _clip_problems(clips, cid)
    return len(ids), problems


def _clip_problems(clips: pathlib.Path, cid: str) -> list[str]:
    """What is wrong with clip ``cid``'s files (its record, video and two instance PNGs)."""
    path = clips / f"{cid}.json"
    try:
        record = json.loads(path.read_text())
        frames, size = int(record["num_frames"]), None
    except (OSError, ValueError, KeyError, TypeError) as error:
        return [f"{path}: not a readable clip record ({type(error).__name__})"]
    problems = []
    for which in ("first", "last"):
        png = clips / f"{cid}_{which}.png"
        with native_stderr_silenced():
            image = cv2.imread(str(png), cv2.IMREAD_UNCHANGED) if png.is_file() else None
        if image is None:
            problems.append(f"{png}: {'missing' if not png.is_file() else 'unreadable'}")
        else:
            size = image.shape[:2]
    video = clips / f"{cid}.mp4"
    if not video.is_file():
        return problems + [f"{video}: missing"]
    count = 0
    with native_stderr_silenced():  # a broken video is reported here, not by ffmpeg
        capture = cv2.VideoCapture(str(video))
        try:
            while True:
                ok, frame = capture.read()
                if not ok:
                    break
                if size is not None and frame.shape[:2] != size:
                    return problems + [f"{video}: frames of {frame.shape[:2]}, the masks {size}"]
                count += 1
        finally:
            capture.release()
    if count != frames:
        problems.append(f"{video}: {count} frames decoded, the record says {frames}")
    return problems
