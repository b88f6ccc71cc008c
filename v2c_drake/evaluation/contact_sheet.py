"""The PNG contact sheet of a `v2c run` step: what the robot saw and what it made of it.

One row per demonstration: four frames of the clip, the video difference map (the VDM), and
the robot camera's image with the grasp rectangles, captioned with the sentence understood.
"""

from __future__ import annotations

import cv2
import numpy as np

from v2c_drake.cnet.maskers import GroundTruthMasker, clip_colour_masks, make_masker, resolve_masker_name
from v2c_drake.cnet.vdm import video_difference_map
from v2c_drake.gnet.draw import draw_grasps
from v2c_drake.gnet.grasp import Grasp
from v2c_drake.io import atomic_path

TILE = 180  # height of each picture (pixels)


def clip_vdm(frames: np.ndarray, instances: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray | None:
    """The VDM of a clip from GNet-RGB's masks where its weights exist, else from the rendered
    clip's ground-truth instance images; None when neither is available (a video file and no
    GNet weights)."""
    if resolve_masker_name("auto") == "gnet":
        masker = make_masker("gnet")
    elif instances is not None:
        masker = GroundTruthMasker(*instances)
    else:
        return None
    return video_difference_map(*clip_colour_masks(frames[0], frames[-1], masker))


def _tile(image: np.ndarray, label: str) -> np.ndarray:
    h, w = image.shape[:2]
    tile = cv2.resize(image, (round(w * TILE / h), TILE), interpolation=cv2.INTER_AREA)
    tile = cv2.copyMakeBorder(tile, 18, 0, 0, 4, cv2.BORDER_CONSTANT, value=(255, 255, 255))
    cv2.putText(tile, label, (3, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    return tile


def sheet_row(frames: np.ndarray, vdm: np.ndarray | None, robot_rgb: np.ndarray,
              grasps: list[Grasp], caption: str) -> np.ndarray:
    """One step's row (RGB uint8): demo frames, VDM, robot view with grasps, and ``caption``."""
    picks = np.linspace(0, len(frames) - 1, 4).round().astype(int)
    tiles = [_tile(frames[i], f"demo frame {i}") for i in picks]
    if vdm is not None:
        tiles.append(_tile(vdm, "VDM (first vs last)"))
    tiles.append(_tile(draw_grasps(robot_rgb, grasps), "robot camera: grasps"))
    row = np.concatenate(tiles, axis=1)
    row = cv2.copyMakeBorder(row, 0, 24, 0, 0, cv2.BORDER_CONSTANT, value=(255, 255, 255))
    cv2.putText(row, caption, (4, row.shape[0] - 7), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1,
                cv2.LINE_AA)
    return row


def write_sheet(path: str, rows: list[np.ndarray]) -> None:
    """Stacks the rows (padded to one width) and writes the PNG atomically."""
    width = max(row.shape[1] for row in rows)
    padded = [cv2.copyMakeBorder(r, 0, 0, 0, width - r.shape[1], cv2.BORDER_CONSTANT,
                                 value=(255, 255, 255)) for r in rows]
    with atomic_path(path) as tmp:
        cv2.imwrite(str(tmp), cv2.cvtColor(np.concatenate(padded, axis=0), cv2.COLOR_RGB2BGR))
