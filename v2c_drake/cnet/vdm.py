"""The video difference map (VDM) of the paper, section III-B.

Differencing raw first and last frames suffers from illumination changes and shadows, so CNet
differences GNet's *colour masks* of the two frames instead (paper eq. 2,
``v2c_drake.gnet.colour_mask.colour_mask(rgb, object_mask)``): the frame's own pixels where GNet
segments an object, black on the background. Where nothing moved the two masks (nearly) agree
and the VDM is black after thresholding; a moved object leaves non-zero pixels where it was (now
background) and where it is now. F(V), the VDM's CNN feature, is CNet's local feature; feed the
VDM (H, W, 3) uint8 to the same ``FeatureExtractor`` as the frames.

``vdm_views`` (our addition) is what CNet encodes by default (``CaptionConfig.vdm_input``
"views"; "map" is the paper's F(V) of the whole VDM): the VDM says *where* something changed, and
two views cut from the first frame's colour mask say *what*: the moved view holds the object
segments the VDM found vacated (the moved object, where it was), the target view the segments
under its new place (what it was put on or into, seen before it was covered). Both are squares
of a fixed fraction of the frame, so objects keep their size (a block is smaller than a plate).
With the paper's VDM alone the captioner has to find the target in whole-frame features
(docs/results.md compares the two on the val split).
"""

from __future__ import annotations

import cv2
import numpy as np

from v2c_drake.gnet.colour_mask import colour_mask

DEFAULT_THRESHOLD = 16  # uint8 units per channel; below this, a difference is noise
VIEW_FRACTION = 0.47  # side of a VDM view / the frame's shorter side (a plate fits with margin)
MIN_OVERLAP_PX = 20  # changed pixels a segment needs to count, at 240x240 (scaled with area)


def video_difference_map(first_colour_mask: np.ndarray, last_colour_mask: np.ndarray,
                         threshold: int = DEFAULT_THRESHOLD) -> np.ndarray:
    """|last - first| per pixel and channel, as uint8 (H, W, 3).

    Pixels whose largest channel difference is below ``threshold`` (uint8 units) are set to 0 in
    all channels, so a ``wait`` clip gives a (near) all-zero map. Both masks are uint8 (H, W, 3)
    of the same shape.
    """
    a = np.asarray(first_colour_mask)
    b = np.asarray(last_colour_mask)
    for name, m in (("first_colour_mask", a), ("last_colour_mask", b)):
        if m.dtype != np.uint8 or m.ndim != 3 or m.shape[2] != 3:
            raise ValueError(f"{name} must be uint8 (H, W, 3), got {m.dtype} {m.shape}")
    if a.shape != b.shape:
        raise ValueError(f"colour masks differ in shape: {a.shape} vs {b.shape}")
    if not 0 <= threshold <= 255:
        raise ValueError(f"threshold {threshold} must be in [0, 255] (uint8 units)")
    diff = np.abs(b.astype(np.int16) - a.astype(np.int16)).astype(np.uint8)  # (H, W, 3)
    diff[diff.max(axis=2) < threshold] = 0
    return diff


def vdm_views(first_frame: np.ndarray, last_frame: np.ndarray, first_mask: np.ndarray,
              last_mask: np.ndarray, threshold: int = DEFAULT_THRESHOLD,
              view_fraction: float = VIEW_FRACTION) -> tuple[np.ndarray, np.ndarray]:
    """A clip's VDM, uint8 (H, W, 3), and its moved and target views cut with it, uint8
    (2, S, S, 3), S = ``view_fraction`` of the frames' shorter side.

    ``first_frame``/``last_frame``: (H, W, 3) uint8; ``first_mask``/``last_mask``: (H, W) bool
    object masks of them. With V = ``video_difference_map`` of their colour masks, a pixel is
    *vacated* where V is set, the first frame has an object and the last none, and *arrived*
    where V is set and the last frame has an object. The moved object's old place is the largest
    8-connected region of the vacated pixels, its new place that of the arrived ones, each after
    a 3x3 opening (``_main_region``): a static object's outline, which the two frames' masks
    trace a pixel apart, and video-codec noise leave thin or scattered changes that must not
    count (taking every changed segment let a plate's outline outweigh the block the object was
    stacked on). Each 8-connected segment of the first mask goes to the moved view if more of
    its pixels lie in the old place than in the new, to the target view otherwise, if at least
    ``MIN_OVERLAP_PX`` (scaled to the frame) of them do. A view is the first frame's colour mask
    of its segments in an S x S square centred on their centroid (zero outside the frame); all
    zero when no segment qualifies (a ``wait`` clip).
    """
    first_mask, last_mask = np.asarray(first_mask, bool), np.asarray(last_mask, bool)
    H, W = first_mask.shape
    if last_mask.shape != (H, W) or first_frame.shape[:2] != (H, W) or last_frame.shape[:2] != (H, W):
        raise ValueError(f"frames {first_frame.shape}, {last_frame.shape} and masks {first_mask.shape}, "
                         f"{last_mask.shape} must share one (H, W)")
    vdm = video_difference_map(colour_mask(first_frame, first_mask), colour_mask(last_frame, last_mask),
                               threshold)
    changed = vdm.any(axis=2)
    old_place = _main_region(changed & first_mask & ~last_mask)
    new_place = _main_region(changed & last_mask)
    count, segments = cv2.connectedComponents(first_mask.astype(np.uint8), connectivity=8)
    min_px = max(1, round(MIN_OVERLAP_PX * H * W / 240 ** 2))
    out = np.bincount(segments[old_place], minlength=count)  # per segment: pixels in the old place
    into = np.bincount(segments[new_place], minlength=count)  # and in the new place
    counted = np.maximum(out, into) >= min_px
    counted[0] = False  # the background
    moved, target = (counted & (out > into))[segments], (counted & (out <= into))[segments]
    side = max(1, round(view_fraction * min(H, W)))
    return vdm, np.stack([_view(first_frame, m, side) for m in (moved, target)])


def _main_region(pixels: np.ndarray) -> np.ndarray:
    """The largest 8-connected region (H, W) bool of ``pixels`` after a 3x3 morphological
    opening, which removes lines and specks under 3 pixels across; all False if none is left."""
    opened = cv2.morphologyEx(pixels.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    count, regions, stats, _ = cv2.connectedComponentsWithStats(opened, connectivity=8)
    if count < 2:
        return np.zeros(pixels.shape, bool)
    return regions == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def _view(frame: np.ndarray, mask: np.ndarray, side: int) -> np.ndarray:
    """frame's colour mask of ``mask`` in a side x side square centred on the mask's centroid."""
    view = np.zeros((side, side, 3), np.uint8)
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        return view
    r0, c0 = round(rows.mean()) - side // 2, round(cols.mean()) - side // 2
    H, W = mask.shape
    fr0, fc0, fr1, fc1 = max(0, r0), max(0, c0), min(H, r0 + side), min(W, c0 + side)
    view[fr0 - r0:fr1 - r0, fc0 - c0:fc1 - c0] = colour_mask(frame[fr0:fr1, fc0:fc1], mask[fr0:fr1, fc0:fc1])
    return view
