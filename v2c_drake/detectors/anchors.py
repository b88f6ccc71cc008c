"""Reference rectangles (anchors) shared by Hybrid Grasp (``hybrid``) and Multi-Object Grasp
(``multiobject``): the grid of anchors, matching ground truth to them, the offset encoding and
rectangle non-maximum suppression.

Both detectors follow Faster R-CNN's anchors (Ren, He, Girshick and Sun, "Faster R-CNN: towards
real-time object detection with region proposal networks", NeurIPS 2015): axis-aligned reference
rectangles of a few sizes and aspect ratios at every cell of a stride-16 feature map, from which
the network regresses the grasp rectangle *turned upright* (its ``upright`` box: the same centre
and side lengths at theta = 0), while the orientation is a class over ``bins`` discretised
angles (``angle_bin``). Guo et al. (2017) call the anchors reference rectangles; Chu, Xu and
Vela (2018) anchors of their grasp proposal network.

Frames and units. Everything here is in *network-input pixels*: x the column, y the row, origin
at the top-left pixel's centre, +x right, +y down, as in ``gnet.grasp`` but at the resolution the
network runs at. ``to_input_pixels`` and ``to_image_pixels`` convert from and to the full-size
image, ``scale`` (``image_scale``) full-image pixels per input pixel apart. Tensors:

- a *box* (..., 4) is (cx, cy, w, h): an axis-aligned rectangle, centre and side lengths;
- a *rect* (..., 5) is (cx, cy, w, h, theta): a ``Grasp``'s rectangle, ``w`` the side along
  theta (radians in (-pi/2, pi/2], positive from +x towards +y), ``h`` the other.

Feature-map cells: convolutions padded to keep ceil(n / stride) outputs (every stride-2 layer
maps n to ceil(n / 2)) put the centre of cell (i, j) of a stride-s map on input pixel (s*j, s*i),
which is where its anchors are centred.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from v2c_drake.gnet.grasp import Grasp

BOX_DELTA_CLAMP = math.log(1000.0 / 16)  # Faster R-CNN's cap on dw, dh: at most 62x the anchor


def feature_size(size: tuple[int, int], halvings: int = 4) -> tuple[int, int]:
    """(h, w) of the feature map after ``halvings`` stride-2 layers from an input of ``size``
    (h, w): each maps n to ceil(n / 2)."""
    h, w = size
    for _ in range(halvings):
        h, w = (h + 1) // 2, (w + 1) // 2
    return h, w


def anchor_grid(grid: tuple[int, int], stride: int, sizes: Sequence[float],
                aspect_ratios: Sequence[float]) -> torch.Tensor:
    """Anchor boxes (h*w*k, 4) of a feature map of ``grid`` (h, w) cells at ``stride`` input
    pixels, in input pixels, k = len(sizes) * len(aspect_ratios) per cell.

    Cell (i, j) is centred on (stride*j, stride*i). An anchor of size s and aspect ratio r
    (width / height) is s*sqrt(r) wide and s/sqrt(r) high (area s**2). Order: cells row by row,
    then sizes, then ratios, the anchor index fastest: the order of a head's (B, k*C, h, w)
    output seen as (B, h, w, k, C) (``per_anchor``).
    """
    h, w = grid
    shapes = torch.tensor([(s * math.sqrt(r), s / math.sqrt(r)) for s in sizes for r in aspect_ratios],
                          dtype=torch.float32)  # (k, 2)
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32) * stride,
                            torch.arange(w, dtype=torch.float32) * stride, indexing="ij")
    centres = torch.stack([xs, ys], dim=-1).reshape(-1, 1, 2).expand(-1, len(shapes), 2)  # (h*w, k, 2)
    return torch.cat([centres, shapes.expand(h * w, -1, -1)], dim=-1).reshape(-1, 4)


def per_anchor(head_output: torch.Tensor, channels: int) -> torch.Tensor:
    """A head's (B, k*C, h, w) output -> (B, h*w*k, C), rows in ``anchor_grid``'s order
    (output channel a*C + c is value c of anchor a)."""
    b, kc, h, w = head_output.shape
    return head_output.view(b, kc // channels, channels, h, w).permute(0, 3, 4, 1, 2).reshape(b, h * w * (kc // channels), channels)


# ---------------------------------------------------------------------------------------------
# frames: Grasps in full-image pixels <-> rect tensors in network-input pixels


def image_scale(image_size: tuple[int, int], input_size: tuple[int, int]) -> float:
    """Full-image pixels per network-input pixel from (H, W) to (h, w); ValueError when the
    resize does not keep the aspect ratio (within 1%), which a rotated rectangle cannot follow."""
    sy, sx = image_size[0] / input_size[0], image_size[1] / input_size[1]
    if abs(sy - sx) > 0.01 * max(sx, sy):
        raise ValueError(f"resizing {tuple(image_size)} to {tuple(input_size)} changes the aspect ratio")
    return sx


def to_input_pixels(rects: torch.Tensor, scale: float) -> torch.Tensor:
    """Rects (..., 5) in full-image pixels -> network-input pixels (pixel centres map as
    x_in = (x + 0.5) / scale - 0.5; sides divide by ``scale``; theta is unchanged)."""
    xy = (rects[..., :2] + 0.5) / scale - 0.5
    return torch.cat([xy, rects[..., 2:4] / scale, rects[..., 4:]], dim=-1)


def to_image_pixels(rects: torch.Tensor, scale: float) -> torch.Tensor:
    """Inverse of ``to_input_pixels``."""
    xy = (rects[..., :2] + 0.5) * scale - 0.5
    return torch.cat([xy, rects[..., 2:4] * scale, rects[..., 4:]], dim=-1)


def grasps_to_rects(grasps: Sequence[Grasp], scale: float = 1.0) -> torch.Tensor:
    """Grasps (full-image pixels) -> rects (N, 5) float32 in input pixels, ``scale`` full-image
    pixels per input pixel."""
    rects = torch.tensor([[g.x, g.y, g.width, g.height, g.theta] for g in grasps],
                         dtype=torch.float32).reshape(-1, 5)
    return to_input_pixels(rects, scale)


def rects_to_grasps(rects: torch.Tensor, scores: torch.Tensor, scale: float = 1.0) -> list[Grasp]:
    """Rects (N, 5) in input pixels with their scores (N,) -> Grasps in full-image pixels
    (label empty: these detectors know no categories), in the given order."""
    full = to_image_pixels(rects.detach().double().cpu(), scale).tolist()
    return [Grasp(x, y, theta, w, h, "", float(s)) for (x, y, w, h, theta), s in zip(full, scores.tolist())]


def upright(rects: torch.Tensor) -> torch.Tensor:
    """Rects (..., 5) -> their upright boxes (..., 4): the same centre and sides, theta = 0."""
    return rects[..., :4]


# ---------------------------------------------------------------------------------------------
# orientation classes


def angle_bin(theta: torch.Tensor, bins: int) -> torch.Tensor:
    """Orientation class (long, 0..bins-1) of angles ``theta`` (radians): class k is the angles
    within half a bin, pi / (2 * bins), of k * pi / bins modulo pi (class 0 is theta = 0)."""
    return torch.round(theta * (bins / math.pi)).long().remainder(bins)


def bin_angle(k: torch.Tensor, bins: int) -> torch.Tensor:
    """The angle (radians, in (-pi/2, pi/2]) at the centre of orientation class ``k``."""
    angle = k.double() * (math.pi / bins)
    return torch.where(angle > math.pi / 2 + 1e-9, angle - math.pi, angle).float()


# ---------------------------------------------------------------------------------------------
# overlaps


def box_corners(boxes: torch.Tensor) -> torch.Tensor:
    """Boxes (..., 4) (cx, cy, w, h) -> (..., 4) (x0, y0, x1, y1)."""
    half = boxes[..., 2:] / 2
    return torch.cat([boxes[..., :2] - half, boxes[..., :2] + half], dim=-1)


def clip_boxes(boxes: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Boxes (..., 4) cut to the image of ``size`` (h, w) input pixels, whose pixels span
    [-0.5, w - 0.5] x [-0.5, h - 0.5]."""
    h, w = size
    x0, y0, x1, y1 = box_corners(boxes).unbind(-1)
    x0, x1 = x0.clamp(-0.5, w - 0.5), x1.clamp(-0.5, w - 0.5)
    y0, y1 = y0.clamp(-0.5, h - 0.5), y1.clamp(-0.5, h - 0.5)
    return torch.stack([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0], dim=-1)


def box_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Intersection over union (N, M) of axis-aligned boxes a (N, 4) and b (M, 4)."""
    ca, cb = box_corners(a)[:, None], box_corners(b)[None]  # (N, 1, 4), (1, M, 4)
    lo, hi = torch.maximum(ca[..., :2], cb[..., :2]), torch.minimum(ca[..., 2:], cb[..., 2:])
    inter = (hi - lo).clamp(min=0).prod(-1)  # (N, M)
    union = a[:, None, 2:].prod(-1) + b[None, :, 2:].prod(-1) - inter
    return torch.where(union > 0, inter / union.clamp(min=1e-12), torch.zeros_like(inter))


def rect_corners(rects: torch.Tensor) -> torch.Tensor:
    """Rects (..., 5) -> corners (..., 4, 2) in (x, y), in order around the rectangle (the order
    of ``gnet.grasp.rectangle_corners``)."""
    c, s = torch.cos(rects[..., 4]), torch.sin(rects[..., 4])
    u = torch.stack([c, s], -1) * rects[..., 2:3] / 2  # half the side along theta
    v = torch.stack([-s, c], -1) * rects[..., 3:4] / 2  # half the other side
    centre = rects[..., :2]
    return torch.stack([centre + u + v, centre - u + v, centre - u - v, centre + u - v], dim=-2)


def _cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _inside(points: torch.Tensor, rects: torch.Tensor, tolerance: float = 1e-6) -> torch.Tensor:
    """points (..., P, 2) within rects (..., 5) (closed, ``tolerance`` pixels) -> (..., P) bool."""
    d = points - rects[..., None, :2]
    c, s = torch.cos(rects[..., None, 4]), torch.sin(rects[..., None, 4])
    along, across = d[..., 0] * c + d[..., 1] * s, -d[..., 0] * s + d[..., 1] * c
    return ((along.abs() <= rects[..., None, 2] / 2 + tolerance)
            & (across.abs() <= rects[..., None, 3] / 2 + tolerance))


def rect_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Intersection over union (N, M) of rotated rectangles a (N, 5) and b (M, 5): the
    vectorised ``gnet.grasp.rectangle_iou``. Only pairs whose circumscribed circles meet are
    intersected (``_pair_intersection``); the others are 0."""
    a, b = a.double(), b.double()
    radius_a, radius_b = a[:, 2:4].norm(dim=-1) / 2, b[:, 2:4].norm(dim=-1) / 2
    near = torch.cdist(a[:, :2], b[:, :2]) <= radius_a[:, None] + radius_b[None]  # (N, M)
    ia, ib = torch.nonzero(near, as_tuple=True)
    inter = torch.zeros(len(a), len(b), dtype=torch.float64)
    inter[ia, ib] = _pair_intersection(a[ia], b[ib])
    area_a, area_b = (a[:, 2] * a[:, 3])[:, None], (b[:, 2] * b[:, 3])[None]
    union = area_a + area_b - inter
    iou = torch.where((area_a > 0) & (area_b > 0), inter / union.clamp(min=1e-12), torch.zeros_like(inter))
    return iou.float()


def _pair_intersection(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Intersection areas (P,) of rotated rectangles a[p] and b[p] (both (P, 5), float64).

    The intersection of two convex quadrilaterals is the convex polygon whose vertices are the
    corners of each inside the other and the crossings of their edges (at most 24 candidates);
    its area is the shoelace sum over the candidates that qualify, sorted by angle around their
    mean (the others are replaced by the first, adding zero-area edges).
    """
    ca, cb = rect_corners(a), rect_corners(b)  # (P, 4, 2)
    da, db = ca.roll(-1, dims=-2) - ca, cb.roll(-1, dims=-2) - cb  # edge vectors
    # edge i of a against edge j of b: ca_i + t da_i = cb_j + u db_j, t, u in [0, 1]
    pa, va = ca[:, :, None], da[:, :, None]  # (P, 4, 1, 2)
    pb, vb = cb[:, None], db[:, None]  # (P, 1, 4, 2)
    denom = _cross(va, vb)  # (P, 4, 4)
    parallel = denom.abs() <= 1e-12
    safe = torch.where(parallel, torch.ones_like(denom), denom)
    t, u = _cross(pb - pa, vb) / safe, _cross(pb - pa, va) / safe
    crossing = ~parallel & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    crossings = (pa + t[..., None] * va).reshape(-1, 16, 2)
    points = torch.cat([ca, cb, crossings], dim=1)  # (P, 24, 2)
    valid = torch.cat([_inside(ca, b), _inside(cb, a), crossing.reshape(-1, 16)], dim=1)  # (P, 24)
    weight = valid.double()[..., None]
    mean = (points * weight).sum(1, keepdim=True) / weight.sum(1, keepdim=True).clamp(min=1)
    angle = torch.atan2(points[..., 1] - mean[..., 1], points[..., 0] - mean[..., 0])
    order = torch.where(valid, angle, torch.full_like(angle, 10.0)).argsort(dim=1)  # invalid last
    points = points.gather(1, order[..., None].expand(-1, -1, 2))
    valid = valid.gather(1, order)
    points = torch.where(valid[..., None], points, points[:, :1])
    return 0.5 * _cross(points, points.roll(-1, dims=1)).sum(-1).abs()


def nms(rects: torch.Tensor, scores: torch.Tensor, iou_threshold: float, max_keep: int | None = None
        ) -> torch.Tensor:
    """Greedy non-maximum suppression: indices (K,) of the kept rows of ``rects``, highest score
    first, K <= ``max_keep`` (None: no limit). Each kept rectangle suppresses the lower-scored
    ones overlapping it by more than ``iou_threshold``. ``rects``: (N, 5) rotated rects
    (``rect_iou``) or (N, 4) axis-aligned boxes (``box_iou``). Overlaps are computed between
    each kept rectangle and those still in the running only."""
    order = scores.argsort(descending=True)
    rects = rects[order]
    iou = rect_iou if rects.shape[-1] == 5 else box_iou
    remaining, keep = torch.arange(len(order)), []
    while len(remaining) and (max_keep is None or len(keep) < max_keep):
        best, rest = remaining[0], remaining[1:]
        keep.append(best)
        remaining = rest[iou(rects[best : best + 1], rects[rest])[0] <= iou_threshold]
    return order[torch.stack(keep)] if keep else order[:0]


# ---------------------------------------------------------------------------------------------
# matching and offsets


def match_anchors(anchors: torch.Tensor, boxes: torch.Tensor, positive_iou: float,
                  negative_iou: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Faster R-CNN's assignment of ground-truth boxes (G, 4) to anchors (A, 4), by IoU.

    Returns labels (A,) long, 1 = positive (IoU >= ``positive_iou`` with some box, or the anchor
    of highest IoU, ties included, of some box it overlaps), 0 = negative (IoU under
    ``negative_iou`` with every box), -1 = neither (left out of the loss), and the index (A,) of
    each anchor's box (its best; the box it is best for when that made it positive; 0 for
    negatives). With no boxes every anchor is negative.
    """
    if len(boxes) == 0:
        return torch.zeros(len(anchors), dtype=torch.long), torch.zeros(len(anchors), dtype=torch.long)
    iou = box_iou(anchors, boxes)  # (A, G)
    best, index = iou.max(dim=1)
    labels = torch.full((len(anchors),), -1, dtype=torch.long)
    labels[best < negative_iou] = 0
    labels[best >= positive_iou] = 1
    per_box = iou.max(dim=0).values  # (G,)
    anchor_ids, box_ids = torch.nonzero((iou == per_box[None]) & (per_box[None] > 0), as_tuple=True)
    labels[anchor_ids] = 1
    index[anchor_ids] = box_ids
    return labels, index


def sample_anchors(labels: torch.Tensor, count: int, positive_fraction: float,
                   generator: torch.Generator | list[torch.Generator] | None = None) -> torch.Tensor:
    """Labels (B, A) with a random minibatch of at most ``count`` anchors per image kept, at
    most ``positive_fraction`` of them positive and the rest negatives; the others become -1.
    ``generator``: one for the whole batch, or one per image (B of them: each image's draw then
    depends on its own generator only, wherever in a batch it is)."""
    generators = generator if isinstance(generator, list) else [generator] * len(labels)
    if len(generators) != len(labels):
        raise ValueError(f"{len(generators)} generators for {len(labels)} images")
    out = torch.full_like(labels, -1)
    for row, labels_b, generator in zip(out, labels, generators):
        positives = torch.nonzero(labels_b == 1).flatten()
        negatives = torch.nonzero(labels_b == 0).flatten()
        n_pos = min(len(positives), int(count * positive_fraction))
        n_neg = min(len(negatives), count - n_pos)
        row[positives[torch.randperm(len(positives), generator=generator)[:n_pos]]] = 1
        row[negatives[torch.randperm(len(negatives), generator=generator)[:n_neg]]] = 0
    return out


def encode(anchors: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Offsets (..., 4) of boxes from anchors (both (..., 4)): dx = (x - xa) / wa,
    dy = (y - ya) / ha, dw = log(w / wa), dh = log(h / ha)."""
    return torch.cat([(boxes[..., :2] - anchors[..., :2]) / anchors[..., 2:],
                      torch.log(boxes[..., 2:] / anchors[..., 2:])], dim=-1)


def decode(anchors: torch.Tensor, deltas: torch.Tensor) -> torch.Tensor:
    """Inverse of ``encode``: boxes (..., 4) from anchors and offsets (dw, dh capped at
    ``BOX_DELTA_CLAMP``)."""
    return torch.cat([anchors[..., :2] + deltas[..., :2] * anchors[..., 2:],
                      anchors[..., 2:] * torch.exp(deltas[..., 2:].clamp(max=BOX_DELTA_CLAMP))], dim=-1)


def anchor_targets(anchors: torch.Tensor, rects: torch.Tensor, positive_iou: float, negative_iou: float,
                   bins: int) -> dict[str, torch.Tensor]:
    """Per-anchor targets from ground-truth rects (G, 5), matched by their upright boxes:
    "labels" (A,) long 1 / 0 / -1 (``match_anchors``), "angles" (A,) long, the orientation class
    of each anchor's rect (``angle_bin``), and "deltas" (A, 4), ``encode`` of its upright box
    from the anchor; angles and deltas are 0 where the label is not 1."""
    boxes = upright(rects)
    labels, index = match_anchors(anchors, boxes, positive_iou, negative_iou)
    positive = labels == 1
    angles = torch.zeros(len(anchors), dtype=torch.long)
    deltas = torch.zeros(len(anchors), 4)
    if positive.any():
        angles[positive] = angle_bin(rects[index[positive], 4], bins)
        deltas[positive] = encode(anchors[positive], boxes[index[positive]])
    return {"labels": labels, "angles": angles, "deltas": deltas}
