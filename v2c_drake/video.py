"""Video files (mp4, avi) to and from uint8 (T, H, W, 3) RGB frames, with OpenCV."""

from __future__ import annotations

import pathlib

import cv2
import numpy as np

from v2c_drake.errors import InputError
from v2c_drake.io import atomic_path

DEFAULT_FPS = 15.0  # the demonstration clips' rate; used when a file does not say


def write_video(path: str | pathlib.Path, frames: np.ndarray, fps: float = DEFAULT_FPS) -> None:
    """uint8 (T, H, W, 3) RGB frames to an OpenCV mp4 (mp4v), atomically."""
    with atomic_path(path) as tmp:
        h, w = frames.shape[1:3]
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        if not writer.isOpened():
            raise RuntimeError(f"OpenCV cannot write {path}")
        for f in frames:
            writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
        writer.release()


def read_video(path: str | pathlib.Path) -> tuple[np.ndarray, float]:
    """All frames of a video file as uint8 (T, H, W, 3) RGB, and its frame rate (fps).

    InputError if the file is missing or OpenCV cannot decode a frame of it."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such video file")
    capture = cv2.VideoCapture(str(path))
    frames = []
    try:
        fps = capture.get(cv2.CAP_PROP_FPS) or DEFAULT_FPS
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    finally:
        capture.release()
    if not frames:
        raise InputError(f"{path}: not a readable video (OpenCV decoded no frame); expected an "
                         "mp4 or avi file")
    return np.stack(frames), float(fps)
