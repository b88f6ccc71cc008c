"""Multi-Object Grasp (Chu, Xu and Vela, "Real-world multiobject, multigrasp detection", IEEE
Robotics and Automation Letters 3(4), 2018): a two-stage grasp detector, one of the competitors
in the paper's grasp comparison.

- RG-D input (B, 3, h, w): red and green / 255 and, in place of blue, the depth channel, here
  GNet's height map (``gnet.model.preprocess`` with input "rgbd", channels R, G, D), at
  ``MultiObjectConfig.resolution``.
- Backbone: ResNet-50's conv1 to conv4_x (He, Zhang, Ren and Sun, "Deep residual learning for
  image recognition", CVPR 2016): conv1 7x7 / 2, max pool 3x3 / 2, bottleneck stages conv2_x
  (stride 1), conv3_x and conv4_x (stride 2 each), batch norm throughout:
  (B, 4 * widths[2], ceil(h/16), ceil(w/16)), stride 16.
- Stage 1, grasp proposals (Faster R-CNN's region proposal network): a 3x3 convolution
  (``rpn_width``, ReLU) and two sibling 1x1 convolutions giving, per anchor
  (``anchors.anchor_grid``, axis-aligned), a graspability ("objectness") logit and the offsets
  of a grasp rectangle's upright box (``anchors.encode``). The best ``rpn_pre_nms`` decoded
  boxes, clipped to the image, go through box NMS at ``rpn_nms_iou``; the best
  ``proposals_train`` / ``proposals_test`` of them are the proposals.
- Stage 2, grasp orientation and rectangle: each proposal's features are pooled to
  ``pool_size`` x ``pool_size`` from the conv4_x map (``roi_align``, bilinear RoI align in plain
  torch), go through conv5_x (its first block at stride 2) and global average pooling, then two
  fully connected layers: ``angle_bins`` + 1 = 20 class logits (class 0 "not graspable", class
  k + 1 the orientation class k of ``anchors.angle_bin``, k * 180 / 19 degrees) and the
  offsets of the rectangle's upright box from the proposal, divided by ``ROI_BOX_STD``
  (class-agnostic).
- Loss (``MultiObjectGrasp.loss``): stage 1, binary cross entropy over a sampled minibatch of
  anchors + smooth-L1 (beta 1/9) of the positives' offsets; stage 2, on a sample of the
  proposals plus the ground-truth boxes (positives at IoU >= ``roi_fg_iou`` with an upright
  ground-truth box, the rest class 0), 20-class cross entropy + smooth-L1 (beta 1) of the
  positives' offsets. Each term weighted 1.
- Decoding (``decode``): the paper's null-hypothesis competition, a proposal is a grasp when
  its most likely orientation class beats "not graspable"; its rectangle is the regressed
  upright box turned to that class's angle, scored by the class's probability; rotated NMS
  at ``nms_iou`` leaves at most ``max_detections``, best first: many grasps per image.

Coordinates are network-input pixels inside (see ``anchors``); ``detect`` returns ``Grasp``s at
the full image's pixels. The default config is slim (it trains on 2 CPU cores);
``MULTIOBJECT_PAPER`` has ResNet-50's widths and depths and the 512-wide proposal layer.

Training: from scratch, from random weights (the paper's ResNet-50 starts from ImageNet's,
which cannot be had here), by `v2c train detector --detector multiobject` (``detectors.train``,
recipe ``configs/multiobject.yaml``). Class-agnostic: in the arm trials and the evaluation each
object is located by its true mask (``detectors.localisation``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from v2c_drake.detectors import anchors as A
from v2c_drake.detectors.layers import EXPANSION, Bottleneck
from v2c_drake.detectors.loss_terms import LossTerm
from v2c_drake.gnet.grasp import Grasp, visible_objects
from v2c_drake.gnet.model import preprocess
from v2c_drake.kit.devices import cpu_interface
from v2c_drake.kit.weights import load_weights, save_weights

if TYPE_CHECKING:
    from v2c_drake.data.gnet_dataset import Example

STRIDE = 16  # input pixels per conv4_x cell
ROI_BOX_STD = torch.tensor([0.1, 0.1, 0.2, 0.2])  # Faster R-CNN's scaling of stage-2 offsets
TRAIN_HINT = "train one with `v2c train detector --detector multiobject --data DIR --out FILE`"


@dataclass(frozen=True)
class MultiObjectConfig:
    stem: int = 16  # conv1's channels; slim default
    widths: tuple[int, int, int] = (16, 32, 64)  # bottleneck widths of conv2_x..conv4_x (outputs 4x)
    blocks: tuple[int, int, int] = (1, 1, 1)  # bottleneck blocks of conv2_x..conv4_x
    head_width: int = 64  # conv5_x's bottleneck width (output 4x)
    head_blocks: int = 1  # conv5_x's blocks
    rpn_width: int = 64  # the proposal network's 3x3 layer
    anchor_sizes: tuple[float, ...] = (16.0, 32.0, 64.0)  # sqrt(area) of the anchors, input px
    aspect_ratios: tuple[float, ...] = (0.5, 1.0, 2.0)  # their width / height
    angle_bins: int = 19  # orientation classes (the paper's R = 19), plus "not graspable"
    resolution: tuple[int, int] | None = (180, 240)  # (h, w) the network runs at; None: image size
    pool_size: int = 7  # RoI align output, cells a side
    rpn_positive_iou: float = 0.5  # an anchor is positive at this IoU with an upright box ...
    rpn_negative_iou: float = 0.3  # ... negative under this with all of them
    rpn_anchors_per_image: int = 256  # stage 1's minibatch of anchors per image ...
    rpn_positive_fraction: float = 0.5  # ... at most this share of them positive
    rpn_pre_nms: int = 600  # proposals: the best this many decoded anchors ...
    rpn_nms_iou: float = 0.7  # ... box NMS at this IoU ...
    proposals_train: int = 128  # ... keep this many when training ...
    proposals_test: int = 64  # ... and this many when detecting
    roi_fg_iou: float = 0.5  # a proposal takes a rectangle's orientation class at this IoU
    rois_per_image: int = 64  # stage 2's minibatch of proposals per image ...
    roi_positive_fraction: float = 0.25  # ... at most this share of them graspable
    nms_iou: float = 0.3  # decoding: rotated NMS at this IoU ...
    max_detections: int = 50  # ... at most this many grasps
    max_grasps: int = 32  # ground-truth rectangles per image the targets hold (padded)

    def __post_init__(self):
        if len(self.widths) != 3 or len(self.blocks) != 3 or min(self.blocks) < 1 or self.head_blocks < 1:
            raise ValueError(f"widths {self.widths} and blocks {self.blocks} (each >= 1) are conv2_x..conv4_x's, "
                             f"head_blocks {self.head_blocks} >= 1")
        if not 0 <= self.rpn_negative_iou <= self.rpn_positive_iou <= 1:
            raise ValueError(f"need 0 <= rpn_negative_iou <= rpn_positive_iou <= 1, "
                             f"got {self.rpn_negative_iou}, {self.rpn_positive_iou}")
        if self.angle_bins < 2:
            raise ValueError(f"angle_bins {self.angle_bins} must be at least 2")
        if self.resolution is not None:
            object.__setattr__(self, "resolution", tuple(int(v) for v in self.resolution))

    @property
    def anchors_per_cell(self) -> int:
        return len(self.anchor_sizes) * len(self.aspect_ratios)

    @classmethod
    def from_dict(cls, d: dict) -> MultiObjectConfig:
        """Inverse of ``dataclasses.asdict`` (lists back to tuples); unknown keys raise TypeError."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


# ResNet-50 (conv1 64, conv2_x..conv5_x of 3, 4, 6, 3 bottlenecks 64..512 wide) and the 512-wide
# proposal layer of Faster R-CNN (for a GPU).
MULTIOBJECT_PAPER = MultiObjectConfig(stem=64, widths=(64, 128, 256), blocks=(3, 4, 6), head_width=512,
                                      head_blocks=3, rpn_width=512)


def stage(c_in: int, width: int, blocks: int, stride: int) -> nn.Sequential:
    """``blocks`` bottlenecks, the first at ``stride``."""
    return nn.Sequential(*[Bottleneck(c_in if i == 0 else EXPANSION * width, width, stride if i == 0 else 1)
                           for i in range(blocks)])


def roi_align(features: torch.Tensor, rois: torch.Tensor, batch_index: torch.Tensor, stride: int,
              size: int, sampling: int = 2) -> torch.Tensor:
    """Bilinear RoI align: features (B, C, H, W) of a stride-``stride`` map, boxes ``rois``
    (R, 4) in input pixels of images ``batch_index`` (R,) -> (R, C, size, size).

    Each output cell averages ``sampling`` x ``sampling`` bilinear samples spread evenly over
    its part of the box; feature cell (i, j) is centred on input pixel (stride*j, stride*i)
    (``anchors``), and samples past the outermost centres take the border's value.
    """
    B, C, H, W = features.shape
    n = size * sampling
    steps = (torch.arange(n, dtype=features.dtype, device=features.device) + 0.5) / n  # (n,) fractions of the box
    x0, y0, x1, y1 = (A.box_corners(rois) / stride).unbind(-1)  # feature-cell coordinates
    gx = (x0[:, None] + steps * (x1 - x0)[:, None]) / max(W - 1, 1) * 2 - 1  # (R, n), align_corners
    gy = (y0[:, None] + steps * (y1 - y0)[:, None]) / max(H - 1, 1) * 2 - 1
    out = features.new_zeros(len(rois), C, size, size)
    for b in batch_index.unique().tolist():
        sel = torch.nonzero(batch_index == b).flatten()
        r = len(sel)
        grid = torch.stack([gx[sel][:, None, :].expand(r, n, n), gy[sel][:, :, None].expand(r, n, n)], dim=-1)
        sampled = F.grid_sample(features[b : b + 1], grid.reshape(1, r * n, n, 2), mode="bilinear",
                                padding_mode="border", align_corners=True)  # (1, C, r*n, n)
        out[sel] = F.avg_pool2d(sampled.view(C, r, n, n).transpose(0, 1), sampling)  # (r, C, size, size)
    return out


def anchors_for(config: MultiObjectConfig, size: tuple[int, int]) -> torch.Tensor:
    """The anchors (A, 4) of an input of ``size`` (h, w), input pixels."""
    return A.anchor_grid(A.feature_size(size), STRIDE, config.anchor_sizes, config.aspect_ratios)


def input_size(config: MultiObjectConfig, image_size: tuple[int, int]) -> tuple[int, int]:
    """(h, w) the network sees for a full image of ``image_size`` (H, W)."""
    return tuple(image_size) if config.resolution is None else config.resolution


def rgd_input(rgb: np.ndarray, depth: np.ndarray, size: tuple[int, int]) -> torch.Tensor:
    """The network input (3, h, w): ``preprocess``'s R, G and height-map channels (depth in
    place of blue). rgb HxWx3 uint8, depth HxW float32 metres (0 = hole)."""
    return preprocess(rgb, depth, input="rgbd", resolution=size)[[0, 1, 3]]


def targets(rects: torch.Tensor, size: tuple[int, int], config: MultiObjectConfig) -> dict[str, torch.Tensor]:
    """Training targets of one input image of ``size`` (h, w) from its ground-truth grasp rects
    (G, 5) in input pixels (``anchors.grasps_to_rects``): stage 1's "rpn_labels" (A,) long
    1 / 0 / -1 and "rpn_deltas" (A, 4) (``anchors.anchor_targets``), and for stage 2, whose
    targets depend on the proposals, the rects themselves padded to ``max_grasps``: "rects"
    (max_grasps, 5) and "valid" (max_grasps,) bool. ValueError for more than max_grasps rects."""
    if len(rects) > config.max_grasps:
        raise ValueError(f"{len(rects)} ground-truth grasps exceed max_grasps {config.max_grasps}")
    rpn = A.anchor_targets(anchors_for(config, size), rects, config.rpn_positive_iou, config.rpn_negative_iou,
                           config.angle_bins)
    padded = torch.zeros(config.max_grasps, 5)
    padded[: len(rects)] = rects
    valid = torch.arange(config.max_grasps) < len(rects)
    return {"rpn_labels": rpn["labels"], "rpn_deltas": rpn["deltas"], "rects": padded, "valid": valid}


def training_pair(example: Example, config: MultiObjectConfig) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """A GNet data-set image (``data.gnet_dataset.Example``) -> (network input (3, h, w),
    ``targets`` from its visible objects' ground-truth grasps). Fixed shapes per resolution, so
    torch's DataLoader batches pairs with its default collate into ``MultiObjectGrasp.loss``'s
    arguments."""
    image_size = example.rgb.shape[:2]
    size = input_size(config, image_size)
    grasps = [Grasp.from_dict(o["grasp"]) for o in visible_objects(example)]
    rects = A.grasps_to_rects(grasps, A.image_scale(image_size, size))
    return rgd_input(example.rgb, example.depth, size), targets(rects, size, config)


def proposals(anchors: torch.Tensor, objectness: torch.Tensor, deltas: torch.Tensor, size: tuple[int, int],
              count: int, config: MultiObjectConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Stage 1's proposals for one image: boxes (P, 4) in input pixels and their graspability
    (P,), best first, P <= ``count``. ``anchors`` (A, 4), ``objectness`` (A,) logits, ``deltas``
    (A, 4); ``size`` (h, w) the input's. Boxes under a pixel a side are dropped."""
    top = objectness.argsort(descending=True)[: config.rpn_pre_nms]
    boxes = A.clip_boxes(A.decode(anchors[top], deltas[top]), size)
    scores = objectness[top]
    big = (boxes[:, 2] >= 1) & (boxes[:, 3] >= 1)
    boxes, scores = boxes[big], scores[big]
    keep = A.nms(boxes, scores, config.rpn_nms_iou, count)
    return boxes[keep], torch.sigmoid(scores[keep])


def roi_targets(rois: torch.Tensor, rects: torch.Tensor, config: MultiObjectConfig
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Stage 2's targets for boxes ``rois`` (P, 4) of an image with ground-truth rects (G, 5):
    classes (P,) long, the orientation class + 1 of the rect whose upright box a roi overlaps
    most when that IoU is >= ``roi_fg_iou``, else 0 ("not graspable"); and offsets (P, 4) of
    that upright box from the roi, divided by ``ROI_BOX_STD`` (0 for class 0)."""
    classes = torch.zeros(len(rois), dtype=torch.long)
    deltas = torch.zeros(len(rois), 4)
    if len(rects) == 0:
        return classes, deltas
    boxes = A.upright(rects)
    best, index = A.box_iou(rois, boxes).max(dim=1)
    fg = best >= config.roi_fg_iou
    classes[fg] = A.angle_bin(rects[index[fg], 4], config.angle_bins) + 1
    deltas[fg] = A.encode(rois[fg], boxes[index[fg]]) / ROI_BOX_STD
    return classes, deltas


def decode(rois: torch.Tensor, class_logits: torch.Tensor, deltas: torch.Tensor, config: MultiObjectConfig
           ) -> tuple[torch.Tensor, torch.Tensor]:
    """One image's stage-2 outputs -> detected rects (K, 5) in input pixels and their scores
    (K,), best first. ``rois`` (P, 4) proposals; ``class_logits`` (P, angle_bins + 1);
    ``deltas`` (P, 4)."""
    probs = class_logits.softmax(-1)
    score, angle = probs[:, 1:].max(-1)
    graspable = torch.nonzero(score > probs[:, 0]).flatten()  # beats the null hypothesis
    boxes = A.decode(rois[graspable], deltas[graspable] * ROI_BOX_STD)
    theta = A.bin_angle(angle[graspable], config.angle_bins)
    rects = torch.cat([boxes, theta[:, None]], dim=-1)  # (N, 5)
    best = A.nms(rects, score[graspable], config.nms_iou, config.max_detections)
    return rects[best], score[graspable][best]


class MultiObjectGrasp(nn.Module):
    def __init__(self, config: MultiObjectConfig = MultiObjectConfig()):
        super().__init__()
        self.config = config
        c = config
        self.backbone = nn.Sequential(
            nn.Conv2d(3, c.stem, 7, stride=2, padding=3, bias=False), nn.BatchNorm2d(c.stem), nn.ReLU(inplace=True),
            nn.MaxPool2d(3, stride=2, padding=1),
            stage(c.stem, c.widths[0], c.blocks[0], 1),
            stage(4 * c.widths[0], c.widths[1], c.blocks[1], 2),
            stage(4 * c.widths[1], c.widths[2], c.blocks[2], 2),
        )
        k = c.anchors_per_cell
        self.rpn_window = nn.Sequential(nn.Conv2d(4 * c.widths[2], c.rpn_width, 3, padding=1), nn.ReLU(inplace=True))
        self.rpn_objectness = nn.Conv2d(c.rpn_width, k, 1)
        self.rpn_offsets = nn.Conv2d(c.rpn_width, 4 * k, 1)
        self.head = nn.Sequential(stage(4 * c.widths[2], c.head_width, c.head_blocks, 2),
                                  nn.AdaptiveAvgPool2d(1), nn.Flatten())
        self.classes = nn.Linear(4 * c.head_width, c.angle_bins + 1)
        self.offsets = nn.Linear(4 * c.head_width, 4)

    def rpn(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """conv4_x features (B, C4, h', w') -> objectness logits (B, A) and offsets (B, A, 4),
        in ``anchors_for``'s order."""
        x = self.rpn_window(features)
        return A.per_anchor(self.rpn_objectness(x), 1)[..., 0], A.per_anchor(self.rpn_offsets(x), 4)

    def second_stage(self, features: torch.Tensor, rois: torch.Tensor, batch_index: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        """Boxes ``rois`` (R, 4) of images ``batch_index`` (R,) -> class logits (R, angle_bins + 1)
        and offsets (R, 4) (divided by ``ROI_BOX_STD``)."""
        pooled = roi_align(features, rois, batch_index, STRIDE, self.config.pool_size)  # (R, C4, S, S)
        x = self.head(pooled)  # (R, 4 * head_width)
        return self.classes(x), self.offsets(x)

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        """Inference on images (B, 3, h, w): "objectness" (B, A), "rpn_deltas" (B, A, 4), the
        proposals "rois" (R, 4) in input pixels of images "batch_index" (R,), and their
        "class_logits" (R, angle_bins + 1) and "deltas" (R, 4)."""
        size = tuple(images.shape[-2:])
        features = self.backbone(images)  # (B, C4, ceil(h/16), ceil(w/16))
        objectness, rpn_deltas = self.rpn(features)
        anchors = anchors_for(self.config, size)
        rois, batch_index = [], []
        for b in range(len(images)):  # the proposals are made on the CPU
            boxes, _ = proposals(anchors, objectness[b].float().cpu(), rpn_deltas[b].float().cpu(), size,
                                 self.config.proposals_test, self.config)
            rois.append(boxes)
            batch_index.append(torch.full((len(boxes),), b, dtype=torch.long))
        rois, batch_index = torch.cat(rois).to(images.device), torch.cat(batch_index).to(images.device)
        class_logits, deltas = self.second_stage(features, rois, batch_index)
        return {"objectness": objectness, "rpn_deltas": rpn_deltas, "rois": rois, "batch_index": batch_index,
                "class_logits": class_logits, "deltas": deltas}

    def loss_terms(self, images: torch.Tensor, targets: dict[str, torch.Tensor],
                   generator: torch.Generator | list[torch.Generator] | None = None) -> dict[str, LossTerm]:
        """The four-part loss on a batch, as terms (``loss_terms.LossTerm``): images (B, 3, h, w)
        and ``targets`` stacked ("rpn_labels" (B, A), "rpn_deltas" (B, A, 4), "rects" (B, G, 5),
        "valid" (B, G)), on the network's device. Stage 1: "rpn_grasp", binary cross entropy,
        mean over the sampled anchors, and "rpn_box", smooth-L1 (beta 1/9) summed over dx, dy,
        dw, dh, mean over their positives. Stage 2, on each image's sampled proposals
        (``proposals_train`` of them, detached, and the ground-truth upright boxes): "angle",
        cross entropy over the 20 classes, mean, and "box", smooth-L1 (beta 1) of the offsets,
        mean over the graspable ones. ``generator`` (one, or one per image) draws both
        minibatches; the proposals and their targets are made on the CPU."""
        c = self.config
        size = tuple(images.shape[-2:])
        generators = generator if isinstance(generator, list) else [generator] * len(images)
        features = self.backbone(images)
        objectness, rpn_deltas = self.rpn(features)
        labels = A.sample_anchors(targets["rpn_labels"].cpu(), c.rpn_anchors_per_image, c.rpn_positive_fraction,
                                  generator).to(images.device)
        sampled, positive = labels >= 0, labels == 1
        anchors = anchors_for(c, size)
        # each list starts empty-but-shaped: a process's share of a batch may hold no image
        rois, batch_index = [torch.zeros(0, 4)], [torch.zeros(0, dtype=torch.long)]
        classes, roi_deltas = [torch.zeros(0, dtype=torch.long)], [torch.zeros(0, 4)]
        for b in range(len(images)):
            boxes, _ = proposals(anchors, objectness[b].detach().float().cpu(), rpn_deltas[b].detach().float().cpu(),
                                 size, c.proposals_train, c)
            rects = targets["rects"][b][targets["valid"][b]].cpu()
            boxes = torch.cat([boxes, A.upright(rects)])
            cls_b, deltas_b = roi_targets(boxes, rects, c)
            keep = A.sample_anchors((cls_b > 0).long()[None], c.rois_per_image, c.roi_positive_fraction,
                                    generators[b])[0] >= 0
            rois.append(boxes[keep])
            batch_index.append(torch.full((int(keep.sum()),), b, dtype=torch.long))
            classes.append(cls_b[keep])
            roi_deltas.append(deltas_b[keep])
        device = images.device
        classes, roi_deltas = torch.cat(classes).to(device), torch.cat(roi_deltas).to(device)
        class_logits, deltas = self.second_stage(features, torch.cat(rois).to(device), torch.cat(batch_index).to(device))
        graspable = classes > 0
        return {
            "rpn_grasp": LossTerm(F.binary_cross_entropy_with_logits(
                objectness[sampled].float(), labels[sampled].float(), reduction="sum"), int(sampled.sum())),
            "rpn_box": LossTerm(F.smooth_l1_loss(rpn_deltas[positive].float(), targets["rpn_deltas"][positive],
                                                 beta=1 / 9, reduction="sum"), int(positive.sum())),
            "angle": LossTerm(F.cross_entropy(class_logits.float(), classes, reduction="sum"), len(classes)),
            "box": LossTerm(F.smooth_l1_loss(deltas[graspable].float(), roi_deltas[graspable], beta=1.0,
                                             reduction="sum"), int(graspable.sum())),
        }

    @torch.no_grad()
    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> list[Grasp]:
        """Grasps in one full-size image: rgb HxWx3 uint8, depth HxW float32 metres (0 = hole).
        Full-image pixels, best first. Runs in eval mode (the module's training flag is restored
        afterwards)."""
        if depth is None:
            raise ValueError("Multi-Object Grasp needs a depth image (its input is RG-D)")
        image_size = rgb.shape[:2]
        size = input_size(self.config, image_size)
        was_training = self.training
        self.eval()
        try:
            with cpu_interface(self):
                out = self(rgd_input(rgb, depth, size)[None])
        finally:
            self.train(was_training)
        rects, scores = decode(out["rois"], out["class_logits"], out["deltas"], self.config)
        return A.rects_to_grasps(rects, scores, A.image_scale(image_size, size))

    def save(self, path: str | os.PathLike, recipe: dict | None = None) -> None:
        """Write the weights file (``kit.weights.save_weights``) to ``path`` atomically."""
        save_weights(path, self, recipe)

    @classmethod
    def load(cls, path: str | os.PathLike) -> MultiObjectGrasp:
        """A MultiObjectGrasp from a ``save``d weights file, in eval mode; InputError if missing or unreadable."""
        return load_weights(path, lambda config: cls(MultiObjectConfig.from_dict(config)), "Multi-Object Grasp",
                            TRAIN_HINT)
