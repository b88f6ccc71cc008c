"""The PNG contact sheet of a `v2c run` step: what the robot saw and what it made of it.

One row per demonstration: four frames of the clip, the video difference map (the VDM) and the
two views CNet encoded (what moved, what it went onto or into), and the robot camera's image
with the grasp rectangles, captioned with the sentence understood. The VDM tiles are the
captioner's own (the imitation diagram's ``vdm_views`` output, ``cnet.inference.VdmViews``);
with the oracle captioner, which makes no VDM, the row has none.
"""

from __future__ import annotations

import cv2
import numpy as np

from v2c_drake.cnet.inference import VdmViews
from v2c_drake.gnet.draw import draw_grasps
from v2c_drake.gnet.grasp import Grasp
from v2c_drake.io import write_png

TILE = 180  # height of each picture (pixels)


def vdm_tiles(vdm_views: VdmViews | None) -> list[tuple[np.ndarray, str]]:
    """The VDM and its two views with their labels; empty for None (no VDM was made)."""
    if vdm_views is None:
        return []
    moved, target = vdm_views.views
    return [(vdm_views.vdm, "VDM (first vs last)"), (moved, "VDM: moved"),
            (target, "VDM: onto/into")]


def _tile(image: np.ndarray, label: str) -> np.ndarray:
    h, w = image.shape[:2]
    tile = cv2.resize(image, (round(w * TILE / h), TILE), interpolation=cv2.INTER_AREA)
    tile = cv2.copyMakeBorder(tile, 18, 0, 0, 4, cv2.BORDER_CONSTANT, value=(255, 255, 255))
    cv2.putText(tile, label, (3, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    return tile


def sheet_row(frames: np.ndarray, vdm_views: VdmViews | None, robot_rgb: np.ndarray,
              grasps: list[Grasp], caption: str) -> np.ndarray:
    """One step's row (RGB uint8): demo frames, the VDM tiles of ``vdm_views`` (none for None),
    robot view with grasps, and ``caption``."""
    picks = np.linspace(0, len(frames) - 1, 4).round().astype(int)
    tiles = [_tile(frames[i], f"demo frame {i}") for i in picks]
    tiles += [_tile(image, label) for image, label in vdm_tiles(vdm_views)]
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
    write_png(path, np.concatenate(padded, axis=0))
