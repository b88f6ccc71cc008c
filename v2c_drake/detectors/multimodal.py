"""Multi-Modal Grasp (Kumra and Kanan, "Robotic Grasp Detection using Deep Convolutional Neural
Networks", IROS 2017): one grasp rectangle regressed for an image of one object.

Network (the paper's multi-modal grasp predictor): two residual CNN streams with
ResNet-50's layout, one seeing the RGB image, the other the depth channel repeated as three
channels (the paper's way to fit ImageNet's three-channel filters to depth; there are no
pretrained weights here, so both streams start from random ones). Each stream is a 7x7 stride-2
convolution and a 3x3 stride-2 max pooling, then stages of bottleneck blocks (1x1, 3x3, 1x1
convolutions with batch norm, widths w, w, 4w, plus a shortcut; a stage after the first starts
with stride 2, in the 3x3 convolution), and a global average pooling. The two feature vectors are
L2-normalised and concatenated, and fully connected layers with ReLUs regress the six numbers
``TARGETS``. ``MULTIMODAL_PAPER`` has ResNet-50's widths and blocks (two 23.5 M-parameter
streams), the paper's 224 x 224 input and two 512-unit hidden layers; the default is slim enough
to train on two CPU cores.

Input: crops (4, S, S) of GNet's preprocessing at full resolution (``gnet.model.preprocess``,
"rgbd": R, G, B = rgb / 255, D = the table height map / 0.15 m; the plane is fitted to the whole
image before cropping), S = ``MultiModalConfig.crop_size``.

Crops (``Crop``): a square window centred on the object's axis-aligned box (``mask_box`` of its
instance mask), of side ``context`` times the box's longer side and at least ``min_side_px``,
resampled bilinearly to S x S (outside the image: 0). Frames: full-image pixels (x = column, y =
row, origin at the top-left pixel's centre); crop pixel (u, v) samples the image at
x = cx + ((u + 0.5) / S - 0.5) side, and likewise y. The same ``Crop`` maps the prediction back.

Targets (``Crop.encode``), the paper's grasp (x, y, theta, opening, jaw) with theta as
(cos 2 theta, sin 2 theta) as the paper, after Redmon and Angelova (2015), all
normalised to the crop: ((x - cx) / side, (y - cy) / side, cos 2phi, sin 2phi, opening / side,
jaw / side), phi = ``Grasp.closing_angle`` (the way the fingers close), opening =
``Grasp.opening_px`` (the short side), jaw = the long side. The loss is their mean squared error.
Decoding (``Crop.decode``) inverts it with phi = atan2(sin, cos) / 2, a negative opening taken
as 0 and a jaw shorter than the opening lengthened to it (a ``Grasp`` closes across its short
side); the ``Grasp`` has width >= height, theta along the jaws (the closing direction when square).

Training: from scratch, from random weights (the paper's streams start from ImageNet's, which
cannot be had here), by `v2c train detector --detector multimodal` (``detectors.train``, recipe
``configs/multimodal.yaml``). In the arm trials and the evaluation the crop is the one around
the object's true mask (``detectors.localisation``).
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

from v2c_drake.data.gnet_dataset import Example, dataset_indices, read_record, stem
from v2c_drake.detectors.layers import EXPANSION, Bottleneck
from v2c_drake.detectors.loss_terms import LossTerm
from v2c_drake.gnet.colour_mask import mask_box
from v2c_drake.gnet.grasp import Grasp, scaled_min_cluster_pixels, visible_objects, wrap_half_pi
from v2c_drake.gnet.model import preprocess
from v2c_drake.kit.devices import cpu_interface
from v2c_drake.kit.weights import load_weights, save_weights

TARGETS = ("x", "y", "cos", "sin", "opening", "jaw")  # the regressed numbers, in order
TRAIN_HINT = "train one with `v2c train detector --detector multimodal --data DIR --out FILE`"


@dataclass(frozen=True)
class MultiModalConfig:
    crop_size: int = 64  # S: crops are S x S pixels (the paper: 224)
    stem: int = 16  # channels of the 7x7 stride-2 convolution (ResNet-50: 64)
    widths: tuple[int, ...] = (16, 32, 64, 128)  # bottleneck width of each stage (ResNet-50: 64..512)
    blocks: tuple[int, ...] = (1, 1, 1, 1)  # bottleneck blocks in each stage (ResNet-50: 3, 4, 6, 3)
    hidden: tuple[int, ...] = (256,)  # fully connected layers after the fusion (the paper: 512, 512)
    context: float = 1.5  # the crop's side is this times the object's box's longer side ...
    min_side_px: float = 48.0  # ... and at least this many full-image pixels

    def __post_init__(self):
        for name in ("widths", "blocks", "hidden"):
            object.__setattr__(self, name, tuple(int(v) for v in getattr(self, name)))
        if len(self.widths) != len(self.blocks) or not self.widths:
            raise ValueError(f"widths {self.widths} and blocks {self.blocks} must be non-empty and of one length")
        if min(self.widths + self.blocks + self.hidden + (self.stem,)) < 1:
            raise ValueError("stem, widths, blocks and hidden must all be >= 1")
        if self.crop_size < 2 ** (len(self.widths) + 1):
            raise ValueError(f"crop_size {self.crop_size} must be at least {2 ** (len(self.widths) + 1)}")
        if self.context < 1 or self.min_side_px <= 0:
            raise ValueError(f"need context >= 1 and min_side_px > 0, got {self.context}, {self.min_side_px}")

    @classmethod
    def from_dict(cls, d: dict) -> MultiModalConfig:
        """Inverse of ``dataclasses.asdict``; unknown keys raise TypeError."""
        return cls(**d)


# The paper's network: two ResNet-50 streams at 224 x 224, two 512-unit hidden layers.
MULTIMODAL_PAPER = MultiModalConfig(crop_size=224, stem=64, widths=(64, 128, 256, 512), blocks=(3, 4, 6, 3),
                                    hidden=(512, 512))


class ResNetStream(nn.Module):
    """(B, 3, S, S) -> (B, 4 widths[-1]) features: ResNet-50's layout without its classifier."""

    def __init__(self, config: MultiModalConfig):
        super().__init__()
        layers = [nn.Conv2d(3, config.stem, 7, stride=2, padding=3, bias=False), nn.BatchNorm2d(config.stem),
                  nn.ReLU(inplace=True), nn.MaxPool2d(3, stride=2, padding=1)]  # (B, stem, S/4, S/4)
        c = config.stem
        for i, (width, count) in enumerate(zip(config.widths, config.blocks)):
            for k in range(count):
                layers.append(Bottleneck(c, width, stride=2 if i > 0 and k == 0 else 1))
                c = EXPANSION * width  # stage i: (B, 4 widths[i], S / 2**(i+2), ...)
        self.features = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x).mean(dim=(2, 3))


class MultiModalGrasp(nn.Module):
    def __init__(self, config: MultiModalConfig = MultiModalConfig()):
        super().__init__()
        self.config = config
        self.rgb = ResNetStream(config)
        self.depth = ResNetStream(config)
        layers, n = [], 2 * EXPANSION * config.widths[-1]
        for h in config.hidden:
            layers += [nn.Linear(n, h), nn.ReLU(inplace=True)]
            n = h
        layers.append(nn.Linear(n, len(TARGETS)))
        self.head = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 4, S, S) crops (``crop_input``) -> (B, 6) normalised grasps (``TARGETS``)."""
        if x.shape[-2:] != (self.config.crop_size,) * 2:
            raise ValueError(f"crops must be {self.config.crop_size}x{self.config.crop_size}, got {tuple(x.shape)}")
        rgb = self.rgb(x[:, :3])  # (B, F)
        depth = self.depth(x[:, 3:].expand(-1, 3, -1, -1))  # (B, F), depth as three channels
        return self.head(torch.cat([F.normalize(rgb, dim=1), F.normalize(depth, dim=1)], dim=1))

    def loss_terms(self, crops: torch.Tensor, targets: torch.Tensor) -> dict[str, LossTerm]:
        """Mean squared error of the six numbers, as terms "position", "angle", "size" (each
        the mean over its two numbers, weighted 1/3: the total is the mean of all six).
        ``crops``: (B, 4, S, S) ``crop_input`` outputs; ``targets``: (B, 6) ``Crop.encode``
        outputs, on the network's device."""
        squared = (self(crops).float() - targets) ** 2  # (B, 6)
        return {name: LossTerm(squared[:, 2 * k : 2 * k + 2].sum(), 2 * len(squared), 1 / 3)
                for k, name in enumerate(("position", "angle", "size"))}

    @torch.no_grad()
    def detect(self, rgb: np.ndarray, depth: np.ndarray, mask: np.ndarray) -> list[Grasp]:
        """The grasp of the object under ``mask`` (HxW, nonzero = the object) in one image (rgb
        HxWx3 uint8, depth HxW float32 metres), in full-image pixels: a list of one (score 1, no
        label; the regression has no confidence). Runs in eval mode (the module's training flag
        is restored afterwards)."""
        crop = Crop.around(mask, self.config)
        was_training = self.training
        self.eval()
        try:
            with cpu_interface(self):
                prediction = self(crop_input(rgb, depth, crop, self.config.crop_size)[None])[0]  # (6,)
        finally:
            self.train(was_training)
        return [crop.decode(prediction)]

    def save(self, path: str | os.PathLike, recipe: dict | None = None) -> None:
        """Write the weights file (``kit.weights.save_weights``) to ``path`` atomically."""
        save_weights(path, self, recipe)

    @classmethod
    def load(cls, path: str | os.PathLike) -> MultiModalGrasp:
        """A Multi-Modal Grasp network from a ``save``d weights file, in eval mode; InputError if
        missing or unreadable."""
        return load_weights(path, lambda config: cls(MultiModalConfig.from_dict(config)), "Multi-Modal Grasp",
                            TRAIN_HINT)


# ---------------------------------------------------------------------------------------------
# crops, targets and decoding


@dataclass(frozen=True)
class Crop:
    """A square window of an image: centre (x, y) and side, in full-image pixels."""

    x: float
    y: float
    side: float

    @classmethod
    def around(cls, mask: np.ndarray, config: MultiModalConfig) -> Crop:
        """The window around the object under ``mask`` (HxW, nonzero = the object): centred on its
        axis-aligned box, side ``config.context`` times the box's longer side, at least
        ``config.min_side_px``. ValueError for an empty mask."""
        x, y, w, h = mask_box(mask)
        return cls(float(x), float(y), max(config.context * max(w, h), config.min_side_px))

    def sampling_matrix(self, size: int) -> np.ndarray:
        """(2, 3) affine map from a crop pixel (u, v) of a size x size crop to the image point it
        samples: x = cx + ((u + 0.5) / size - 0.5) side, and likewise y."""
        k = self.side / size
        return np.array([[k, 0.0, self.x + (0.5 / size - 0.5) * self.side],
                         [0.0, k, self.y + (0.5 / size - 0.5) * self.side]])

    def encode(self, g: Grasp) -> torch.Tensor:
        """The normalised target (6,) float32 of grasp ``g`` (full-image pixels): ``TARGETS``."""
        phi = g.closing_angle
        return torch.tensor([(g.x - self.x) / self.side, (g.y - self.y) / self.side, math.cos(2 * phi),
                             math.sin(2 * phi), g.opening_px / self.side, max(g.width, g.height) / self.side],
                            dtype=torch.float32)

    def decode(self, t: torch.Tensor) -> Grasp:
        """The ``Grasp`` (full-image pixels) of a prediction or target (6,): see the module docstring."""
        x, y, cos2, sin2, opening, jaw = (float(v) for v in t)
        phi = 0.5 * math.atan2(sin2, cos2)
        opening = max(0.0, opening) * self.side
        jaw = max(jaw * self.side, opening)
        if jaw > opening:  # theta along the jaws, the fingers closing across it
            theta, width, height = wrap_half_pi(phi + math.pi / 2), jaw, opening
        else:  # a square: theta is the closing direction
            theta, width, height = phi, opening, opening
        return Grasp(self.x + x * self.side, self.y + y * self.side, theta, width, height)


def crop_input(rgb: np.ndarray, depth: np.ndarray, crop: Crop, size: int) -> torch.Tensor:
    """The network's input (4, size, size) float32 for ``crop`` of one image (rgb HxWx3 uint8,
    depth HxW float32 metres): GNet's ``preprocess`` ("rgbd") at full resolution, resampled
    bilinearly at ``crop.sampling_matrix(size)``, 0 outside the image."""
    full = preprocess(rgb, depth, input="rgbd", resolution=None).permute(1, 2, 0).contiguous().numpy()  # (H, W, 4)
    window = cv2.warpAffine(full, crop.sampling_matrix(size), (size, size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return torch.from_numpy(window).permute(2, 0, 1).contiguous()  # (4, size, size)


class MultiModalDataset(torch.utils.data.Dataset):
    """Multi-Modal Grasp's training examples from a GNet data set (``v2c data gnet``): one item
    per visible object (``gnet.grasp.visible_objects``) of each image of ``split``, (input
    (4, S, S), target (6,)): the crop around the object's instance mask and its ground-truth
    grasp encoded in it; torch's default collate stacks them into ``MultiModalGrasp.loss``'s
    arguments."""

    def __init__(self, root: str | pathlib.Path, config: MultiModalConfig = MultiModalConfig(), split: str = "train"):
        self.root = pathlib.Path(root)
        self.config = config
        self.items: list[tuple[int, int]] = []  # (image index, instance id)
        for index in dataset_indices(self.root, split):
            record = read_record(stem(self.root, index).with_suffix(".json"))
            min_pixels = scaled_min_cluster_pixels(record["height"], record["width"])  # as visible_objects
            self.items += [(index, o["instance"]) for o in record["objects"]
                           if o["grasp"] is not None and o["pixels"] >= min_pixels]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        index, instance = self.items[i]
        ex = Example(self.root, index)
        (obj,) = [o for o in visible_objects(ex) if o["instance"] == instance]
        crop = Crop.around(ex.instances == instance, self.config)
        return crop_input(ex.rgb, ex.depth, crop, self.config.crop_size), crop.encode(Grasp.from_dict(obj["grasp"]))
