"""Video files (mp4, avi) to and from uint8 (T, H, W, 3) RGB frames, with OpenCV."""

from __future__ import annotations

import pathlib

import cv2
import numpy as np

from v2c_drake.errors import InputError
from v2c_drake.io import atomic_path, native_stderr_silenced

DEFAULT_FPS = 15.0  # the demonstration clips' rate; used when a file does not say
VIDEO_SUFFIXES = (".mp4", ".avi")
MIN_FRAMES = 30  # a demonstration is at least the frames CNet samples (cnet.model.CNetConfig.num_frames)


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


def read_video(path: str | pathlib.Path, min_frames: int = MIN_FRAMES) -> tuple[np.ndarray, float]:
    """All frames of a video file as uint8 (T, H, W, 3) RGB, and its frame rate (fps).

    InputError if the file is missing, is not an mp4 or avi, or OpenCV cannot decode
    ``min_frames`` frames of it."""
    path = _video_path(path)
    with native_stderr_silenced():  # a broken file: ffmpeg's own line, then ours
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
    _check_length(path, len(frames), min_frames)
    return np.stack(frames), float(fps)


def check_video(path: str | pathlib.Path, min_frames: int = MIN_FRAMES) -> pathlib.Path:
    """``path`` if it names an existing ``VIDEO_SUFFIXES`` file that OpenCV opens and whose
    header gives at least ``min_frames`` frames (or none: some files do not say, and
    ``read_video`` counts them), else an InputError; cheap enough for a scenario's checks."""
    path = _video_path(path)
    with native_stderr_silenced():
        capture = cv2.VideoCapture(str(path))
        try:
            opened, count = capture.isOpened(), int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        finally:
            capture.release()
    if not opened:
        raise InputError(f"{path}: not a readable video (OpenCV cannot open it); expected an mp4 or "
                         "avi file")
    if count > 0:
        _check_length(path, count, min_frames)
    return path


def _video_path(path: str | pathlib.Path) -> pathlib.Path:
    """``path`` if it names an existing ``VIDEO_SUFFIXES`` file, else an InputError."""
    path = pathlib.Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise InputError(f"{path}: not a video file; expected an {' or '.join(VIDEO_SUFFIXES)} file")
    if not path.is_file():
        raise InputError(f"{path}: no such video file")
    return path


def _check_length(path: pathlib.Path, frames: int, min_frames: int) -> None:
    if frames < min_frames:
        raise InputError(f"{path}: a video of {frames} frames; a demonstration needs at least "
                         f"{min_frames} (the frames CNet samples from a clip)")
