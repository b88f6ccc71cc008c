"""Clip features for the caption models: F(I_t) of 30 sampled frames, F(V) of the VDM views
and of the whole VDM.

``video_inputs`` samples a clip's frames and makes its VDM and two VDM views (``vdm.vdm_views``)
from the first and last frame's object masks (``maskers``); ``encode_clip`` runs them through the
frozen backbone (the project's frame encoder, or VGG16 or Inception-v3: ``backbones``). A caption
model reads the views' features or the VDM's (``vdm_features``, by its ``vdm_input``).
``extract_features`` does that for every clip of a data set once and caches the result in
``DIR/features_<masker>.pt`` (``features_<masker>_<backbone>.pt`` for an ImageNet backbone; with
``features_key``: a different backbone, its weights, the view code or GNet-RGB recomputes it).
"""

from __future__ import annotations

import hashlib
import os
import pathlib
import sys

import numpy as np
import torch

from v2c_drake.calibration import Rectifier
from v2c_drake.cnet import vdm as vdm_module
from v2c_drake.cnet.backbones import make_backbone, weights_digest
from v2c_drake.cnet.maskers import GNET_RGB_WEIGHTS, MASKERS, make_masker
from v2c_drake.cnet.model import CaptionConfig, uniform_frame_indices
from v2c_drake.cnet.vdm import vdm_views
from v2c_drake.data.demo_clips import instance_masks, load_split
from v2c_drake.data.iit_v2c import Clip
from v2c_drake.io import atomic_path
from v2c_drake.paths import SHIPPED_WEIGHTS
from v2c_drake.progress import progress_bar
from v2c_drake.video import read_video

CACHE_KEYS = ("key", "masker", "clip_ids", "frames", "vdm", "vdm_map")  # what extract_features writes


def clip_inputs(data: pathlib.Path, clip: Clip, masker_name: str, num_frames: int = 30,
                masker_weights: str | os.PathLike | None = None,
                rectifier: Rectifier | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A clip's ``num_frames`` uniformly sampled frames uint8 (T, H, W, 3), its VDM (H, W, 3)
    and VDM views (2, S, S, 3) (``vdm.vdm_views``) from its annotated first and last frame (the
    "gnet" masker with GNet-RGB's ``masker_weights``, None: the shipped ones); with a
    ``rectifier`` (the clip's calibrated camera) every frame, and the true masks, warped to the
    table seen from above first (``calibration.TableView``)."""
    frames, _ = read_video(data / "clips" / f"{clip.clip_id}.mp4")
    first, last = instance_masks(data, clip.clip_id) if masker_name == "ground_truth" else (None, None)
    if rectifier is not None:
        frames = np.stack([rectifier(frame) for frame in frames])
        if first is not None:
            first, last = rectifier(first, labels=True), rectifier(last, labels=True)
    return video_inputs(frames[clip.first_frame:clip.last_frame + 1],
                        make_masker(masker_name, first, last, weights=masker_weights), num_frames)


def video_inputs(frames: np.ndarray, masker, num_frames: int = 30) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sampled frames (T, H, W, 3), the VDM (H, W, 3) and the VDM views (2, S, S, 3) of a whole
    video's frames (T, H, W, 3), object masks of the first and last frame from ``masker``."""
    return frames[uniform_frame_indices(len(frames), num_frames)], *clip_views(frames[0], frames[-1], masker)


def clip_views(first: np.ndarray, last: np.ndarray, masker) -> tuple[np.ndarray, np.ndarray]:
    """``vdm.vdm_views`` of a clip's first and last frame, masks from ``masker``: the VDM
    (H, W, 3) and the views (2, S, S, 3)."""
    return vdm_views(first, last, masker.object_mask(first, "first"), masker.object_mask(last, "last"))


def encode_clip(extractor, sampled: np.ndarray, vdm: np.ndarray,
                views: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """F(I_t) of the sampled frames (T, D), F(V) of the views (2D,): the moved view's and the
    target view's features side by side, and F(V) of the whole VDM (D,)."""
    return extractor(sampled), extractor(views).flatten(), extractor(vdm).flatten()


def vdm_features(features: dict, config: CaptionConfig) -> torch.Tensor:
    """The VDM features a caption model of ``config`` reads from ``extract_features``' result:
    the views' "vdm" (N, 2D) or, for ``vdm_input`` "map", the whole VDM's "vdm_map" (N, D)."""
    return features["vdm_map" if config.vdm_input == "map" else "vdm"]


def _digest(path: str | os.PathLike) -> str:
    return weights_digest(path)[:16]


def features_key(encoder_path: pathlib.Path, masker_name: str, backbone: str = "ours",
                 backbone_weights: str | os.PathLike | None = None,
                 masker_weights: str | os.PathLike | None = None) -> str:
    """What cached clip features depend on besides the clips: the backbone and its weights
    (for "ours" the frame encoder's file ``encoder_path``; for an ImageNet backbone
    ``backbone_weights``, None meaning its seeded random initialisation), the code that cuts
    the VDM views (``cnet/vdm.py``) and, for the "gnet" masker, GNet-RGB's weights
    (``masker_weights``, None: the shipped ones). A change to any of them makes
    ``extract_features`` compute the features again."""
    if backbone == "ours":
        parts = [_digest(encoder_path)]
    else:
        parts = [backbone, "random" if backbone_weights is None else _digest(backbone_weights)]
    parts.append(_digest(vdm_module.__file__))
    if masker_name == "gnet":
        parts.append(_digest(GNET_RGB_WEIGHTS if masker_weights is None else masker_weights))
    return "-".join(parts)


def read_cache(path: pathlib.Path) -> dict | None:
    """The feature cache at ``path`` (tensors only: ``torch.load(weights_only=True)``, never
    unpickled), or None when there is none or it is unreadable or incomplete: a cache is
    disposable, so a broken one is named on stderr and computed again."""
    if not path.is_file():
        return None
    try:
        cached = torch.load(path, map_location="cpu", weights_only=True)
        if not all(k in cached for k in CACHE_KEYS) or len(cached["clip_ids"]) != len(cached["frames"]):
            raise ValueError("keys or rows missing")
    except Exception as error:  # noqa: BLE001 - whatever is wrong with it, it is computed again
        print(f"{path}: unreadable feature cache ({type(error).__name__}); computing the features "
              f"again", file=sys.stderr)
        return None
    return cached


def extract_features(data: str | pathlib.Path, encoder_path: str | pathlib.Path = SHIPPED_WEIGHTS["frame_encoder"],
                     masker: str = "gnet", progress: bool = True, split: str = "all",
                     device: str | torch.device = "cpu", backbone: str = "ours",
                     backbone_weights: str | os.PathLike | None = None,
                     masker_weights: str | os.PathLike | None = None,
                     rectifiers: tuple[str, dict[str, Rectifier]] | None = None) -> dict:
    """{"clip_ids", "frames" (N, 30, D), "vdm" (N, 2D) (the views), "vdm_map" (N, D) (the whole
    VDM), all float32, "masker"} for the clips of
    ``split``, by ``backbone`` (``backbones.make_backbone``: "ours" reads ``encoder_path``, an
    ImageNet one ``backbone_weights``), cached in ``DIR/features_<masker>[_<backbone>].pt``: a
    cache with the same ``features_key`` (backbone weights, masker weights, view code) that holds
    every clip asked for is reused, anything else is recomputed, the backbone running on
    ``device`` (the features come back on the CPU; the object masks are made on the CPU, by
    GNet-RGB's ``masker_weights`` for the "gnet" masker, None: the shipped ones). ``rectifiers``:
    (a name for where the poses came from, clip id -> its camera's ``Rectifier``): every clip's
    frames are rectified by its own first (``clip_inputs``), cached apart in
    ``features_<masker>[_<backbone>]_<name>.pt``, keyed by the poses too."""
    data, encoder_path = pathlib.Path(data), pathlib.Path(encoder_path)
    if masker not in MASKERS:
        raise ValueError(f"masker {masker!r}: expected one of {', '.join(MASKERS)}")
    masker_name = masker
    extractor = make_backbone(backbone, backbone_weights, frame_encoder=encoder_path if backbone == "ours" else None,
                              device=device)
    if masker_name == "gnet" and masker_weights is not None:  # a missing file: named before any work
        make_masker("gnet", weights=masker_weights)
    key = features_key(encoder_path, masker_name, backbone, backbone_weights, masker_weights)
    stem = f"features_{masker_name}" if backbone == "ours" else f"features_{masker_name}_{backbone}"
    clips = load_split(data, split)
    ids = [c.clip_id for c in clips]
    by_clip = {}
    if rectifiers is not None:
        name, by_clip = rectifiers
        stem += f"_{name}"
        key += "-" + hashlib.sha256("".join(by_clip[cid].key() for cid in ids).encode()).hexdigest()[:16]
    cache = data / f"{stem}.pt"
    cached = read_cache(cache)
    if cached is not None and cached["key"] == key:
        where = {cid: i for i, cid in enumerate(cached["clip_ids"])}
        if all(cid in where for cid in ids):
            rows = torch.tensor([where[cid] for cid in ids])
            return {"clip_ids": ids, "masker": masker_name,
                    **{name: cached[name][rows].float() for name in ("frames", "vdm", "vdm_map")}}
    rows = [tuple(f.half() for f in encode_clip(extractor, *clip_inputs(data, clip, masker_name,
                                                                        masker_weights=masker_weights,
                                                                        rectifier=by_clip.get(clip.clip_id))))
            for clip in progress_bar(clips, desc=f"features ({masker_name} masks)", unit="clip",
                                     disable=not progress)]
    features = {"key": key, "masker": masker_name, "clip_ids": ids,  # (N, 30, D), (N, 2D), (N, D)
                **{name: torch.stack([row[k] for row in rows]) for k, name in enumerate(("frames", "vdm", "vdm_map"))}}
    with atomic_path(cache) as tmp:
        torch.save(features, tmp)
    return {"clip_ids": ids, "masker": masker_name,
            **{name: features[name].float() for name in ("frames", "vdm", "vdm_map")}}

