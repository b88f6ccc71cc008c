"""`v2c eval caption`: CNet and the V2C baseline side by side on demo clips (paper Table II).

Both models caption the same clips (greedy decoding) from the same cached features; each gets
coco-caption's Bleu_1..4, METEOR, ROUGE_L and CIDEr (``metrics.caption_scores``, one reference
per clip: its command) and the command accuracy (``metrics.command_accuracy``: exact, and per
slot hand, verb, object, target).
"""

from __future__ import annotations

import pathlib

import torch

from v2c_drake.cnet.backbones import check_backbone_weights
from v2c_drake.cnet.features import extract_features, vdm_features
from v2c_drake.cnet.inference import predict
from v2c_drake.cnet.metrics import SCORE_NAMES, caption_scores, command_accuracy
from v2c_drake.cnet.model import CNet, model_name
from v2c_drake.data.demo_clips import load_split
from v2c_drake.paths import SHIPPED_WEIGHTS

PAPER = {"cnet": (0.510, 0.465, 0.775, 4.676), "v2c": (0.136, 0.365, 0.593, 1.437)}
MODEL_LABELS = {"cnet": "CNet", "cnet_map": "CNet-map", "v2c": "V2C"}  # model.MODELS' names in tables


def evaluate_captions(data: str | pathlib.Path, split: str = "test",
                      cnet_weights: str | pathlib.Path = SHIPPED_WEIGHTS["cnet"],
                      v2c_weights: str | pathlib.Path = SHIPPED_WEIGHTS["v2c"],
                      encoder_weights: str | pathlib.Path = SHIPPED_WEIGHTS["frame_encoder"],
                      masker: str = "gnet", progress: bool = True, device: str | torch.device = "cpu",
                      backbone_weights: str | pathlib.Path | None = None,
                      masker_weights: str | pathlib.Path | None = None) -> dict:
    """{"cnet": {...}, "v2c": {...}, "clips": N, "split", "masker"}: per model its ``model``
    name (``model.MODELS``: ``cnet_weights`` may hold CNet-map), the caption scores, ``exact``,
    per-slot accuracies and ``parsed``; the backbone each model reads (the
    frame encoder ``encoder_weights``, or an ImageNet one from ``backbone_weights``) and the
    caption models run on ``device``; the "gnet" masker is GNet-RGB's ``masker_weights`` (None:
    the shipped ones)."""
    clips = load_split(data, split)
    weights = {"cnet": cnet_weights, "v2c": v2c_weights}
    nets = {name: CNet.load(path).to(device) for name, path in weights.items()}
    for name, net in nets.items():  # before any features are computed
        check_backbone_weights(net.config.backbone, net.config.backbone_sha256, backbone_weights, weights[name],
                               frame_encoder=encoder_weights)
    references = {c.clip_id: [c.command] for c in clips}
    results: dict = {"split": split, "clips": len(clips), "masker": masker}
    for name, net in nets.items():
        backbone = net.config.backbone
        features = extract_features(data, encoder_weights, masker, progress, split=split, device=device,
                                    backbone=backbone, backbone_weights=backbone_weights if backbone != "ours" else None,
                                    masker_weights=masker_weights)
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
             f"(VDM masks: {results['masker']})",
             f"{'':<10}" + "".join(f"{n:>10}" for n in names) + "   paper CNet / V2C"]
    paper_index = {"Bleu_4": 0, "METEOR": 1, "ROUGE_L": 2, "CIDEr": 3}
    for key in (*SCORE_NAMES, "exact", "hand", "verb", "object", "target"):
        row = f"{key:<10}" + "".join(f"{results[m][key]:>10.3f}" for m in ("cnet", "v2c"))
        if key in paper_index:
            k = paper_index[key]
            row += f"   {PAPER['cnet'][k]:.3f} / {PAPER['v2c'][k]:.3f}"
        lines.append(row)
    return "\n".join(lines)
