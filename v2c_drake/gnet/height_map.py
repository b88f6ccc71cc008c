"""The height of each pixel above the table, from a depth image: GNet-RGBD's depth channel.

Raw depth (the paper's channel) varies by a few hundredths of its range between a block and the
table; the height above the table plane makes a 5 cm block a third of the channel's range,
whatever the camera's height, which is what finds an orange block or a kiwi on a brown table that
colour misses. (The planner, which knows the camera's pose, measures heights in the world frame:
``planning.grasp_pose``.)

A depth camera leaves holes (no return) along the edges of objects and in patches; read as height
0 they cut an object's silhouette apart, and a few more than the training images have break
objects into pieces GNet no longer finds (the ``noise`` shift). ``fill_holes`` fills them from
their neighbours first, as depth pipelines do (GR-ConvNet's inpaints them).
"""

from __future__ import annotations

import cv2
import numpy as np

HEIGHT_SCALE_M = 0.15  # heights above the table in metres are divided by this (clipped to [0, 1])
TABLE_START_M = 0.03  # the first table fit uses the pixels within this of the median depth
TABLE_INLIER_M = 0.01  # and the later ones those within this of the last fit
FIT_STRIDE = 4  # the fits use every 4th pixel of every 4th row
HOLE_FILL_PX = 12  # ``fill_holes`` reaches this many pixels into a hole from its rim


def fill_holes(depth: np.ndarray, reach_px: int = HOLE_FILL_PX) -> np.ndarray:
    """``depth`` (HxW float32 metres, 0 = hole) with each hole pixel within ``reach_px`` pixels
    (8-connected steps) of a valid one filled, one ring of pixels at a time from the hole's rim
    inwards, with the farthest depth among its filled neighbours: each pixel takes the surface
    nearest to it, the farther one where two are as near. A hole inside an object takes the
    object's depth; one across an object's edge is split between the object and the table, so
    the silhouette keeps its place. Holes wider than 2 ``reach_px`` keep 0 at their centre. A
    copy; ``depth`` is left as it is."""
    depth = np.array(depth, np.float32)
    ring = np.ones((3, 3), np.uint8)
    for _ in range(reach_px):
        holes = depth <= 0
        if not holes.any():
            break
        farthest = cv2.dilate(depth, ring)  # (H, W) the farthest neighbour; holes (0) never win
        depth[holes] = farthest[holes]
    return depth


def table_height_map(depth: np.ndarray) -> np.ndarray:
    """Height above the table, HxW float32 metres, of a depth image (HxW metres, 0 = hole) that
    looks down at a table filling most of it; 0 at holes.

    The table is a plane, so its inverse depth is affine in the pixel coordinates. It is fitted
    by least squares (on a grid of every ``FIT_STRIDE``-th pixel) to the pixels within
    ``TABLE_START_M`` of the median depth (the table fills most of the view), then twice more to the pixels within ``TABLE_INLIER_M`` of the last fit,
    so neither the objects on it nor the floor past its edge move it. The height is the table's
    depth minus the pixel's (along the optical axis: for a camera looking down, the height).
    Fewer than 3 valid pixels: all 0."""
    depth = np.asarray(depth, np.float32)
    valid = depth > 0
    step = FIT_STRIDE if valid[::FIT_STRIDE, ::FIT_STRIDE].sum() >= 3 else 1
    rows, cols = np.nonzero(valid[::step, ::step])
    if rows.size < 3:
        return np.zeros(depth.shape, np.float32)
    rows, cols = rows * step, cols * step
    A = np.column_stack([cols, rows, np.ones_like(cols)]).astype(np.float64)  # (N, 3)
    z = depth[rows, cols].astype(np.float64)
    table, coef = np.full_like(z, np.median(z)), np.array([0.0, 0.0, 1.0 / np.median(z)])
    for tolerance in (TABLE_START_M, TABLE_INLIER_M, TABLE_INLIER_M):
        inliers = np.abs(z - table) < tolerance
        if inliers.sum() < 3:
            break
        coef = np.linalg.lstsq(A[inliers], 1.0 / z[inliers], rcond=None)[0]
        table = 1.0 / (A @ coef)
    H, W = depth.shape
    inverse_table = coef[0] * np.arange(W, dtype=np.float32)[None, :] + coef[1] * np.arange(H, dtype=np.float32)[:, None] + coef[2]
    return np.where(valid, 1.0 / inverse_table - depth, 0.0).astype(np.float32)
