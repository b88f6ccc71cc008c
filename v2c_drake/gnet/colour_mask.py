"""The colour mask (paper eq. 2) and the classifier's input crop.

I_cm = I_m (.) I_o: the original image where the object mask is set, black elsewhere. The
classifier sees the colour mask of one cluster cut out at its bounding box B = (x, y, w, h), with
(x, y) the box's centre and (w, h) its size in pixels, resized keeping aspect and padded to a square.

``classifier_input`` is the one way to make a classifier crop: training (from ground-truth object
masks) and ``GNet.detect`` (from predicted clusters) both call it.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from v2c_drake.gnet.grasp import Grasp, rectangle_corners

Box = tuple[float, float, float, float]  # (x, y, w, h): centre and size in pixels


def colour_mask(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """HxWx3 image and HxW mask -> HxWx3 image (same dtype): rgb where mask, zero elsewhere."""
    mask = np.asarray(mask) != 0
    if rgb.shape[:2] != mask.shape:
        raise ValueError(f"image {rgb.shape[:2]} and mask {mask.shape} differ in size")
    return rgb * mask[..., None].astype(rgb.dtype)


def mask_box(mask: np.ndarray) -> Box:
    """Axis-aligned bounding box (x, y, w, h) of a mask's nonzero pixels (centre and size, the
    size counting whole pixels); ValueError if the mask is empty."""
    mask = np.asarray(mask) != 0
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        raise ValueError("empty mask has no bounding box")
    x0, x1, y0, y1 = cols[0], cols[-1], rows[0], rows[-1]
    return ((x0 + x1) / 2, (y0 + y1) / 2, float(x1 - x0 + 1), float(y1 - y0 + 1))


def grasp_box(g: Grasp) -> Box:
    """Axis-aligned bounding box (x, y, w, h) of a grasp rectangle."""
    c = rectangle_corners(g)
    (x0, y0), (x1, y1) = c.min(axis=0), c.max(axis=0)
    return ((x0 + x1) / 2, (y0 + y1) / 2, float(x1 - x0), float(y1 - y0))


def crop_box(image: np.ndarray, grasp_or_box: Grasp | Box, pad: int = 2) -> np.ndarray:
    """The part of ``image`` (HxW or HxWxC) inside a box (x, y, w, h) (centre and size, pixels)
    or the bounding box of a grasp rectangle, grown by ``pad`` pixels on every side and clipped
    to the image. A view, not a copy; may be empty if the box lies outside the image."""
    x, y, w, h = grasp_box(grasp_or_box) if isinstance(grasp_or_box, Grasp) else grasp_or_box
    H, W = image.shape[:2]
    c0 = max(0, math.floor(x - w / 2 + 0.5) - pad)
    r0 = max(0, math.floor(y - h / 2 + 0.5) - pad)
    c1 = min(W, math.floor(x + w / 2 + 0.5) + pad)
    r1 = min(H, math.floor(y + h / 2 + 0.5) + pad)
    return image[r0:r1, c0:c1]


def square_resize(image: np.ndarray, size: int) -> np.ndarray:
    """Resize keeping aspect so the longer side is ``size``, centred on a black size x size square."""
    h, w = image.shape[:2]
    out = np.zeros((size, size) + image.shape[2:], dtype=image.dtype)
    if h == 0 or w == 0:
        return out
    s = size / max(h, w)
    nh, nw = max(1, min(size, round(h * s))), max(1, min(size, round(w * s)))
    interp = cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
    resized = cv2.resize(image, (nw, nh), interpolation=interp).reshape((nh, nw) + image.shape[2:])
    r0, c0 = (size - nh) // 2, (size - nw) // 2
    out[r0 : r0 + nh, c0 : c0 + nw] = resized
    return out


def classifier_input(rgb: np.ndarray, mask_of_one_cluster: np.ndarray, size: int = 64, pad: int = 2) -> "torch.Tensor":
    """The classifier's input for one object: the colour mask of its cluster (HxW mask on the
    HxWx3 uint8 image it came from) cropped at the cluster's bounding box (+ ``pad`` pixels),
    resized keeping aspect and padded to a square. Returns float32 (3, size, size) in [0, 1]."""
    import torch  # here, so that the data writer (mask_box only) runs without loading torch
    box = mask_box(mask_of_one_cluster)
    crop = colour_mask(crop_box(rgb, box, pad), crop_box(mask_of_one_cluster, box, pad))  # (h, w, 3)
    square = square_resize(np.ascontiguousarray(crop), size)  # (size, size, 3) uint8
    return torch.from_numpy(square).permute(2, 0, 1).float().div_(255.0)
