"""Hybrid Grasp (Guo, Sun, Liu, Kong, Fang and Xi, "A hybrid deep architecture for robotic grasp
detection", ICRA 2017): the visual grasp detector, one of the competitors in the paper's grasp
comparison.

The paper's hybrid network also has a tactile branch, which shapes the visual features during
training from touch readings that our simulation does not record; at detection time it is the
visual network alone, which is what is here:

- RGB input (B, 3, h, w), rgb / 255 (``gnet.model.preprocess`` with input "rgb"), at
  ``HybridConfig.resolution``.
- A ZF-net-like backbone (Zeiler and Fergus, 2014): conv1 7x7 / 2, max pool 3x3 / 2, conv2 5x5 / 2,
  max pool 3x3 / 2, conv3-conv5 3x3, each convolution followed by batch norm (in place of ZF's
  local response normalisation) and ReLU: (B, widths[4], ceil(h/16), ceil(w/16)), stride 16.
- At each cell of that map, k = len(anchor_sizes) * len(aspect_ratios) axis-aligned reference
  rectangles (``anchors.anchor_grid``), and a 3x3 sliding-window layer (``head_width``, ReLU)
  with three sibling 1x1 convolutions giving, per reference: a graspability logit (binary), the
  logits of ``angle_bins`` orientation classes (``anchors.angle_bin``: class k is k * 180 /
  angle_bins degrees) and the offsets (dx, dy, dw, dh) of the grasp rectangle's upright box
  from the reference (``anchors.encode``).
- Loss (``HybridGrasp.loss``): binary cross entropy of graspability over a sampled minibatch of
  references (positives and negatives, ``anchors.sample_anchors``) + cross entropy of the
  orientation over the positives + smooth-L1 of the offsets over the positives, each term
  weighted 1.
- Decoding (``decode``): the references with graspability >= ``score_threshold`` (at most
  ``pre_nms``, best first) become rectangles (the regressed upright box turned to the angle of
  the most likely class), rotated-rectangle NMS at ``nms_iou`` leaves at most
  ``max_detections``: many grasps per image, sorted by score (the graspability).

Coordinates are network-input pixels inside (see ``anchors``); ``detect`` returns ``Grasp``s at
the full image's pixels. The default config is slim (it trains on 2 CPU cores);
``HYBRID_PAPER`` has ZF-net's widths.

Training: from scratch, from random weights (the paper's ZF-net starts from ImageNet's, which
cannot be had here), by `v2c train detector --detector hybrid` (``detectors.train``, recipe
``configs/hybrid.yaml``). Class-agnostic: in the arm trials and the evaluation each object is
located by its true mask (``detectors.localisation``).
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
from v2c_drake.detectors.layers import conv_bn_relu
from v2c_drake.detectors.loss_terms import LossTerm
from v2c_drake.gnet.grasp import Grasp, visible_objects
from v2c_drake.gnet.model import preprocess
from v2c_drake.kit.devices import cpu_interface
from v2c_drake.kit.weights import load_weights, save_weights

if TYPE_CHECKING:
    from v2c_drake.data.gnet_dataset import Example

STRIDE = 16  # input pixels per feature-map cell (four stride-2 layers)
TRAIN_HINT = "train one with `v2c train detector --detector hybrid --data DIR --out FILE`"


@dataclass(frozen=True)
class HybridConfig:
    widths: tuple[int, int, int, int, int] = (32, 64, 96, 96, 64)  # conv1..conv5; slim default
    head_width: int = 64  # the 3x3 sliding-window layer
    anchor_sizes: tuple[float, ...] = (16.0, 32.0, 64.0)  # sqrt(area) of the references, input px
    aspect_ratios: tuple[float, ...] = (0.5, 1.0, 2.0)  # their width / height
    angle_bins: int = 18  # orientation classes, 180 / 18 = 10 degrees apart
    resolution: tuple[int, int] | None = (180, 240)  # (h, w) the network runs at; None: image size
    positive_iou: float = 0.5  # a reference is positive at this IoU with a rectangle's upright box
    negative_iou: float = 0.3  # and negative under this with all of them
    anchors_per_image: int = 256  # the loss's minibatch of references per image ...
    positive_fraction: float = 0.5  # ... at most this share of them positive
    score_threshold: float = 0.5  # decoding keeps references at least this graspable ...
    pre_nms: int = 300  # ... at most this many, best first, ...
    nms_iou: float = 0.3  # ... suppresses those overlapping a better one by more than this ...
    max_detections: int = 50  # ... and returns at most this many

    def __post_init__(self):
        if len(self.widths) != 5:
            raise ValueError(f"widths {self.widths} must be the five convolutions conv1..conv5")
        if not 0 <= self.negative_iou <= self.positive_iou <= 1:
            raise ValueError(f"need 0 <= negative_iou <= positive_iou <= 1, got {self.negative_iou}, {self.positive_iou}")
        if self.angle_bins < 2:
            raise ValueError(f"angle_bins {self.angle_bins} must be at least 2")
        if self.resolution is not None:
            object.__setattr__(self, "resolution", tuple(int(v) for v in self.resolution))

    @property
    def anchors_per_cell(self) -> int:
        return len(self.anchor_sizes) * len(self.aspect_ratios)

    @classmethod
    def from_dict(cls, d: dict) -> HybridConfig:
        """Inverse of ``dataclasses.asdict`` (lists back to tuples); unknown keys raise TypeError."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


# ZF-net's widths (conv1..conv5) and the paper's 256-wide sliding-window layer (for a GPU).
HYBRID_PAPER = HybridConfig(widths=(96, 256, 384, 384, 256), head_width=256)


def anchors_for(config: HybridConfig, size: tuple[int, int]) -> torch.Tensor:
    """The references (A, 4) of an input of ``size`` (h, w), input pixels."""
    return A.anchor_grid(A.feature_size(size), STRIDE, config.anchor_sizes, config.aspect_ratios)


def targets(rects: torch.Tensor, size: tuple[int, int], config: HybridConfig) -> dict[str, torch.Tensor]:
    """Training targets of one input image of ``size`` (h, w) from its ground-truth grasp rects
    (G, 5) in input pixels (``anchors.grasps_to_rects``): "labels" (A,) long 1 / 0 / -1,
    "angles" (A,) long orientation classes, "deltas" (A, 4) (``anchors.anchor_targets``)."""
    return A.anchor_targets(anchors_for(config, size), rects, config.positive_iou, config.negative_iou,
                            config.angle_bins)


def input_size(config: HybridConfig, image_size: tuple[int, int]) -> tuple[int, int]:
    """(h, w) the network sees for a full image of ``image_size`` (H, W)."""
    return tuple(image_size) if config.resolution is None else config.resolution


def training_pair(example: Example, config: HybridConfig) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """A GNet data-set image (``data.gnet_dataset.Example``) -> (network input (3, h, w),
    ``targets`` from its visible objects' ground-truth grasps). Fixed shapes per resolution, so
    torch's DataLoader batches pairs with its default collate into ``HybridGrasp.loss``'s
    arguments."""
    image_size = example.rgb.shape[:2]
    size = input_size(config, image_size)
    grasps = [Grasp.from_dict(o["grasp"]) for o in visible_objects(example)]
    rects = A.grasps_to_rects(grasps, A.image_scale(image_size, size))
    return preprocess(example.rgb, input="rgb", resolution=size), targets(rects, size, config)


def decode(anchors: torch.Tensor, grasp_logits: torch.Tensor, angle_logits: torch.Tensor,
           deltas: torch.Tensor, config: HybridConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """One image's outputs -> detected rects (K, 5) in input pixels and their scores (K,), best
    first. ``anchors`` (A, 4); ``grasp_logits`` (A,); ``angle_logits`` (A, R); ``deltas`` (A, 4)."""
    scores = torch.sigmoid(grasp_logits)
    keep = torch.nonzero(scores >= config.score_threshold).flatten()
    keep = keep[scores[keep].argsort(descending=True)[: config.pre_nms]]
    boxes = A.decode(anchors[keep], deltas[keep])  # (N, 4)
    theta = A.bin_angle(angle_logits[keep].argmax(-1), config.angle_bins)  # (N,)
    rects = torch.cat([boxes, theta[:, None]], dim=-1)  # (N, 5)
    best = A.nms(rects, scores[keep], config.nms_iou, config.max_detections)
    return rects[best], scores[keep][best]


class HybridGrasp(nn.Module):
    def __init__(self, config: HybridConfig = HybridConfig()):
        super().__init__()
        self.config = config
        w = config.widths
        self.backbone = nn.Sequential(
            conv_bn_relu(3, w[0], 7, stride=2),
            nn.MaxPool2d(3, stride=2, padding=1),
            conv_bn_relu(w[0], w[1], 5, stride=2),
            nn.MaxPool2d(3, stride=2, padding=1),
            conv_bn_relu(w[1], w[2], 3),
            conv_bn_relu(w[2], w[3], 3),
            conv_bn_relu(w[3], w[4], 3),
        )
        k, r = config.anchors_per_cell, config.angle_bins
        self.window = nn.Sequential(nn.Conv2d(w[4], config.head_width, 3, padding=1), nn.ReLU(inplace=True))
        self.graspable = nn.Conv2d(config.head_width, k, 1)
        self.angle = nn.Conv2d(config.head_width, k * r, 1)
        self.offsets = nn.Conv2d(config.head_width, k * 4, 1)

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        """images (B, 3, h, w) -> "grasp" (B, A) graspability logits, "angle" (B, A, R) orientation
        logits, "deltas" (B, A, 4) offsets; A = ceil(h/16) * ceil(w/16) * k references in
        ``anchors_for``'s order."""
        x = self.window(self.backbone(images))  # (B, head_width, ceil(h/16), ceil(w/16))
        return {
            "grasp": A.per_anchor(self.graspable(x), 1)[..., 0],
            "angle": A.per_anchor(self.angle(x), self.config.angle_bins),
            "deltas": A.per_anchor(self.offsets(x), 4),
        }

    def loss_terms(self, images: torch.Tensor, targets: dict[str, torch.Tensor],
                   generator: torch.Generator | list[torch.Generator] | None = None) -> dict[str, LossTerm]:
        """The multi-task loss on a batch, as terms (``loss_terms.LossTerm``): images (B, 3, h, w)
        and ``targets`` stacked ("labels" (B, A), "angles" (B, A), "deltas" (B, A, 4)), on the
        network's device. "grasp": binary cross entropy, mean over the sampled references;
        "angle": cross entropy, mean over the sampled positives; "box": smooth-L1 (beta 1/9)
        summed over dx, dy, dw, dh, mean over the sampled positives (both 0 without positives).
        ``generator`` (one, or one per image) draws the minibatch, on the CPU."""
        c = self.config
        out = self(images)
        labels = A.sample_anchors(targets["labels"].cpu(), c.anchors_per_image, c.positive_fraction,
                                  generator).to(images.device)
        sampled, positive = labels >= 0, labels == 1
        n_sampled, n_positive = int(sampled.sum()), int(positive.sum())
        return {
            "grasp": LossTerm(F.binary_cross_entropy_with_logits(out["grasp"][sampled].float(),
                                                                 labels[sampled].float(), reduction="sum"), n_sampled),
            "angle": LossTerm(F.cross_entropy(out["angle"][positive].float(), targets["angles"][positive],
                                              reduction="sum"), n_positive),
            "box": LossTerm(F.smooth_l1_loss(out["deltas"][positive].float(), targets["deltas"][positive],
                                             beta=1 / 9, reduction="sum"), n_positive),
        }

    @torch.no_grad()
    def detect(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> list[Grasp]:
        """Grasps in one full-size image: rgb HxWx3 uint8 (``depth`` is not used: the network
        sees RGB). Full-image pixels, best first. Runs in eval mode (the module's training flag
        is restored afterwards)."""
        image_size = rgb.shape[:2]
        size = input_size(self.config, image_size)
        was_training = self.training
        self.eval()
        try:
            with cpu_interface(self):
                out = self(preprocess(rgb, input="rgb", resolution=size)[None])
        finally:
            self.train(was_training)
        rects, scores = decode(anchors_for(self.config, size), out["grasp"][0], out["angle"][0],
                               out["deltas"][0], self.config)
        return A.rects_to_grasps(rects, scores, A.image_scale(image_size, size))

    def save(self, path: str | os.PathLike, recipe: dict | None = None) -> None:
        """Write the weights file (``kit.weights.save_weights``) to ``path`` atomically."""
        save_weights(path, self, recipe)

    @classmethod
    def load(cls, path: str | os.PathLike) -> HybridGrasp:
        """A HybridGrasp from a ``save``d weights file, in eval mode; InputError if missing or unreadable."""
        return load_weights(path, lambda config: cls(HybridConfig.from_dict(config)), "Hybrid Grasp", TRAIN_HINT)
