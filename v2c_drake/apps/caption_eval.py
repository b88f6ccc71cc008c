"""`v2c eval caption`: CNet and the V2C baseline side by side on demo clips (paper Table II).

Both models caption the same clips (greedy decoding) from the same cached features; each gets
coco-caption's Bleu_1..4, METEOR, ROUGE_L and CIDEr (``metrics.caption_scores``, one reference
per clip: its command) and the command accuracy (``metrics.command_accuracy``: exact, and per
slot hand, verb, object, target).

With ``rectify`` every clip is first warped to the table seen from above (``calibration.TableView``,
the station's demo camera's view) by its camera's calibrated pose (``RECTIFY``): "recorded", the
pose the clip was rendered from (a camera calibrated again after it moved); "board", the pose the
scenario's calibration board gives in an image from that pose (``calibration.estimate_camera_pose``
on ``demo_data.render_board_view``); "none", the frames as filmed (the camera's pose unknown).
"""

from __future__ import annotations

import pathlib

import torch

from v2c_drake.apps.demo_data import render_board_view
from v2c_drake.calibration import Rectifier, estimate_camera_pose
from v2c_drake.cnet.backbones import check_backbone_weights
from v2c_drake.cnet.features import extract_features, vdm_features
from v2c_drake.cnet.inference import predict
from v2c_drake.cnet.metrics import SCORE_NAMES, caption_scores, command_accuracy
from v2c_drake.cnet.model import CNet, model_name
from v2c_drake.data.demo_clips import clip_record, load_split
from v2c_drake.errors import InputError
from v2c_drake.paths import DEFAULT_SCENARIO, SHIPPED_WEIGHTS
from v2c_drake.planning.grasp_pose import CameraModel
from v2c_drake.progress import progress_bar
from v2c_drake.scenario import load_scenario
from v2c_drake.synth.demos import filmed_from

PAPER = {"cnet": (0.510, 0.465, 0.775, 4.676), "v2c": (0.136, 0.365, 0.593, 1.437)}
MODEL_LABELS = {"cnet": "CNet", "cnet_map": "CNet-map", "v2c": "V2C"}  # model.MODELS' names in tables
RECTIFY = ("none", "recorded", "board")


def clip_rectifiers(data: pathlib.Path, clips, rectify: str, progress: bool = False):
    """(``rectify``, clip id -> ``calibration.Rectifier``) for ``extract_features``, or None for
    "none" (module docstring). The camera and the board are the default scenario's (the station's
    demo camera, which films every data set's clips)."""
    if rectify not in RECTIFY:
        raise InputError(f"--rectify {rectify}: allowed {', '.join(RECTIFY)}")
    if rectify == "none":
        return None
    scenario = load_scenario(DEFAULT_SCENARIO)
    camera = scenario.demo_camera
    K = CameraModel.from_config(camera).K
    poses = {}
    for clip in progress_bar(clips, desc=f"camera poses ({rectify})", unit="clip", disable=not progress):
        X_WC = filmed_from(clip_record(data, clip.clip_id), camera)
        if rectify == "board":
            found = estimate_camera_pose(render_board_view(scenario, X_WC), K, scenario.calibration_board)
            if found is None:
                raise InputError(f"{data}: clip {clip.clip_id}: the calibration board is not in its camera's view")
            X_WC = found.X_WC
        poses[clip.clip_id] = Rectifier(K, X_WC)
    return rectify, poses


def evaluate_captions(data: str | pathlib.Path, split: str = "test",
                      cnet_weights: str | pathlib.Path = SHIPPED_WEIGHTS["cnet"],
                      v2c_weights: str | pathlib.Path = SHIPPED_WEIGHTS["v2c"],
                      encoder_weights: str | pathlib.Path = SHIPPED_WEIGHTS["frame_encoder"],
                      masker: str = "gnet", progress: bool = True, device: str | torch.device = "cpu",
                      backbone_weights: str | pathlib.Path | None = None,
                      masker_weights: str | pathlib.Path | None = None, rectify: str = "none") -> dict:
    """{"cnet": {...}, "v2c": {...}, "clips": N, "split", "masker"}: per model its ``model``
    name (``model.MODELS``: ``cnet_weights`` may hold CNet-map), the caption scores, ``exact``,
    per-slot accuracies and ``parsed``; the backbone each model reads (the
    frame encoder ``encoder_weights``, or an ImageNet one from ``backbone_weights``) and the
    caption models run on ``device``; the "gnet" masker is GNet-RGB's ``masker_weights`` (None:
    the shipped ones); ``rectify`` (``RECTIFY``) as the module docstring says."""
    clips = load_split(data, split)
    rectifiers = clip_rectifiers(pathlib.Path(data), clips, rectify, progress)
    weights = {"cnet": cnet_weights, "v2c": v2c_weights}
    nets = {name: CNet.load(path).to(device) for name, path in weights.items()}
    for name, net in nets.items():  # before any features are computed
        check_backbone_weights(net.config.backbone, net.config.backbone_sha256, backbone_weights, weights[name],
                               frame_encoder=encoder_weights)
    references = {c.clip_id: [c.command] for c in clips}
    results: dict = {"split": split, "clips": len(clips), "masker": masker, "rectify": rectify}
    for name, net in nets.items():
        backbone = net.config.backbone
        features = extract_features(data, encoder_weights, masker, progress, split=split, device=device,
                                    backbone=backbone, backbone_weights=backbone_weights if backbone != "ours" else None,
                                    masker_weights=masker_weights, rectifiers=rectifiers)
        index = {cid: i for i, cid in enumerate(features["clip_ids"])}
        rows = torch.tensor([index[c.clip_id] for c in clips])
        sentences = predict(net, features["frames"][rows], vdm_features(features, net.config)[rows])
        predictions = {c.clip_id: s for c, s in zip(clips, sentences)}
        scores = caption_scores(predictions, references)
        scores.update(command_accuracy(predictions, references))
        results[name] = {"model": model_name(net.config), **scores}
    return results


def format_table(results: dict) -> str:
    """The results as the paper's Table II, with exact and per-slot command accuracy."""
    names = [MODEL_LABELS[results[m]["model"]] for m in ("cnet", "v2c")]
    lines = [f"Captioning on {results['clips']} {results['split']} clips "
             f"(VDM masks: {results['masker']}; rectified: {results.get('rectify', 'none')})",
             f"{'':<10}" + "".join(f"{n:>10}" for n in names) + "   paper CNet / V2C"]
    paper_index = {"Bleu_4": 0, "METEOR": 1, "ROUGE_L": 2, "CIDEr": 3}
    for key in (*SCORE_NAMES, "exact", "hand", "verb", "object", "target"):
        row = f"{key:<10}" + "".join(f"{results[m][key]:>10.3f}" for m in ("cnet", "v2c"))
        if key in paper_index:
            k = paper_index[key]
            row += f"   {PAPER['cnet'][k]:.3f} / {PAPER['v2c'][k]:.3f}"
        lines.append(row)
    return "\n".join(lines)
