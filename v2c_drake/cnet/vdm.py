"""The video difference map (VDM) of the paper, section III-B.

Differencing raw first and last frames suffers from illumination changes and shadows, so CNet
differences GNet's *colour masks* of the two frames instead (paper eq. 2,
``v2c_drake.gnet.colour_mask.colour_mask(rgb, object_mask)``): the frame's own pixels where GNet
segments an object, black on the background. Where nothing moved the two masks (nearly) agree
and the VDM is black after thresholding; a moved object leaves non-zero pixels where it was (now
background) and where it is now. F(V), the VDM's CNN feature, is CNet's local feature; feed the
VDM (H, W, 3) uint8 to the same ``FeatureExtractor`` as the frames.
"""

from __future__ import annotations

import numpy as np

DEFAULT_THRESHOLD = 16  # uint8 units per channel; below this, a difference is noise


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


def vdm_energy(vdm: np.ndarray) -> float:
    """Fraction of pixels of an (H, W, 3) map with any non-zero channel, in [0, 1]."""
    vdm = np.asarray(vdm)
    if vdm.ndim != 3 or vdm.size == 0:
        raise ValueError(f"vdm must be (H, W, C), got {vdm.shape}")
    return float(np.count_nonzero(vdm.any(axis=2))) / (vdm.shape[0] * vdm.shape[1])
