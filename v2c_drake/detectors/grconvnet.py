"""GR-ConvNet (Kumra, Joshi and Sahin, "Antipodal Robotic Grasping using Generative Residual
Convolutional Neural Network", IROS 2020): a grasp at every pixel of an RGB-D image.

Network (the paper's figure of it): three convolutions (9x9 stride 1, then two 4x4 stride 2, widths C,
2C, 4C, each with batch norm and ReLU), residual blocks at 4C (two 3x3 conv-BN with a ReLU
between them, plus the input), then three transposed convolutions back to the input's size
(4x4 stride 2 to 2C and to C, each with batch norm and ReLU, and a 9x9 stride 1 at C), and a 1x1
convolution to the four per-pixel maps ``MAPS``: grasp quality, cos 2phi, sin 2phi and the
opening width. The paper has C = 32 and five residual blocks (``GRCONVNET_PAPER``, 1.9 M
parameters); the default C = 16 trains on two CPU cores. (The authors' code ends in four 2x2
convolutions that trim its decoder's one pixel too many; here each stride-2 transposed
convolution is told the size of the map it mirrors, so the output has the input's exact H x W,
any H, W >= 4, and the heads are one 1x1 convolution with four outputs, the same as four
1x1 heads.)

Input: GNet's preprocessing (``gnet.model.preprocess``, "rgbd"), (4, h, w) at
``GRConvNetConfig.resolution``: R, G, B = rgb / 255 and D = the table height map / 0.15 m.

Frames. Grasps (``gnet.grasp.Grasp``) are in full-image pixels (x = column, y = row, origin at
the top-left pixel's centre, theta from +x towards +y). The maps are at the network's resolution
(h, w), the image (H, W) resized by the same factor s = W / w = H / h on both axes (an
anisotropic resize is refused): network pixel (u, v) is full-image point
(x, y) = ((u + 0.5) s - 0.5, (v + 0.5) s - 0.5). Angles do not change between the two.

Targets (``grasp_maps``; GG-CNN's, which GR-ConvNet trains on): for each ground-truth rectangle,
the pixels of its centre third (a third of its extent along the gripper's closing direction
phi = ``Grasp.closing_angle``, all of it along the jaws, as the authors' ``compact_polygon``)
get quality 1, cos 2phi, sin 2phi and width = opening (``Grasp.opening_px``, full-image pixels)
/ ``max_opening_px``, clipped to [0, 1]; every map is 0 elsewhere (the authors' code leaves the
angle 0 there, i.e. cos 1). Larger rectangles are painted first, so a small object lying on a
large one (a fruit on a plate) keeps its pixels. The loss is the smooth L1 loss of each map,
averaged over all pixels, summed over the four maps (the paper's).

Decoding (``decode_grasps``): the quality map is smoothed with a Gaussian (sigma 2 network pixels,
as the authors' post-processing) and its local maxima over a (2 min_distance + 1)^2 window above
``threshold`` are the grasps (non-maximum suppression), each at the centroid of its top (the
8-connected pixels within a fraction ``RIDGE_TOLERANCE`` of their window's maximum: a ridge along the jaws,
as the targets, is one grasp at its middle, not one at whichever of its pixels is highest). At
each grasp, phi = atan2(sin, cos) / 2 and the opening = width * ``max_opening_px``. The
rectangle's other side is a fixed multiple of the opening, as in the paper, where the jaw is half
the opening: Cornell's rectangles have the opening on their long side, while this project's
gripper closes across a rectangle's SHORT side (``Grasp.closing_angle``), so the decoded
``Grasp`` has height = the opening across theta = phi + pi/2 and width = opening /
``HEIGHT_FRACTION`` along it. Grasps come sorted by quality (their ``score``, clipped to [0, 1]).

Training: from scratch, from random weights (as the paper's, and every detector here: no
ImageNet weights can be had here), by `v2c train detector --detector grconvnet`
(``detectors.train``, recipe ``configs/grconvnet.yaml``). Class-agnostic: in the arm trials and
the evaluation each object is located by its true mask (``detectors.localisation``).
"""

from __future__ import annotations

import math
import os
import pathlib
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from v2c_drake.data.gnet_dataset import Example, dataset_indices
from v2c_drake.detectors.layers import conv_bn_relu
from v2c_drake.detectors.loss_terms import LossTerm
from v2c_drake.gnet.grasp import Grasp, visible_objects, wrap_half_pi
from v2c_drake.gnet.model import preprocess
from v2c_drake.kit.devices import cpu_interface
from v2c_drake.kit.weights import load_weights, save_weights

MAPS = ("quality", "cos", "sin", "width")  # the output channels, in order
INPUT_CHANNELS = 4  # R, G, B and the table height map
HEIGHT_FRACTION = 0.5  # a decoded rectangle's height (the opening) over its width (along the jaws)
PEAK_THRESHOLD = 0.2  # smoothed quality a grasp needs (the authors' threshold_abs)
PEAK_DISTANCE = 5  # network pixels: two grasps are at least this far apart (Chebyshev); the
# authors' 20 at 224 x 224 is for one object per image, ours has objects 15 network pixels apart
QUALITY_SIGMA = 2.0  # network pixels: the Gaussian smoothing of the quality map before peaks
RIDGE_TOLERANCE = 0.3  # a pixel within this fraction of its window's maximum quality is part of
# the maximum's top, and a top (8-connected) is one grasp at its centroid: the targets' quality is
# a strip along the jaws (any point of it grasps), so a map's maximum is a ridge whose highest
# pixel may lie anywhere along it (on known maps 0.3 puts the grasp within 1.5 network pixels
# of the rectangle's centre, 0.1 up to 10 away)
MAX_GRASPS = 20
TRAIN_HINT = "train one with `v2c train detector --detector grconvnet --data DIR --out FILE`"


@dataclass(frozen=True)
class GRConvNetConfig:
    channels: int = 16  # C: the first convolution's width (then 2C, 4C); the paper's is 32
    residual_blocks: int = 5  # at 4C channels (the paper: 5)
    resolution: tuple[int, int] = (180, 240)  # (h, w) the network runs at (GNet's)
    max_opening_px: float = 150.0  # full-image pixels: the width map is opening / this (GG-CNN's 150)

    def __post_init__(self):
        if self.channels < 1 or self.residual_blocks < 0:
            raise ValueError(f"need channels >= 1 and residual_blocks >= 0, "
                             f"got {self.channels}, {self.residual_blocks}")
        if self.max_opening_px <= 0:
            raise ValueError(f"max_opening_px must be > 0, got {self.max_opening_px}")
        object.__setattr__(self, "resolution", tuple(int(v) for v in self.resolution))
        if len(self.resolution) != 2 or min(self.resolution) < 4:
            raise ValueError(f"resolution {self.resolution} must be (h, w), both >= 4")

    @classmethod
    def from_dict(cls, d: dict) -> GRConvNetConfig:
        """Inverse of ``dataclasses.asdict``; unknown keys raise TypeError."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


# The paper's network: 32 base channels, five residual blocks.
GRCONVNET_PAPER = GRConvNetConfig(channels=32)


class ResidualBlock(nn.Module):
    """x + BN(conv3x3(ReLU(BN(conv3x3(x))))), the width unchanged."""

    def __init__(self, channels: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(channels, channels, 3, padding=1, bias=False),
            nn.BatchNorm2d(channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(channels, channels, 3, padding=1, bias=False),
            nn.BatchNorm2d(channels),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


class GRConvNet(nn.Module):
    def __init__(self, config: GRConvNetConfig = GRConvNetConfig()):
        super().__init__()
        self.config = config
        c = config.channels
        self.encoder = nn.ModuleList([
            conv_bn_relu(INPUT_CHANNELS, c, 9, 1),
            conv_bn_relu(c, 2 * c, 4, 2, padding=1),
            conv_bn_relu(2 * c, 4 * c, 4, 2, padding=1),
        ])
        self.residual = nn.Sequential(*[ResidualBlock(4 * c) for _ in range(config.residual_blocks)])
        self.up = nn.ModuleList([
            nn.ConvTranspose2d(4 * c, 2 * c, 4, stride=2, padding=1, bias=False),
            nn.ConvTranspose2d(2 * c, c, 4, stride=2, padding=1, bias=False),
        ])
        self.up_norm = nn.ModuleList([nn.BatchNorm2d(2 * c), nn.BatchNorm2d(c)])
        self.last = nn.ConvTranspose2d(c, c, 9, stride=1, padding=4)
        self.heads = nn.Conv2d(c, len(MAPS), 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 4, h, w) preprocessed images -> (B, 4, h, w) maps: quality, cos 2phi, sin 2phi, width."""
        if x.shape[-2] < 4 or x.shape[-1] < 4:
            raise ValueError(f"input {tuple(x.shape)} smaller than 4 pixels a side")
        sizes = []
        for block in self.encoder:
            sizes.append(x.shape[-2:])
            x = block(x)  # (B, C, h, w), (B, 2C, h/2, w/2), (B, 4C, h/4, w/4)
        x = self.residual(x)  # (B, 4C, h/4, w/4)
        for up, norm, size in zip(self.up, self.up_norm, reversed(sizes[1:])):
            x = F.relu(norm(up(x, output_size=size)))  # (B, 2C, h/2, w/2), then (B, C, h, w)
        return self.heads(self.last(x))  # (B, 4, h, w)

    def loss_terms(self, images: torch.Tensor, targets: torch.Tensor) -> dict[str, LossTerm]:
        """The paper's loss: the smooth L1 loss of each map (mean over all pixels), summed; as
        terms "quality", "cos", "sin", "width" (``loss_terms.LossTerm``).

        ``images``: (B, 4, h, w) ``network_input`` outputs; ``targets``: (B, 4, h, w) ``grasp_maps``
        outputs, on the network's device.
        """
        pred = self(images)
        pixels = pred[:, 0].numel()
        return {name: LossTerm(F.smooth_l1_loss(pred[:, k].float(), targets[:, k], reduction="sum"), pixels)
                for k, name in enumerate(MAPS)}

    @torch.no_grad()
    def detect(self, rgb: np.ndarray, depth: np.ndarray, **decode) -> list[Grasp]:
        """Grasps in one image (rgb HxWx3 uint8, depth HxW float32 metres), in full-image pixels,
        best first; ``decode``: ``decode_grasps``'s keyword arguments. Runs in eval mode (the
        module's training flag is restored afterwards)."""
        was_training = self.training
        self.eval()
        try:
            with cpu_interface(self):
                maps = self(network_input(rgb, depth, self.config)[None])[0]  # (4, h, w)
        finally:
            self.train(was_training)
        return decode_grasps(maps, rgb.shape[:2], self.config, **decode)

    def save(self, path: str | os.PathLike, recipe: dict | None = None) -> None:
        """Write the weights file (``kit.weights.save_weights``) to ``path`` atomically."""
        save_weights(path, self, recipe)

    @classmethod
    def load(cls, path: str | os.PathLike) -> GRConvNet:
        """A GR-ConvNet from a ``save``d weights file, in eval mode; InputError if missing or unreadable."""
        return load_weights(path, lambda config: cls(GRConvNetConfig.from_dict(config)), "GR-ConvNet", TRAIN_HINT)


# ---------------------------------------------------------------------------------------------
# targets and decoding


def network_input(rgb: np.ndarray, depth: np.ndarray, config: GRConvNetConfig) -> torch.Tensor:
    """GNet's ``preprocess`` ("rgbd") of one image (rgb HxWx3 uint8, depth HxW float32 metres)
    at ``config.resolution``: (4, h, w)."""
    return preprocess(rgb, depth, input="rgbd", resolution=config.resolution)


def network_scale(image_size: tuple[int, int], resolution: tuple[int, int]) -> float:
    """s = W / w: full-image pixels per network pixel; ValueError unless H / h is the same."""
    (H, W), (h, w) = image_size, resolution
    if abs(H * w - W * h) > 1e-9 * H * w:
        raise ValueError(f"image {H}x{W} and network resolution {h}x{w} differ in aspect")
    return W / w


def grasp_maps(grasps: list[Grasp], image_size: tuple[int, int], config: GRConvNetConfig) -> torch.Tensor:
    """The training targets (4, h, w) float32 (``MAPS``, at ``config.resolution``) of the
    ground-truth rectangles ``grasps`` (full-image pixels) of an image of ``image_size`` (H, W):
    quality 1 in each rectangle's centre third, cos 2phi and sin 2phi of its closing angle phi,
    width = its opening / ``max_opening_px`` clipped to [0, 1]; 0 elsewhere (see the module
    docstring). A rectangle too thin to hold a pixel centre still sets the pixel at its centre."""
    h, w = config.resolution
    s = network_scale(image_size, config.resolution)
    maps = np.zeros((len(MAPS), h, w), np.float32)
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)  # each network pixel's row and column
    for g in sorted(grasps, key=lambda g: -g.width * g.height):
        cu, cv = (g.x + 0.5) / s - 0.5, (g.y + 0.5) / s - 0.5  # centre, network pixels
        phi = g.closing_angle
        along = (u - cu) * math.cos(phi) + (v - cv) * math.sin(phi)  # along the closing direction
        across = -(u - cu) * math.sin(phi) + (v - cv) * math.cos(phi)  # along the jaws
        inside = (np.abs(along) <= g.opening_px / s / 6) & (np.abs(across) <= max(g.width, g.height) / s / 2)
        r, c = round(cv), round(cu)
        if 0 <= r < h and 0 <= c < w:
            inside[r, c] = True
        values = (1.0, math.cos(2 * phi), math.sin(2 * phi), min(g.opening_px / config.max_opening_px, 1.0))
        for k, value in enumerate(values):
            maps[k][inside] = value
    return torch.from_numpy(maps)


def decode_grasps(
    maps: torch.Tensor,
    image_size: tuple[int, int],
    config: GRConvNetConfig,
    *,
    max_grasps: int = MAX_GRASPS,
    threshold: float = PEAK_THRESHOLD,
    min_distance: int = PEAK_DISTANCE,
    sigma: float = QUALITY_SIGMA,
) -> list[Grasp]:
    """Grasps (full-image pixels of an image of ``image_size`` (H, W)) from the maps (4, h, w) of
    one image, at most ``max_grasps``, best first: the quality map smoothed with a Gaussian of
    ``sigma`` network pixels (0: none), its local maxima over windows of (2 ``min_distance`` + 1)
    network pixels with quality at least ``threshold``, each top one grasp at its centroid,
    the angle and opening read at the grasp's pixel (see the module docstring)."""
    h, w = config.resolution
    if tuple(maps.shape) != (len(MAPS), h, w):
        raise ValueError(f"maps must be ({len(MAPS)}, {h}, {w}), got {tuple(maps.shape)}")
    s = network_scale(image_size, config.resolution)
    quality, cos2, sin2, width = maps.detach().float().cpu().numpy()
    if sigma > 0:
        quality = cv2.GaussianBlur(quality, (0, 0), sigma)
    window_max = F.max_pool2d(torch.from_numpy(quality)[None, None], 2 * min_distance + 1, stride=1,
                              padding=min_distance)[0, 0].numpy()
    top = (quality >= (1 - RIDGE_TOLERANCE) * window_max) & (quality >= threshold)
    count, labels, _, centroids = cv2.connectedComponentsWithStats(top.astype(np.uint8), connectivity=8)
    best = np.full(count, -np.inf, np.float32)
    np.maximum.at(best, labels[top], quality[top])
    grasps, kept = [], []
    for k in np.argsort(-best[1:]) + 1:  # tops, best first (label 0 is the rest)
        cu, cv = centroids[k]
        if any(max(abs(cu - ku), abs(cv - kv)) < min_distance for ku, kv in kept):
            continue  # suppressed by a better one nearby
        kept.append((cu, cv))
        r, c = min(h - 1, round(cv)), min(w - 1, round(cu))
        phi = 0.5 * math.atan2(float(sin2[r, c]), float(cos2[r, c]))
        opening = max(0.0, float(width[r, c])) * config.max_opening_px
        grasps.append(Grasp(x=float((cu + 0.5) * s - 0.5), y=float((cv + 0.5) * s - 0.5),
                            theta=wrap_half_pi(phi + math.pi / 2), width=opening / HEIGHT_FRACTION, height=opening,
                            score=float(np.clip(best[k], 0.0, 1.0))))
        if len(grasps) == max_grasps:
            break
    return grasps


class GRConvNetDataset(torch.utils.data.Dataset):
    """GR-ConvNet's training examples from a GNet data set (``v2c data gnet``): item i is
    (input (4, h, w), targets (4, h, w)) for image i of ``split``, the targets those of the
    ground-truth grasps of its visible objects (``gnet.grasp.visible_objects``); torch's default
    collate stacks them into the two arguments of ``GRConvNet.loss``."""

    def __init__(self, root: str | pathlib.Path, config: GRConvNetConfig = GRConvNetConfig(), split: str = "train"):
        self.root = pathlib.Path(root)
        self.config = config
        self.indices = dataset_indices(self.root, split)

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        ex = Example(self.root, self.indices[i])
        grasps = [Grasp.from_dict(o["grasp"]) for o in visible_objects(ex)]
        return network_input(ex.rgb, ex.depth, self.config), grasp_maps(grasps, ex.rgb.shape[:2], self.config)
