"""Atomic file writes: a reader never sees a half-written file, an interrupted job leaves none;
and the checks around them (``probe_writable``, ``native_stderr_silenced``)."""

from __future__ import annotations

import contextlib
import os
import pathlib
import secrets
import sys
from collections.abc import Iterator, Mapping

_UNFINISHED: set[pathlib.Path] = set()  # this process's temporary files of writes in progress


def temporary_name(path: pathlib.Path) -> pathlib.Path:
    """A fresh name beside ``path`` for its write in progress: hidden, random, with ``path``'s
    suffix (writers that infer a format from it, OpenCV and torch, see the right one)."""
    return path.with_name(f".{path.stem}.{secrets.token_hex(8)}.tmp{path.suffix}")


def probe_writable(path: str | os.PathLike, folder: bool = False) -> None:
    """Raises ``OSError`` unless ``path`` can be written as ``atomic_path`` would write it (or,
    with ``folder``, unless a file can be written inside the folder ``path``), by creating that
    file and every missing folder above it, then removing all of them: what a permission check
    cannot tell (a read-only or virtual file system, a name too long) is found before the work."""
    path = pathlib.Path(path)
    target = path / ".probe" if folder else path
    made = []
    try:
        for parent in reversed(target.parents):
            if not parent.exists():
                parent.mkdir()
                made.append(parent)
        tmp = temporary_name(target)
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        tmp.unlink()
    finally:
        for parent in reversed(made):
            parent.rmdir()


@contextlib.contextmanager
def native_stderr_silenced() -> Iterator[None]:
    """Points file descriptor 2 at /dev/null while the block runs: what the C libraries under
    OpenCV print there themselves (libpng's "Read Error", ffmpeg's "moov atom not found") when
    they meet a broken file, which the caller reports in its own one line."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[pathlib.Path]:
    """Yields a temporary path beside ``path``; on success it is renamed onto ``path``.

    On an exception the temporary file is removed and ``path`` is left as it was. The temporary
    name keeps the final suffix, so writers that infer a format from it (OpenCV, torch) work.
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    # A stop (SIGTERM in a worker, Ctrl-C: an exception raised between any two bytecodes, as a
    # signal mask cannot hold off in a process with more than one thread) may land before the
    # ``try`` or inside the ``finally``: the name is recorded before the file exists, so that
    # ``remove_unfinished`` finds it wherever the stop lands.
    _UNFINISHED.add(tmp)
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))  # a normal file's mode (umask)
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
        _UNFINISHED.discard(tmp)


def remove_unfinished() -> None:
    """Removes the temporary files of this process's writes in progress (``atomic_path``): what a
    job that is being stopped calls before it unwinds (``parallel``'s SIGTERM handler, the CLI's
    Ctrl-C)."""
    for tmp in list(_UNFINISHED):
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_png(path: str | os.PathLike, image) -> None:
    """An image as a PNG file, atomically: uint8 (H, W, 3) RGB, or (H, W) one channel (uint8 or
    uint16). (OpenCV is imported here, not with this module, which every command loads.)"""
    import cv2

    ok, data = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image)
    if not ok:
        raise OSError(f"{path}: PNG encoding failed")
    write_bytes_atomic(path, data.tobytes())


def generated_files_main(files: Mapping[pathlib.Path, str], description: str, argv=None) -> int:
    """The command line of a generator of committed files (models/*/generate.py): writes each
    path's text (atomically), or with ``--check`` writes nothing and returns 1, naming the files
    that are missing or differ; 0 otherwise."""
    import argparse

    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--check", action="store_true", help="fail if a file differs instead of writing it")
    args = ap.parse_args(argv)
    if not args.check:
        for path, text in files.items():
            write_text_atomic(path, text)
        return 0
    stale = [path.name for path, text in files.items() if not path.exists() or path.read_text() != text]
    if stale:
        print("out of date:", ", ".join(stale))
        return 1
    return 0
