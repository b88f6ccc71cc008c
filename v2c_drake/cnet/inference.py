"""Captioning a video at run time: sampled frames and VDM views -> frame encoder -> CNet or V2C.

Nothing here trains: ``VideoCaptioner`` (used by CNetSystem) and ``caption_video`` (`v2c
caption`) load shipped or given weights and decode greedily. ``VideoCaptioner.caption_clip``
also returns the VDM and the two views it encoded (``VdmViews``), for showing.
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np
import torch

from v2c_drake.cnet.backbones import check_backbone_weights, make_backbone
from v2c_drake.cnet.encoder import FeatureExtractor
from v2c_drake.cnet.features import encode_clip, vdm_features
from v2c_drake.cnet.maskers import make_masker
from v2c_drake.cnet.model import CNet, uniform_frame_indices
from v2c_drake.cnet.vdm import vdm_views
from v2c_drake.data.demo_clips import instance_masks
from v2c_drake.errors import InputError
from v2c_drake.paths import SHIPPED_WEIGHTS
from v2c_drake.video import read_video


def predict(net: CNet, frames: torch.Tensor, vdm: torch.Tensor, batch_size: int = 256) -> list[str]:
    """Greedy captions of cached features (N, 30, D) and (N, 2D), on the device of ``net``."""
    device = next(net.parameters()).device
    out = []
    for i in range(0, len(frames), batch_size):
        v = vdm[i:i + batch_size].to(device) if net.config.use_vdm else None
        out += net.caption(frames[i:i + batch_size].to(device), v)
    return out


@dataclasses.dataclass(frozen=True)
class VdmViews:
    """What the VDM of a clip showed: ``vdm`` uint8 (H, W, 3), the ``vdm.video_difference_map``
    of the first and last frame's colour masks, and ``views`` uint8 (2, S, S, 3), the moved view
    and the target view (``vdm.vdm_views``); the caption model encoded one of them
    (``CaptionConfig.vdm_input``).

    Immutable (read-only arrays), so a copy is the value itself (as Drake copies abstract state).
    """

    vdm: np.ndarray
    views: np.ndarray

    def __post_init__(self):
        for name in ("vdm", "views"):
            array = np.array(getattr(self, name), np.uint8)
            array.flags.writeable = False
            object.__setattr__(self, name, array)

    def __deepcopy__(self, memo) -> VdmViews:
        return self


def load_caption_model(weights: str | pathlib.Path, encoder_weights: str | pathlib.Path,
                       backbone_weights: str | pathlib.Path | None = None,
                       device: str | torch.device = "cpu") -> tuple[CNet, FeatureExtractor]:
    """A CNet or V2C weights file and the backbone it reads (its ``config.backbone``): the frame
    encoder ``encoder_weights`` for "ours", else VGG16 or Inception-v3 from ``backbone_weights``
    (None: the seeded random initialisation), which must be those it was trained with
    (``backbones.check_backbone_weights``); both on ``device``."""
    net = CNet.load(weights).to(device)
    name = net.config.backbone
    check_backbone_weights(name, net.config.backbone_sha256, backbone_weights, weights, frame_encoder=encoder_weights)
    extractor = make_backbone(name, backbone_weights if name != "ours" else None,
                              frame_encoder=encoder_weights if name == "ours" else None, device=device)
    return net, extractor


class VideoCaptioner:
    """A whole video's frames uint8 (T, H, W, 3) -> its command sentence: 30 sampled frames and
    the VDM views of the first and last frame (masks from ``masker``) through the backbone
    ``extractor`` (the frame encoder, or an ImageNet network), then greedy decoding by a CNet or
    V2C model; the backbone and the model run where their weights are."""

    def __init__(self, net: CNet, extractor: FeatureExtractor, masker):
        self.net = net
        self.extractor = extractor
        self.masker = masker

    @classmethod
    def load(cls, weights: str | pathlib.Path = SHIPPED_WEIGHTS["cnet"],
             encoder_weights: str | pathlib.Path = SHIPPED_WEIGHTS["frame_encoder"], masker=None,
             scale: float | None = None, device: str | torch.device = "cpu",
             backbone_weights: str | pathlib.Path | None = None,
             masker_weights: str | pathlib.Path | None = None) -> VideoCaptioner:
        """From weight files (``load_caption_model``), the networks on ``device``; ``masker``
        None means GNet-RGB's (``masker_weights``, None: the shipped ones; an InputError naming
        the file without its weights) at ``scale`` (``maskers.demo_to_robot_scale`` of the
        cameras; None: the data sets')."""
        net, extractor = load_caption_model(weights, encoder_weights, backbone_weights, device)
        if masker is None:
            masker = make_masker("gnet", scale=scale, weights=masker_weights)
        return cls(net, extractor, masker)

    def caption_clip(self, frames: np.ndarray) -> tuple[str, VdmViews]:
        """The sentence of ``frames`` and the VDM and views it was made from (each mask once)."""
        first, last = frames[0], frames[-1]
        first_mask = self.masker.object_mask(first, "first")
        last_mask = self.masker.object_mask(last, "last")
        vdm, views = vdm_views(first, last, first_mask, last_mask)
        sampled = frames[uniform_frame_indices(len(frames), self.net.config.num_frames)]
        frame_features, views_features, map_features = encode_clip(self.extractor, sampled, vdm, views)
        features = {"vdm": views_features[None], "vdm_map": map_features[None]}
        sentence = predict(self.net, frame_features[None], vdm_features(features, self.net.config))[0]
        return sentence, VdmViews(vdm=vdm, views=views)

    def __call__(self, frames: np.ndarray) -> str:
        return self.caption_clip(frames)[0]


def caption_video(video: str | pathlib.Path, weights: str | pathlib.Path = SHIPPED_WEIGHTS["cnet"],
                  encoder_weights: str | pathlib.Path = SHIPPED_WEIGHTS["frame_encoder"],
                  masker: str = "gnet", device: str | torch.device = "cpu",
                  backbone_weights: str | pathlib.Path | None = None,
                  masker_weights: str | pathlib.Path | None = None) -> str:
    """The command sentence of a demonstration video file (mp4, avi), the frame encoder and the
    caption model on ``device``.

    The VDM's masks are GNet-RGB's (``masker`` "gnet", for a clip filmed as `v2c data demos`
    films them: ``maskers.dataset_scale``) or, for a clip made by `v2c data demos`, its
    ground-truth masks (``masker`` "ground_truth": ``<clip>_first.png``/``_last.png`` beside
    it). Missing weights or masks are an InputError naming the file."""
    video = pathlib.Path(video)
    frames, _ = read_video(video)
    masks = None
    if masker == "ground_truth":
        pngs = [video.with_name(f"{video.stem}_{w}.png") for w in ("first", "last")]
        if not all(p.is_file() for p in pngs):
            raise InputError(f"{video}: --masker ground_truth needs the clip's masks "
                             f"{pngs[0].name}, {pngs[1].name} beside it")
        masks = make_masker("ground_truth", *instance_masks(video.parent.parent, video.stem))
    return VideoCaptioner.load(weights, encoder_weights, masks, device=device,
                               backbone_weights=backbone_weights, masker_weights=masker_weights)(frames)

