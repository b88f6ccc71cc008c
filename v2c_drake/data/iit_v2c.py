"""Reader and writer for the IIT-V2C annotation format (Nguyen et al., ICRA 2018).

One record per clip, three lines, records separated by one blank line::

    P28_cam02_P28_sandwich_12        clip id (no whitespace)
    938 1015                         first and last frame, 0-based, first <= last (15 fps)
    righthand scoop butter           the command sentence (any words)
    <blank>

The reader tolerates trailing whitespace, CRLF line ends, several blank lines between records
and a missing final blank line; anything else is an InputError naming the file and line.
The writer produces the canonical form above (every record followed by a blank line, LF line
ends, single spaces), which is exactly how the published train.txt/test.txt are written.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Iterable
from pathlib import Path

from v2c_drake.errors import InputError
from v2c_drake.io import write_bytes_atomic

_DIGITS = re.compile(r"[0-9]+")


@dataclasses.dataclass(frozen=True)
class Clip:
    """One annotated clip: frames ``first_frame..last_frame`` (inclusive, 0-based) of the video
    ``clip_id`` show the action ``command``."""

    clip_id: str
    first_frame: int
    last_frame: int
    command: str

    @property
    def num_frames(self) -> int:
        return self.last_frame - self.first_frame + 1


def read_annotations(path: str | os.PathLike) -> list[Clip]:
    """The clips of an annotation file, in file order.

    Raises InputError (naming file and 1-based line) for a missing or unreadable file, a record
    cut short, a frames line that is not two integers ``first <= last`` >= 0, an id with
    whitespace, an empty command, a record without a blank line after it, or a repeated id.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such annotation file") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read annotation file ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not UTF-8 text (byte {e.start}); expected IIT-V2C "
                         "annotations") from None
    if text.startswith("\ufeff"):
        text = text[1:]
    lines = [line.rstrip() for line in text.split("\n")]
    if lines and lines[-1] == "":
        lines.pop()  # the text after the final newline

    clips: list[Clip] = []
    seen: dict[str, int] = {}
    i = 0  # 0-based index into lines; messages use i + 1
    n = len(lines)
    while i < n:
        if lines[i] == "":
            i += 1
            continue
        start = i
        block = []
        while i < n and lines[i] != "" and len(block) < 3:
            block.append(lines[i])
            i += 1
        if len(block) < 3:
            missing = ("the 'first last' frames line", "the command line")[len(block) - 1]
            where = f"line {i + 1}" if i < n else "the end of the file"
            raise InputError(f"{path}:{start + 1}: record for {block[0]!r} is cut short at "
                             f"{where}; expected {missing} (records are 3 lines: id, "
                             "'first last', command, then a blank line)")
        if i < n and lines[i] != "":
            raise InputError(f"{path}:{i + 1}: expected a blank line after the record starting "
                             f"at line {start + 1}, got {lines[i]!r}")
        clip_id, frames, command = block
        if len(clip_id.split()) != 1:
            raise InputError(f"{path}:{start + 1}: clip id {clip_id!r} contains whitespace; "
                             "expected one word")
        parts = frames.split()
        if len(parts) != 2 or not all(_DIGITS.fullmatch(p) for p in parts):
            raise InputError(f"{path}:{start + 2}: frames line {frames!r}; expected two "
                             "non-negative integers 'first last'")
        first, last = int(parts[0]), int(parts[1])
        if first > last:
            raise InputError(f"{path}:{start + 2}: first frame {first} is after last frame "
                             f"{last}; expected first <= last")
        if clip_id in seen:
            raise InputError(f"{path}:{start + 1}: clip id {clip_id!r} repeats the record at "
                             f"line {seen[clip_id]}; ids must be unique")
        seen[clip_id] = start + 1
        clips.append(Clip(clip_id, first, last, " ".join(command.split())))
    return clips


def format_annotations(clips: Iterable[Clip]) -> str:
    """The canonical text of ``clips``; raises InputError for a clip that cannot be written."""
    out = []
    for c in clips:
        _check_clip(c)
        out.append(f"{c.clip_id}\n{c.first_frame} {c.last_frame}\n{' '.join(c.command.split())}\n\n")
    return "".join(out)


def write_annotations(path: str | os.PathLike, clips: Iterable[Clip]) -> None:
    """Write ``clips`` in the canonical format, atomically (a temp file, then os.replace)."""
    path = Path(path)
    data = format_annotations(clips).encode("utf-8")
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise InputError(f"{path}: directory {directory} does not exist")
    write_bytes_atomic(path, data)


def _check_clip(c: Clip) -> None:
    if not isinstance(c.clip_id, str) or len(c.clip_id.split()) != 1 or c.clip_id.strip() != c.clip_id:
        raise InputError(f"clip id {c.clip_id!r}: expected one word without whitespace")
    for name in ("first_frame", "last_frame"):
        v = getattr(c, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise InputError(f"clip {c.clip_id!r}: {name} {v!r}; expected an integer >= 0")
    if c.first_frame > c.last_frame:
        raise InputError(f"clip {c.clip_id!r}: first frame {c.first_frame} is after last frame "
                         f"{c.last_frame}")
    if not isinstance(c.command, str) or not c.command.split():
        raise InputError(f"clip {c.clip_id!r}: empty command; expected at least one word")
