"""Frame feature extractors for CNet: F(I_t) of each sampled frame and F(V) of the VDM.

Every extractor is a ``FeatureExtractor`` (uint8 frames in, float features out). This module
holds the interface, the frame preprocessing (``frames_to_tensor``), the wrapper that turns a
network into an extractor (``ModuleExtractor``) and the project's own network:

- ``FrameEncoder``: a small CNN the project trains itself (nothing can be downloaded). It is
  pre-trained on the demonstration frames and VDM views with the heads of
  ``cnet.train.ENCODER_HEADS`` (which categories are on the table, which hand is in view, which
  category moved, onto or into which); its 512-d global-average-pooled features then feed
  CNet, frozen.

The paper's ImageNet backbones (VGG16, Inception-v3, in torchvision's layouts) and the registry
that picks one by name are in ``v2c_drake.cnet.backbones``. Each network maps a float batch
(B, 3, S, S) to (B, D); ``.extractor()`` wraps one as a ``FeatureExtractor`` that takes uint8
(T, H, W, 3) RGB frames (resize, scale, normalise).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Protocol, runtime_checkable

import cv2
import numpy as np
import torch
import torch.nn as nn

from v2c_drake.kit.weights import load_weights
from v2c_drake.labels import NUM_CLASSES

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@runtime_checkable
class FeatureExtractor(Protocol):
    """Maps a clip's frames to one feature vector per frame."""

    feature_dim: int

    def __call__(self, frames: np.ndarray) -> torch.Tensor:
        """frames: uint8 (T, H, W, 3) RGB -> float32 (T, feature_dim) on the CPU."""
        ...


def frames_to_tensor(frames: np.ndarray, size: int | tuple[int, int],
                     imagenet_normalise: bool = False, center_crop: bool = False) -> torch.Tensor:
    """uint8 (T, H, W, 3) RGB frames -> float32 (T, 3, h, w) in [0, 1] (or ImageNet-normalised).

    ``size`` is ``S`` (square) or ``(h, w)`` in pixels. Frames are resized with area averaging
    (bilinear when enlarging). ``center_crop`` first crops each frame to its central square (as
    the paper crops 480x480 from 540x960); otherwise the whole frame is resized, aspect ignored.
    ``imagenet_normalise`` subtracts ImageNet's mean and divides by its std, per channel (for
    VGG16 weights trained on ImageNet). A single frame (H, W, 3) is taken as T = 1.
    """
    frames = np.asarray(frames)
    if frames.ndim == 3:
        frames = frames[None]
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be uint8 (T, H, W, 3), got {frames.dtype} {frames.shape}")
    h, w = (size, size) if isinstance(size, int) else size
    out = np.empty((len(frames), h, w, 3), np.uint8)
    for i, f in enumerate(frames):
        if center_crop:
            s = min(f.shape[:2])
            y0, x0 = (f.shape[0] - s) // 2, (f.shape[1] - s) // 2
            f = f[y0:y0 + s, x0:x0 + s]
        shrink = f.shape[0] >= h and f.shape[1] >= w
        out[i] = cv2.resize(f, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    x = torch.from_numpy(out).permute(0, 3, 1, 2).float().div_(255.0)  # (T, 3, h, w)
    if imagenet_normalise:
        mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
        std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
        x = (x - mean) / std
    return x.contiguous()


class ModuleExtractor:
    """A ``FeatureExtractor`` from a module mapping (B, 3, S, S) float to (B, D).

    Runs the module in eval mode without gradients, ``batch_size`` frames at a time, on
    ``device``; returns CPU float32 features.
    """

    def __init__(self, module: nn.Module, input_size: int, feature_dim: int,
                 imagenet_normalise: bool = False, center_crop: bool = False,
                 batch_size: int = 32, device: str | torch.device = "cpu"):
        self.module = module
        self.input_size = input_size
        self.feature_dim = feature_dim
        self.imagenet_normalise = imagenet_normalise
        self.center_crop = center_crop
        self.batch_size = batch_size
        self.device = torch.device(device)

    @torch.no_grad()
    def __call__(self, frames: np.ndarray) -> torch.Tensor:
        x = frames_to_tensor(frames, self.input_size, self.imagenet_normalise, self.center_crop)
        was_training = self.module.training
        self.module.eval()
        try:
            feats = [self.module(x[i:i + self.batch_size].to(self.device)).float().cpu()
                     for i in range(0, len(x), self.batch_size)]
        finally:
            self.module.train(was_training)
        return torch.cat(feats)  # (T, feature_dim)


# ---------------------------------------------------------------------------------------------
# Our frame encoder


@dataclasses.dataclass
class EncoderConfig:
    input_size: int = 112  # pixels, square input
    widths: tuple[int, ...] = (32, 64, 128, 256)  # channels of each stage (each halves H, W)
    feature_dim: int = 512  # output feature width
    num_classes: int = NUM_CLASSES  # pre-training head: which of the 17 categories are visible


def _conv_bn_relu(c_in: int, c_out: int, kernel: int = 3) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, kernel, padding=kernel // 2, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class FrameEncoder(nn.Module):
    """A VGG-style CNN: per stage two 3x3 conv-BN-ReLU and a 2x2 max-pool, then a 1x1
    conv-BN-ReLU to ``feature_dim`` and global average pooling.

    forward: (B, 3, H, W) float in [0, 1] -> (B, feature_dim). Any H, W works; it is trained at
    ``config.input_size`` (112: after 4 stages, a 7x7 map).
    """

    def __init__(self, config: EncoderConfig | None = None):
        super().__init__()
        self.config = config = config or EncoderConfig()
        self.feature_dim = config.feature_dim
        layers: list[nn.Module] = []
        c = 3
        for w in config.widths:
            layers += [_conv_bn_relu(c, w), _conv_bn_relu(w, w), nn.MaxPool2d(2)]
            c = w
        layers.append(_conv_bn_relu(c, config.feature_dim, kernel=1))
        self.body = nn.Sequential(*layers)
        self.head = nn.Linear(config.feature_dim, config.num_classes)  # pre-training only

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = images * 2.0 - 1.0  # (B, 3, H, W) in [-1, 1]
        x = self.body(x)  # (B, feature_dim, H/16, W/16)
        return x.mean(dim=(2, 3))  # (B, feature_dim)

    def classify(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) -> (B, num_classes) logits: is category k visible?"""
        return self.head(self(images))

    @classmethod
    def load(cls, path: str | os.PathLike) -> FrameEncoder:
        """The pre-trained frame encoder at ``path``, in eval mode; InputError if missing or bad."""
        def build(config: dict) -> FrameEncoder:
            return cls(EncoderConfig(**{**config, "widths": tuple(config["widths"])}))
        return load_weights(path, build, "frame encoder", "train them with `v2c train encoder --data DIR`")

    def extractor(self, batch_size: int = 32, device: str | torch.device = "cpu") -> ModuleExtractor:
        """This encoder as a ``FeatureExtractor`` (frames resized to input_size, no ImageNet
        normalisation)."""
        return ModuleExtractor(self, self.config.input_size, self.feature_dim,
                               imagenet_normalise=False, batch_size=batch_size, device=device)
