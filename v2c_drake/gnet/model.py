"""GNet (paper, section III-A): SegNet for the object mask, the grasp generator on its clusters,
and the classifier on each cluster's colour mask, trained jointly with L = L_seg + L_cls.

Units and conventions a caller must know:

- Camera images arrive at full size (the paper's 360x480): rgb HxWx3 uint8, depth HxW float32
  metres. ``preprocess`` turns them into the network's input, (C, h, w) float32 at
  ``GNetConfig.resolution`` (h, w): rgb / 255, then (for "rgbd") the height above the table,
  ``table_height_map`` of the depth with its holes (0, negative, NaN, inf) filled from their
  neighbours (``fill_holes``), / 0.15 m clipped to [0, 1], holes left unfilled = 0. RGB is
  resized with area averaging, depth with nearest neighbour (so holes do not smear into
  surfaces). Raw depth (the paper's channel) varies by a few hundredths of its range between a
  block and the table; the height map makes a 5 cm block a third of it, whatever the camera's
  height, which is what finds an orange block or a kiwi on a brown table that colour misses.
- The segmentation is computed at ``resolution`` and its logits are upsampled back to the image's
  full size before the argmax, so clusters, grasps and masks are all in full-size pixels, and the
  noise threshold is the paper's 200 pixels scaled by full image area relative to 360x480.
  ``full_size_segmentation`` does that upsampling only near objects (with the same result).
- ``num_classes`` 2 (the paper): the mask is object / background, clusters are 8-connected regions
  of it. 18 (ours): per-pixel category (0 = background, class index = position in
  ``CATEGORY_NAMES`` + 1), trained per category; clusters are the binary mask's regions too
  unless ``split_by_category``, which takes them per category so touching objects stay apart
  (a fruit on a plate, two blocks side by side). The category map is less accurate than the
  classifier and sometimes splits one object between two categories, so after classification
  touching pieces with the same label are merged again (``merge_touching_pieces``).
- A grasp's label and score: with 2 classes the classifier's (softmax probability); with 18 the
  category of the largest product of the classifier's softmax and the cluster's category
  probabilities from the segmentation (``cluster_categories``), normalised (score: that
  product's share).
- The object mask is where the probability of "background" is under 1/2 (for 2 classes, the
  argmax); with 18 classes each object pixel then takes its most likely category. (A plain
  argmax over 18 classes leaves pixels whose object probability is split among categories as
  background: on our held-out images that halved the foreground IoU of a briefly trained net.)
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from dataclasses import dataclass, field

import cv2
import numpy as np
import torch
import torch.nn as nn

from v2c_drake.gnet.classifier import Classifier, ClassifierConfig
from v2c_drake.gnet.colour_mask import classifier_input, colour_mask
from v2c_drake.gnet.grasp import (Cluster, Grasp, find_clusters, find_clusters_by_label,
                                  merge_touching_pieces, scaled_min_cluster_pixels)
from v2c_drake.gnet.height_map import HEIGHT_SCALE_M, fill_holes, table_height_map
from v2c_drake.gnet.segnet import SegNet, SegNetConfig
from v2c_drake.gnet.upsample import full_size_segmentation
from v2c_drake.kit.weights import load_weights, save_weights
from v2c_drake.labels import CATEGORY_NAMES, NUM_CLASSES

INPUT_CHANNELS = {"rgbd": 4, "rgb": 3}
TRAIN_HINT = "train one with `v2c train gnet --data DIR --out FILE`"


@dataclass(frozen=True)
class GNetConfig:
    input: str = "rgbd"  # "rgbd" (the paper's GNet-RGBD) or "rgb" (GNet-RGB)
    segnet: SegNetConfig | None = None  # None: SegNetConfig() with in_channels to match input
    classifier: ClassifierConfig = field(default_factory=ClassifierConfig)
    resolution: tuple[int, int] = (180, 240)  # (H, W) the network runs at; images are resized
    # from their full size (360x480) and the masks resized back
    split_by_category: bool = False  # with 18 classes: cluster each category's pixels apart
    # (touching objects stay apart) instead of the binary mask's clusters (the paper)

    def __post_init__(self):
        if self.input not in INPUT_CHANNELS:
            raise ValueError(f"input {self.input!r} must be one of {sorted(INPUT_CHANNELS)}")
        channels = INPUT_CHANNELS[self.input]
        if self.segnet is None:
            object.__setattr__(self, "segnet", SegNetConfig(in_channels=channels))
        if self.segnet.in_channels != channels:
            raise ValueError(f"input {self.input!r} needs segnet.in_channels {channels}, got {self.segnet.in_channels}")
        if self.segnet.num_classes not in (2, NUM_CLASSES + 1):
            raise ValueError(f"segnet.num_classes must be 2 or {NUM_CLASSES + 1}, got {self.segnet.num_classes}")
        if self.split_by_category and self.segnet.num_classes != NUM_CLASSES + 1:
            raise ValueError(f"split_by_category needs segnet.num_classes {NUM_CLASSES + 1}")
        if self.classifier.num_classes != NUM_CLASSES:
            raise ValueError(f"classifier.num_classes must be {NUM_CLASSES}, got {self.classifier.num_classes}")
        object.__setattr__(self, "resolution", tuple(int(v) for v in self.resolution))

    @property
    def per_category(self) -> bool:
        """True when the segmentation labels each pixel with its category (18 classes)."""
        return self.segnet.num_classes == NUM_CLASSES + 1

    @classmethod
    def from_dict(cls, d: dict) -> GNetConfig:
        """Inverse of ``dataclasses.asdict``; unknown keys raise TypeError."""
        tuples = lambda sub: {k: tuple(v) if isinstance(v, list) else v for k, v in sub.items()}
        return cls(
            input=d["input"],
            segnet=SegNetConfig(**tuples(d["segnet"])),
            classifier=ClassifierConfig(**tuples(d["classifier"])),
            resolution=tuple(d["resolution"]),
            split_by_category=bool(d.get("split_by_category", False)),
        )


def preprocess(
    rgb: np.ndarray,
    depth: np.ndarray | None = None,
    *,
    input: str = "rgbd",
    resolution: tuple[int, int] | None = (180, 240),
) -> torch.Tensor:
    """Camera image -> network input (C, h, w) float32 in [0, 1]; the one way to do it.

    ``rgb``: HxWx3 uint8. ``depth``: HxW float metres (needed for "rgbd", ignored for "rgb").
    Channels: R, G, B = rgb / 255, then D = ``table_height_map(fill_holes(depth))`` / 0.15 m
    clipped to [0, 1], holes too wide to fill 0.
    ``resolution``: (h, w) to resize to, or None to keep HxW.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be HxWx3 uint8, got {rgb.shape} {rgb.dtype}")
    H, W = rgb.shape[:2]
    h, w = (H, W) if resolution is None else resolution
    resize = (h, w) != (H, W)
    if resize:
        rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
    channels = [torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1).float().div_(255.0)]  # (3, h, w)
    if input == "rgbd":
        if depth is None:
            raise ValueError("an 'rgbd' GNet needs a depth image")
        depth = np.asarray(depth, dtype=np.float32)
        if depth.shape != (H, W):
            raise ValueError(f"depth {depth.shape} and rgb {(H, W)} differ in size")
        depth = fill_holes(np.where(np.isfinite(depth) & (depth > 0), depth, 0.0))
        if resize:
            depth = cv2.resize(depth, (w, h), interpolation=cv2.INTER_NEAREST)
        d = np.clip(table_height_map(depth) / HEIGHT_SCALE_M, 0.0, 1.0).astype(np.float32)
        channels.append(torch.from_numpy(d)[None])  # (1, h, w)
    elif input != "rgb":
        raise ValueError(f"input {input!r} must be 'rgbd' or 'rgb'")
    return torch.cat(channels, dim=0)


def segmentation_target(
    labels: np.ndarray, num_classes: int = 2, resolution: tuple[int, int] | None = (180, 240)
) -> torch.Tensor:
    """Per-pixel label image (HxW ints, 0 = background, class index = position in CATEGORY_NAMES
    + 1) -> (h, w) long target of the segmentation loss (``gnet.train.JointLoss``): object = 1
    when ``num_classes`` is 2, the class index when it is 18. Resized with nearest neighbour."""
    labels = np.asarray(labels)
    if resolution is not None and labels.shape != tuple(resolution):
        labels = cv2.resize(labels.astype(np.uint8), resolution[::-1], interpolation=cv2.INTER_NEAREST)
    target = (labels > 0) if num_classes == 2 else labels
    return torch.from_numpy(target.astype(np.int64))


def cluster_categories(logits: torch.Tensor, clusters: list[Cluster]) -> torch.Tensor:
    """Each cluster's category probabilities (N, 17) from 18-class segmentation logits (18, h, w)
    and N >= 1 clusters of one full-size image: the softmax over the 17 categories averaged over
    the cluster's pixels (each read at its nearest network-resolution pixel), normalised."""
    H, W = clusters[0].mask.shape
    h, w = logits.shape[1:]
    categories = logits.softmax(0)[1:]  # (17, h, w)
    means = []
    for c in clusters:
        rows, cols = np.nonzero(c.mask)  # full-size pixels -> their network-resolution pixel
        means.append(categories[:, torch.from_numpy(rows * h // H), torch.from_numpy(cols * w // W)].mean(1))
    probs = torch.stack(means)  # (N, 17)
    return probs / probs.sum(1, keepdim=True)


@dataclass(frozen=True)
class Detection:
    """What GNet finds in one image, all at the image's full size.

    ``grasps``: one per cluster, largest first, labelled by the classifier.
    ``object_mask``: HxW bool, the segmentation (any object). ``colour_mask``: HxWx3 uint8, the
    image where ``object_mask`` is set, zero elsewhere (paper eq. 2).
    """

    grasps: list[Grasp]
    object_mask: np.ndarray
    colour_mask: np.ndarray


class GNet(nn.Module):
    def __init__(self, config: GNetConfig = GNetConfig()):
        super().__init__()
        self.config = config
        self.segnet = SegNet(config.segnet)
        self.classifier = Classifier(config.classifier)

    def preprocess(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> torch.Tensor:
        """``preprocess`` with this network's input kind and resolution: (C, h, w)."""
        return preprocess(rgb, depth, input=self.config.input, resolution=self.config.resolution)

    def forward(self, images: torch.Tensor, crops: torch.Tensor | None = None):
        """images (B, C, h, w), crops (N, 3, S, S) -> seg logits (B, K, h, w), class logits (N, 17)."""
        seg = self.segnet(images)
        cls = self.classifier(crops) if crops is not None and len(crops) else None
        return seg, cls

    @contextlib.contextmanager
    def _evaluating(self):
        """Eval mode for the block, the module's training flag restored afterwards."""
        was_training = self.training
        self.eval()
        try:
            yield
        finally:
            self.train(was_training)

    @torch.no_grad()
    def segment(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> tuple[np.ndarray, list[Cluster]]:
        """The object mask (HxW bool) of one image and its clusters (noise dropped), at the
        image's full size; rgb HxWx3 uint8, depth HxW float32 metres (None for "rgb"). Runs in
        eval mode (the module's training flag is restored afterwards)."""
        object_mask, clusters, _ = self._segment(rgb, depth)
        return object_mask, clusters

    def _segment(self, rgb: np.ndarray, depth: np.ndarray | None) -> tuple[np.ndarray, list[Cluster], torch.Tensor]:
        """``segment``'s mask and clusters, and the segmentation logits (K, h, w) they came from."""
        with self._evaluating():
            H, W = rgb.shape[:2]
            x = self.preprocess(rgb, depth)[None]  # (1, C, h, w)
            logits = self.segnet(x)[0].contiguous()  # (K, h, w)
            object_mask, category = full_size_segmentation(logits, (H, W))  # P(some object) > 1/2
            min_px = scaled_min_cluster_pixels(H, W)
            if self.config.split_by_category:  # each object pixel gets its most likely category
                return object_mask, find_clusters_by_label(category, min_px), logits
            return object_mask, find_clusters(object_mask, min_px), logits

    def crops(self, rgb: np.ndarray, clusters: list[Cluster]) -> torch.Tensor:
        """The classifier's inputs (N, 3, S, S) for the clusters of one rgb image."""
        size = self.config.classifier.input_size
        return torch.stack([classifier_input(rgb, c.mask, size) for c in clusters])

    @torch.no_grad()
    def detect(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> Detection:
        """Grasps in one image: rgb HxWx3 uint8, depth HxW float32 metres (None for "rgb").

        Runs in eval mode (the module's training flag is restored afterwards).
        """
        object_mask, clusters, logits = self._segment(rgb, depth)
        grasps = []
        if clusters:
            with self._evaluating():
                log_probs = self.classifier(self.crops(rgb, clusters)).log_softmax(-1)  # (N, 17)
            if self.config.per_category:  # the two experts' product, normalised
                log_probs = log_probs + cluster_categories(logits, clusters).clamp_min(1e-12).log()
            scores, classes = log_probs.softmax(-1).max(-1)  # (N,), (N,)
            labelled = [(c, CATEGORY_NAMES[k], float(s)) for c, k, s in zip(clusters, classes.tolist(), scores.tolist())]
            if self.config.split_by_category:
                labelled = merge_touching_pieces(labelled, scaled_min_cluster_pixels(*rgb.shape[:2]))
            grasps = [dataclasses.replace(c.grasp, label=name, score=score) for c, name, score in labelled]
        return Detection(grasps, object_mask, colour_mask(rgb, object_mask))

    def save(self, path: str | os.PathLike, recipe: dict | None = None) -> None:
        """Write the weights file (``kit.weights.save_weights``) to ``path`` atomically; ``recipe``:
        the recipe dict it was trained by, if any."""
        save_weights(path, self, recipe)

    @classmethod
    def load(cls, path: str | os.PathLike) -> GNet:
        """A GNet from a ``save``d weights file, in eval mode; InputError if missing or unreadable."""
        return load_weights(path, lambda config: cls(GNetConfig.from_dict(config)), "GNet", TRAIN_HINT)
