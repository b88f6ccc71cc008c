"""Grasp rectangles: the paper's grasp generator and the rectangle metric used to evaluate it.

Image coordinates throughout: x is the column, y the row, both in pixels, origin at the top-left
pixel's centre, +x to the right and +y down. An angle theta is measured from +x, and a positive
theta rotates from +x (right) towards +y (down), i.e. clockwise as the image is seen on screen;
the unit direction of angle theta is (cos theta, sin theta) in (x, y).

The generator (paper, section III-A): split a binary object mask into 8-connected clusters, drop
clusters under 200 pixels (noise at 360x480), take each cluster's convex hull and fit the
minimum-area rectangle around it (for an oval, near-ties go to its principal axis:
``_rect_to_grasp``). The rectangle's centre is (x, y) and its orientation theta.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from v2c_drake.labels import CATEGORY_NAMES

PAPER_MIN_CLUSTER_PIXELS = 200  # the paper's noise threshold ...
PAPER_RESOLUTION = (360, 480)  # ... at the paper's image size (H, W)


def wrap_half_pi(angle: float) -> float:
    """``angle`` (radians) wrapped into (-pi/2, pi/2], i.e. taken modulo pi."""
    wrapped = angle - math.pi * math.ceil((angle - math.pi / 2) / math.pi)
    return math.pi / 2 if wrapped <= -math.pi / 2 else wrapped


@dataclass(frozen=True)
class Grasp:
    """One grasp: a rotated rectangle in an image, with the category of the object under it.

    ``x``, ``y``: the rectangle's centre in pixels (x = column, y = row).
    ``theta``: radians in (-pi/2, pi/2], the direction of the side called ``width``, measured from
    the image's horizontal axis; positive theta rotates from +x (right) towards +y (down).
    ``width``: the length in pixels of the side along direction theta; ``height`` the other side.
    ``label``: category name (empty when unknown); ``score``: confidence in [0, 1].

    The gripper closes across the rectangle's SHORT side: the fingers move along
    ``closing_angle`` and must open at least ``opening_px``. The grasp generator (``Cluster.grasp``)
    gives rectangles with ``width >= height``, so there theta is the object's long axis and the
    closing angle is theta + pi/2 (wrapped).
    """

    x: float
    y: float
    theta: float
    width: float
    height: float
    label: str = ""
    score: float = 1.0

    @property
    def opening_px(self) -> float:
        """The gripper opening the grasp needs, in pixels: the short side."""
        return min(self.width, self.height)

    @property
    def closing_angle(self) -> float:
        """Direction (radians, in (-pi/2, pi/2]) of the short side: the way the fingers move."""
        if self.width <= self.height:
            return wrap_half_pi(self.theta)
        return wrap_half_pi(self.theta + math.pi / 2)

    def to_dict(self) -> dict:
        """Plain floats and a string, for JSON."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: dict) -> Grasp:
        return cls(
            x=float(d["x"]),
            y=float(d["y"]),
            theta=float(d["theta"]),
            width=float(d["width"]),
            height=float(d["height"]),
            label=str(d.get("label", "")),
            score=float(d.get("score", 1.0)),
        )


@dataclass(frozen=True)
class Cluster:
    """One 8-connected cluster of a mask and the grasp fitted to it.

    ``mask``: HxW bool, the cluster's pixels; ``pixels``: their count; ``box``: the axis-aligned
    bounding box (x0, y0, w, h) in pixels, top-left corner and size, as OpenCV reports it.
    """

    grasp: Grasp
    mask: np.ndarray
    pixels: int
    box: tuple[int, int, int, int]


def scaled_min_cluster_pixels(height: int, width: int) -> int:
    """The paper's noise threshold (200 pixels at 360x480) scaled by image area; at least 1."""
    ph, pw = PAPER_RESOLUTION
    return max(1, round(PAPER_MIN_CLUSTER_PIXELS * height * width / (ph * pw)))


def visible_objects(example) -> list[dict]:
    """The objects of a data set image (``data.gnet_dataset.Example``) that GNet can report:
    those with a ground-truth grasp and at least the noise threshold of visible pixels at the
    image's size (``scaled_min_cluster_pixels``)."""
    return example.objects_with(scaled_min_cluster_pixels(*example.rgb.shape[:2]))


AXIS_AREA_TOLERANCE = 0.10  # for ovals, a rectangle along the principal axis within 10% of the minimum area wins
OVAL_SOLIDITY = 0.95  # an oval is convex: its pixels fill at least this of their convex hull ...
OVAL_FILL = 0.88  # ... and under this of their minimum-area rectangle (ellipses 0.8-0.85, boxes over 1)


def _rect_to_grasp(points_xy: np.ndarray, label: str = "", score: float = 1.0) -> Grasp:
    """Minimum-area rectangle around the convex hull of pixel centres ``points_xy`` (N, 2), with
    near-ties broken by the pixels' principal axis.

    Near-ties (our change to the paper): when the pixels form an oval (``OVAL_SOLIDITY``,
    ``OVAL_FILL``) and the rectangle along their principal axis (the largest-variance direction
    of the pixel centres) is within ``AXIS_AREA_TOLERANCE`` of the minimum area, it is the one
    returned. Every rectangle around an ellipse with axes 1.3 : 1 is within 3.5% of the minimum
    area, and rasterising it moves the areas by a few per cent more, so the minimum-area
    direction of a kiwi or a lemon in a mask is decided by a few boundary pixels and can lie
    anywhere (a 36 x 29 px ellipse drawn at -35 degrees gets an axis-aligned minimum-area
    rectangle), while its principal axis is its long axis. Boxes keep their minimum-area rectangle, which their
    corners determine well, and so do irregular clusters, whose principal axis need not be a
    side (a blocky blob with a smear along it).

    The rectangle around pixel centres is 0 (sides at a slant) to 1 (sides along the pixel grid)
    pixels shorter than the outline the pixels were rasterised from, so half a pixel is added to
    each side length (error within +-0.5 px for a mask of pixels whose centres lie inside). The
    result has width >= height (theta along the long side). Conversion goes through the corner
    points, so it does not depend on OpenCV's (version-dependent) angle range.
    """
    points = points_xy.astype(np.float64)
    hull32 = cv2.convexHull(points_xy.astype(np.float32))  # (M, 1, 2), as OpenCV takes it
    (cx, cy), _, _ = rect = cv2.minAreaRect(hull32)
    corners = cv2.boxPoints(rect).astype(np.float64)  # (4, 2), consecutive corners
    e1, e2 = corners[1] - corners[0], corners[2] - corners[1]
    l1, l2 = float(np.hypot(*e1)), float(np.hypot(*e2))
    long_edge = e1 if l1 >= l2 else e2
    theta, long, short = math.atan2(long_edge[1], long_edge[0]), max(l1, l2), min(l1, l2)
    # hull and rectangle are polygons through pixel centres, whose areas the pixel count exceeds
    # by about half the perimeter
    oval = len(points) >= max(3.0, OVAL_SOLIDITY * cv2.contourArea(hull32)) and len(points) < OVAL_FILL * long * short
    if oval:
        hull = hull32.reshape(-1, 2).astype(np.float64)
        centred = points - points.mean(axis=0)
        axis = np.linalg.eigh(centred.T @ centred)[1][:, 1]  # unit vector of the largest variance
        across = np.array([-axis[1], axis[0]])
        u, v = hull @ axis, hull @ across  # the hull in the principal frame
        along_u, along_v = float(u.max() - u.min()), float(v.max() - v.min())
        if along_u * along_v <= (1 + AXIS_AREA_TOLERANCE) * long * short:
            cu, cv = (u.max() + u.min()) / 2, (v.max() + v.min()) / 2
            cx, cy = cu * axis + cv * across
            direction = axis if along_u >= along_v else across
            theta, long, short = math.atan2(direction[1], direction[0]), max(along_u, along_v), min(along_u, along_v)
    return Grasp(float(cx), float(cy), wrap_half_pi(theta), long + 0.5, short + 0.5, label, score)


def find_clusters(
    mask: np.ndarray, min_cluster_pixels: int = PAPER_MIN_CLUSTER_PIXELS, label: str = ""
) -> list[Cluster]:
    """8-connected clusters of ``mask`` (HxW, nonzero = object) with at least
    ``min_cluster_pixels`` pixels, each with its grasp, largest cluster first."""
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"mask must be HxW, got shape {mask.shape}")
    mask = mask != 0
    # connected components of the mask's bounding window only (objects are small in the image)
    rows_set, cols_set = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows_set.size == 0:
        return []
    r0, c0 = int(rows_set[0]), int(cols_set[0])
    window = mask[r0 : rows_set[-1] + 1, c0 : cols_set[-1] + 1]
    n, labels, stats, _ = cv2.connectedComponentsWithStats(window.astype(np.uint8), connectivity=8)
    clusters = []
    for i in range(1, n):
        x0, y0, w, h, area = (int(v) for v in stats[i])
        if area < min_cluster_pixels:
            continue
        in_window = labels[y0 : y0 + h, x0 : x0 + w] == i
        x0, y0 = x0 + c0, y0 + r0  # window -> image pixels
        cluster_mask = np.zeros(mask.shape, bool)
        cluster_mask[y0 : y0 + h, x0 : x0 + w] = in_window
        rows, cols = np.nonzero(in_window)
        points = np.column_stack([cols + x0, rows + y0])
        grasp = _rect_to_grasp(points, label=label)
        clusters.append(Cluster(grasp, cluster_mask, area, (x0, y0, w, h)))
    clusters.sort(key=lambda c: -c.pixels)
    return clusters


def find_clusters_by_label(
    labels: np.ndarray, min_cluster_pixels: int = PAPER_MIN_CLUSTER_PIXELS
) -> list[Cluster]:
    """Clusters of each category of a label image (HxW ints, 0 = background, class index =
    position in ``CATEGORY_NAMES`` + 1) taken separately, so that touching objects of different
    categories stay apart. Grasp labels are the category names; largest cluster first."""
    labels = np.asarray(labels)
    if labels.size and (labels.min() < 0 or labels.max() > len(CATEGORY_NAMES)):
        raise ValueError(f"class indices {labels.min()}..{labels.max()} out of range 0..{len(CATEGORY_NAMES)}")
    counts = np.bincount(labels.ravel().astype(np.int64), minlength=len(CATEGORY_NAMES) + 1)
    clusters = []
    for c in np.nonzero(counts[1:] >= min_cluster_pixels)[0] + 1:
        clusters += find_clusters(labels == c, min_cluster_pixels, CATEGORY_NAMES[c - 1])
    clusters.sort(key=lambda c: -c.pixels)
    return clusters


# ---------------------------------------------------------------------------------------------
# the rectangle metric (Cornell / Jacquard)


def rectangle_corners(g: Grasp) -> np.ndarray:
    """The four corners (4, 2) of the grasp rectangle in (x, y) pixels, in order around it."""
    c, s = math.cos(g.theta), math.sin(g.theta)
    u = np.array([c, s]) * g.width / 2  # half the side along theta
    v = np.array([-s, c]) * g.height / 2  # half the other side
    centre = np.array([g.x, g.y])
    return np.stack([centre + u + v, centre - u + v, centre - u - v, centre + u - v])


def rectangle_iou(a: Grasp, b: Grasp) -> float:
    """Intersection over union of two grasp rectangles (areas in pixels squared)."""
    area_a, area_b = a.width * a.height, b.width * b.height
    if area_a <= 0 or area_b <= 0:
        return 0.0
    inter, _ = cv2.intersectConvexConvex(
        rectangle_corners(a).astype(np.float32), rectangle_corners(b).astype(np.float32)
    )
    inter = max(0.0, float(inter))
    return inter / (area_a + area_b - inter)


def angle_difference(a: float, b: float) -> float:
    """|a - b| for undirected angles (radians, modulo pi), in [0, pi/2]."""
    d = (a - b) % math.pi
    return min(d, math.pi - d)


def rectangle_matches(
    pred: Grasp,
    truth: Grasp,
    iou_threshold: float = 0.25,
    angle_threshold: float = math.radians(30),
) -> bool:
    """The rectangle metric: IoU above ``iou_threshold`` and closing angles within
    ``angle_threshold`` radians of each other, modulo pi."""
    return (
        angle_difference(pred.closing_angle, truth.closing_angle) <= angle_threshold
        and rectangle_iou(pred, truth) > iou_threshold
    )


def grasps_from_instance_image(
    instances: np.ndarray, categories: dict[int, str], min_cluster_pixels: int = 1
) -> dict[int, Grasp]:
    """Ground-truth grasps: for each object instance in an instance image, the minimum-area
    rectangle of its largest visible cluster, labelled with its category.

    ``instances`` is (H, W) integer, each pixel the id of the object seen there (a Drake label
    image, whose labels are the plant's body indices); ``categories`` maps the ids of interest to
    category names (other ids, e.g. the table or the robot, are ignored). Returns id -> Grasp for
    the instances that are visible with at least ``min_cluster_pixels`` pixels.
    """
    grasps = {}
    for instance_id, name in categories.items():
        clusters = find_clusters(instances == instance_id, min_cluster_pixels, label=name)
        if clusters:
            grasps[instance_id] = clusters[0].grasp
    return grasps


def merge_touching_pieces(labelled: list[tuple[Cluster, str, float]], min_cluster_pixels: int
                          ) -> list[tuple[Cluster, str, float]]:
    """Clusters split per category that touch (8-connected) and that the classifier gives the
    same label are pieces of one object, whose pixels the segmentation split between two
    categories: each such group becomes one cluster (its union, the grasp fitted again) with
    the label and the highest score of its pieces. ``labelled``: (cluster, label, score);
    returned largest cluster first."""
    n = len(labelled)
    group = list(range(n))

    def root(i: int) -> int:
        while group[i] != i:
            group[i] = group[group[i]]
            i = group[i]
        return i

    kernel = np.ones((3, 3), np.uint8)
    grown = [cv2.dilate(c.mask.astype(np.uint8), kernel) > 0 for c, _, _ in labelled]
    for i in range(n):
        for j in range(i + 1, n):
            if labelled[i][1] == labelled[j][1] and (grown[i] & labelled[j][0].mask).any():
                group[root(j)] = root(i)
    members: dict[int, list[int]] = {}
    for i in range(n):
        members.setdefault(root(i), []).append(i)
    merged = []
    for parts in members.values():
        if len(parts) == 1:
            merged.append(labelled[parts[0]])
            continue
        union = np.any([labelled[i][0].mask for i in parts], axis=0)
        whole = find_clusters(union, min_cluster_pixels)[0]  # the pieces touch: one cluster
        merged.append((whole, labelled[parts[0]][1], max(labelled[i][2] for i in parts)))
    merged.sort(key=lambda item: -item[0].pixels)
    return merged
