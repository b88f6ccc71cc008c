"""Training CNet and the V2C baseline on demo clips (``synth.demos``) by recipes
(``EncoderRecipe``, ``CaptionRecipe``; the shipped networks' are ``configs/frame_encoder.yaml``,
``configs/cnet.yaml`` and ``configs/v2c.yaml``).

Three steps, each resumable:

1. ``train_encoder``: pre-trains the project's ``FrameEncoder`` on the training split's frames
   and VDM views (``vdm.vdm_views``) with the heads of ``ENCODER_HEADS`` (56 outputs): for a
   frame, which of the 17 categories are on the table (multi-label) and which hand is in view
   (none/right/left); for the moved view, which category moved, for the target view, onto/into
   which (softmax, "none" for wait). Each image supervises only its own heads
   (``encoder_loss``). AdamW with a one-cycle learning rate (``kit.optim.Schedule``). Written to
   ``models/weights/frame_encoder.pt``.
2. ``extract_features``: F(I_t) of the 30 uniformly sampled frames and F(V) (the two views'
   features side by side, and the whole VDM's: ``encode_clip``) of every clip, by
   the frozen encoder, cached once in ``DIR/features_<masker>.pt`` (with ``features_key``: a
   different encoder, view code or GNet-RGB recomputes it).
3. ``train_caption_model``: CNet (``use_vdm``; reading the views' or, ``vdm_input`` "map",
   the whole VDM's F(V)) or V2C by teacher forcing on the cached features
   (AdamW, weight decay 0.01, the learning rate falling from ``lr`` to 0 on a cosine over the
   epochs, gradients clipped to norm 5). After each epoch, the share of val-split clips whose
   greedy caption is their command exactly (``val_exact``: what epochs and designs are chosen
   by; the test split is for reporting only). On the 2,000-clip set's cached features that schedule
   and decay took CNet's held-out exact accuracy from 0.928 (constant-rate Adam) to 0.935-0.938.

Both trainers train by ``kit.fit`` (each adding its step, and CNet's its val exact), which
checkpoints every epoch to ``<out>.ckpt``, and a rerun resumes there, bit-exactly; the checkpoint
stays when the run ends, so a rerun with more epochs extends it (the schedule stretched). The VDM's
object masks come from ``maskers`` (``masker``: gnet, GNet-RGB's, or ground_truth, the clips'
rendered masks).

Both run on a device (the CPU, or a GPU with mixed precision) and, under torchrun, in several
processes, each taking its share of every batch (``kit.distributed.Process``), so that they train the
network one process would, to float rounding.
"""

from __future__ import annotations

import dataclasses
import pathlib
import time

import numpy as np
import torch
import torch.nn.functional as F

from v2c_drake import labels
from v2c_drake.cnet.backbones import backbone_digest
from v2c_drake.cnet.encoder import EncoderConfig, FrameEncoder, frames_to_tensor
from v2c_drake.cnet.features import clip_views, extract_features, features_key, vdm_features
from v2c_drake.cnet.inference import predict
from v2c_drake.cnet.maskers import MASKERS, make_masker
from v2c_drake.cnet.model import CaptionConfig, CNet, model_config, model_name
from v2c_drake.commands import HANDS, PAD_ID, encode, parse
from v2c_drake.data.demo_clips import clip_record, instance_masks, load_split
from v2c_drake.data.iit_v2c import Clip
from v2c_drake.errors import InputError
from v2c_drake.kit.checkpoints import checkpoint_path
from v2c_drake.kit.distributed import start_process
from v2c_drake.kit.fit import Batch, Phase, fit, start_run
from v2c_drake.kit.optim import OptimizerConfig, ScheduleConfig
from v2c_drake.kit.recipes import recipe_dict
from v2c_drake.kit.weights import save_weights
from v2c_drake.paths import SHIPPED_WEIGHTS, repo_relative, resolve
from v2c_drake.progress import progress_bar
from v2c_drake.video import read_video

K = labels.NUM_CLASSES
# the pre-training head's outputs: visible categories (17, multi-label); softmax heads: hand in
# view (none, righthand, lefthand), moved category and target category (0 none, else class index)
ENCODER_HEADS = {"visible": (0, K), "hand": (K, K + 3), "moved": (K + 3, 2 * K + 4),
                 "target": (2 * K + 4, 3 * K + 5)}
IGNORE = -100
# slim widths: pre-training and feature extraction must fit a shared 2-core CPU
ENCODER_CONFIG = EncoderConfig(input_size=80, widths=(8, 16, 32, 64), feature_dim=512,
                               num_classes=3 * K + 5)
DEMOS = "v2c data demos --out data/demos --clips 4000 --seed 0"
# the two sets the frame encoder and the caption networks train on (`--data data/demos data/demos_wide`)
CAPTION_DATA = DEMOS + "; v2c data demos --out data/demos_wide --clips 4000 --seed 1 --ranges wide"


@dataclasses.dataclass
class EncoderRecipe:
    """How the frame encoder is made. The defaults are the shipped one's, ``configs/frame_encoder.yaml``."""

    data: str = CAPTION_DATA  # the sets it assumes
    model: EncoderConfig = dataclasses.field(default_factory=lambda: dataclasses.replace(ENCODER_CONFIG))
    masker: str = "gnet"  # the VDM views' object masks (MASKERS)
    masker_weights: str = repo_relative(SHIPPED_WEIGHTS["gnet_rgb"])  # GNet-RGB's, for the "gnet" masker
    frames_per_clip: int = 3  # frames per training clip (and each VDM view 4 times)
    epochs: int = 8
    batch_size: int = 32  # images per step
    optimizer: OptimizerConfig = OptimizerConfig("adam", lr=3e-3, weight_decay=1e-4)
    schedule: ScheduleConfig = ScheduleConfig("one_cycle")
    seed: int = 0

    def __post_init__(self):
        _check(self.masker, self.epochs, self.batch_size)
        if self.model.num_classes != 3 * K + 5:
            raise ValueError(f"model.num_classes must be {3 * K + 5} (ENCODER_HEADS), got {self.model.num_classes}")
        if self.frames_per_clip < 1:
            raise ValueError(f"frames_per_clip must be >= 1, got {self.frames_per_clip}")


@dataclasses.dataclass
class CaptionRecipe:
    """How CNet (``model.use_vdm``) or V2C is made. The defaults are the shipped CNet's,
    ``configs/cnet.yaml``."""

    data: str = CAPTION_DATA  # the sets it assumes
    # model.backbone: the frame features' network ("ours", "vgg16", "inception_v3"; the model's
    # feature widths are the backbone's: ``model.with_backbone``)
    model: CaptionConfig = dataclasses.field(default_factory=lambda: model_config("cnet"))
    # backbone "ours": its weights (made first if missing)
    encoder: str = repo_relative(SHIPPED_WEIGHTS["frame_encoder"])
    backbone_weights: str | None = None  # an ImageNet backbone's torchvision state dict; None: random init
    masker: str = "gnet"  # the VDM views' object masks (MASKERS)
    masker_weights: str = repo_relative(SHIPPED_WEIGHTS["gnet_rgb"])  # GNet-RGB's, for the "gnet" masker
    epochs: int = 20
    batch_size: int = 32  # clips per step
    optimizer: OptimizerConfig = OptimizerConfig("adam", lr=2e-3, weight_decay=0.01)
    schedule: ScheduleConfig = ScheduleConfig("cosine", per="epoch")
    grad_clip: float = 5.0  # largest gradient norm of a step
    seed: int = 0

    def __post_init__(self):
        _check(self.masker, self.epochs, self.batch_size)
        if self.model.backbone == "ours" and self.backbone_weights is not None:
            raise ValueError("backbone_weights are for vgg16 or inception_v3; backbone 'ours' reads encoder")

    @property
    def name(self) -> str:
        """"cnet", "cnet_map" or "v2c" (``model.MODELS``)."""
        return model_name(self.model)


def _check(masker: str, epochs: int, batch_size: int) -> None:
    if masker not in MASKERS:
        raise ValueError(f"masker {masker!r}: allowed {', '.join(MASKERS)}")
    if epochs < 1 or batch_size < 1:
        raise ValueError(f"need epochs >= 1 and batch_size >= 1, got {epochs}, {batch_size}")


def _frame_targets(record: dict, frame_index: int) -> tuple[np.ndarray, list[int]]:
    visible = np.zeros(K, np.float32)
    for obj in record["objects"]:
        visible[labels.category(obj["category"]).class_index - 1] = 1
    hand = 1 + HANDS.index(record["hand"]) if record["hand_visible"][frame_index] else 0
    return visible, [hand, IGNORE, IGNORE]


def _vdm_targets(command: str) -> tuple[tuple[np.ndarray, list[int]], tuple[np.ndarray, list[int]]]:
    """Targets of the moved view (its category) and of the target view (the target's), 0 for none."""
    c = parse(command)
    moved = labels.category(c.obj).class_index if c.obj else 0
    target = labels.category(c.target).class_index if c.target else 0
    not_a_frame = np.full(K, np.nan, np.float32)
    return (not_a_frame, [IGNORE, moved, IGNORE]), (not_a_frame, [IGNORE, IGNORE, target])


def loss_counts(visible: torch.Tensor, classes: torch.Tensor) -> list[int]:
    """What each term of ``encoder_loss`` averages over, for these rows: the frames (rows of
    ``visible`` that are not NaN), then each softmax head's rows that are not IGNORE."""
    return [int((~torch.isnan(visible[:, 0])).sum()), *(int(n) for n in (classes != IGNORE).sum(0))]


def encoder_loss(logits: torch.Tensor, visible: torch.Tensor, classes: torch.Tensor,
                 counts: list[int] | None = None) -> torch.Tensor:
    """Pre-training loss of head outputs (B, 56): BCE of ``visible`` (B, 17; NaN rows are not
    frames and are skipped) plus the cross entropy of each softmax head against ``classes``
    (B, 3) = (hand, moved, target) ids, IGNORE where a head does not apply; each term the mean
    over its rows (``loss_counts``). ``counts``: the global batch's ``loss_counts`` when these
    rows are one process's share of it; each term is then weighted by the share's part of its
    rows, so that the shares' losses add up to the global batch's."""
    mine = loss_counts(visible, classes)
    counts = mine if counts is None else counts
    loss = logits[:0].sum()  # 0, in the graph even where no term has rows (an empty share)
    frames = ~torch.isnan(visible[:, 0])
    if mine[0]:
        lo, hi = ENCODER_HEADS["visible"]
        loss = loss + F.binary_cross_entropy_with_logits(logits[frames, lo:hi], visible[frames]) * (mine[0] / counts[0])
    for j, head in enumerate(("hand", "moved", "target")):
        lo, hi = ENCODER_HEADS[head]
        if mine[j + 1]:
            loss = loss + (F.cross_entropy(logits[:, lo:hi], classes[:, j], ignore_index=IGNORE)
                           * (mine[j + 1] / counts[j + 1]))
    return loss


def _encoder_samples(clips: list[tuple[pathlib.Path, Clip]], masker_name: str, recipe: EncoderRecipe,
                     progress: bool) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Images uint8 (N, 3, S, S), visible-category targets (N, 17) and head classes (N, 3) for
    pre-training: per (data set folder, clip) ``frames_per_clip`` random frames (all but one with
    the hand in view) and its two VDM views in 4 orientations each (quarter turns, every other
    one mirrored)."""
    rng = np.random.default_rng(recipe.seed)
    size = recipe.model.input_size
    images, visible, classes = [], [], []
    for data, clip in progress_bar(clips, desc="encoder samples", unit="clip", disable=not progress):
        record = clip_record(data, clip.clip_id)
        frames, _ = read_video(data / "clips" / f"{clip.clip_id}.mp4")
        # mostly frames with the hand in view: they teach which hand it is
        shown = np.flatnonzero(record["hand_visible"][:len(frames)])
        picks = np.concatenate([rng.choice(shown, size=min(recipe.frames_per_clip - 1, len(shown)),
                                           replace=False), rng.integers(len(frames), size=1)])
        first, last = (instance_masks(data, clip.clip_id) if masker_name == "ground_truth"
                       else (None, None))
        _, views = clip_views(frames[clip.first_frame], frames[clip.last_frame],
                           make_masker(masker_name, first, last, weights=resolve(recipe.masker_weights)))
        turned = [np.rot90(v if k % 2 == 0 else v[::-1], k) for v in views for k in range(4)]
        x = torch.cat([frames_to_tensor(frames[picks], size), frames_to_tensor(np.stack(turned), size)])
        images.append((x * 255).round().to(torch.uint8))  # (n, 3, S, S)
        moved_view, target_view = _vdm_targets(clip.command)
        for v, c in [_frame_targets(record, int(i)) for i in picks] + [moved_view] * 4 + [target_view] * 4:
            visible.append(v)
            classes.append(c)
    return torch.cat(images), torch.from_numpy(np.stack(visible)), torch.tensor(classes)


class _Classify(torch.nn.Module):
    """``FrameEncoder.classify`` as a module's forward, for DistributedDataParallel to wrap."""

    def __init__(self, encoder: FrameEncoder):
        super().__init__()
        self.encoder = encoder

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.encoder.classify(images)


def train_encoder(data: str | pathlib.Path | list[str | pathlib.Path],
                  out: str | pathlib.Path = SHIPPED_WEIGHTS["frame_encoder"],
                  recipe: EncoderRecipe = EncoderRecipe(), progress: bool = True, device: str = "cpu",
                  log=print) -> dict:
    """Pre-trains the frame encoder on the training splits of ``data`` (one data set folder or
    several, joined) by ``recipe`` (module docstring) on ``device`` (under torchrun, as one of its
    processes: ``kit.distributed.start_process``) and writes it to ``out``; resumes from
    ``<out>.ckpt``. Returns a summary dict."""
    proc = start_process(device)
    if not proc.main:
        progress, log = False, lambda _: None
    out = pathlib.Path(out)
    start = time.perf_counter()
    clips = [(folder, clip) for folder in _folders(data) for clip in load_split(folder, "train")]
    images, visible, classes = _encoder_samples(clips, recipe.masker, recipe, progress)
    recorded = recipe_dict(recipe)
    settings = {**_settings(recorded), "masker": recipe.masker, "samples": len(images)}
    run = start_run(checkpoint_path(out), settings, recorded, recipe.seed, lambda: FrameEncoder(recipe.model),
                    proc, log)
    classify = proc.parallel(_Classify(run.model))

    def step(batch: Batch) -> dict[str, torch.Tensor]:
        x, v, c = (t.to(proc.device) for t in batch.data)  # images uint8 (b, 3, S, S), targets
        with proc.autocast():
            return {"loss": encoder_loss(classify(x.float() / 255.0), v, c,
                                         loss_counts(visible[batch.indices], classes[batch.indices]))}

    phase = Phase("encoder", recipe.epochs, recipe.batch_size, recipe.optimizer, recipe.schedule)
    history = fit(run, phase, torch.utils.data.TensorDataset(images, visible, classes), step, progress=progress)
    if proc.main:
        save_weights(out, run.model, recorded)
    proc.barrier()  # the weights are there for every process
    return _summary(history, start, recipe.masker) | {"samples": len(images)}


def train_caption_model(data: str | pathlib.Path | list[str | pathlib.Path], out: str | pathlib.Path,
                        recipe: CaptionRecipe = CaptionRecipe(), progress: bool = True, device: str = "cpu",
                        log=print) -> dict:
    """Trains CNet or V2C (``recipe.model.use_vdm``) by ``recipe`` on the cached features of the
    training splits of ``data`` (one data set folder or several, joined) on ``device`` (under
    torchrun, as one of its processes: ``kit.distributed.start_process``) and writes ``out``; resumes
    from ``<out>.ckpt``. The val exact recorded after each epoch is on the first folder's val
    split. With the backbone "ours" the frame encoder is pre-trained first on the first folder
    (``EncoderRecipe`` with the recipe's masker and seed) if ``recipe.encoder`` does not exist;
    an ImageNet backbone is used as it is (frozen). Returns a summary dict."""
    proc = start_process(device)
    if not proc.main:
        progress, log = False, lambda _: None
    folders = _folders(data)
    data, out, encoder_weights = folders[0], pathlib.Path(out), resolve(recipe.encoder)
    masker_name, backbone = recipe.masker, recipe.model.backbone
    backbone_weights = None if recipe.backbone_weights is None else resolve(recipe.backbone_weights)
    start = time.perf_counter()
    if backbone == "ours" and not encoder_weights.is_file():
        train_encoder(data, encoder_weights, EncoderRecipe(masker=recipe.masker, masker_weights=recipe.masker_weights,
                                                           seed=recipe.seed), progress, device, log)
    masker_weights = resolve(recipe.masker_weights)
    with proc.main_first():  # the main process caches the features, the others read them
        cached = [extract_features(folder, encoder_weights, masker_name, progress, device=proc.device,
                                   backbone=backbone, backbone_weights=backbone_weights,
                                   masker_weights=masker_weights) for folder in folders]
    train, frames, vdm = [], [], []
    for folder, folder_features in zip(folders, cached):
        index = {cid: i for i, cid in enumerate(folder_features["clip_ids"])}
        folder_train = load_split(folder, "train")
        rows = torch.tensor([index[c.clip_id] for c in folder_train])
        train += folder_train
        frames.append(folder_features["frames"][rows])
        vdm.append(vdm_features(folder_features, recipe.model)[rows])
    frames, vdm = torch.cat(frames), torch.cat(vdm)  # (N, 30, D) and (N, 2D) or (N, D), in folder order
    features = cached[0]  # the val split's
    index = {cid: i for i, cid in enumerate(features["clip_ids"])}
    captions = torch.tensor([encode(c.command) for c in train])
    # teacher forcing needs only the ids up to the longest caption's <eoc>; the rest is <pad>
    captions = captions[:, :int((captions != PAD_ID).sum(1).max())]
    try:
        val = load_split(data, "val")
    except InputError:  # a set made before the val split, or too small to have one
        val = []
    val_rows = torch.tensor([index[c.clip_id] for c in val], dtype=torch.long)
    recorded = recipe_dict(recipe)
    settings = {**{k: v for k, v in _settings(recorded).items() if k != "encoder"}, "masker": masker_name,
                "features": features_key(encoder_weights, masker_name, backbone, backbone_weights, masker_weights),
                "clips": len(train)}
    model_config = dataclasses.replace(  # the caption model records the backbone weights it reads
        recipe.model, backbone_sha256=backbone_digest(backbone, backbone_weights, encoder_weights))
    run = start_run(checkpoint_path(out), settings, recorded, recipe.seed, lambda: CNet(model_config), proc, log)
    model = proc.parallel(run.model)
    use_vdm = recipe.model.use_vdm

    def step(batch: Batch) -> dict[str, torch.Tensor]:
        f, v, targets = (t.to(proc.device) for t in batch.data)  # (b, 30, D), (b, 2D) or (b, D), (b, T)
        with proc.autocast():
            logits, _ = model(f, v if use_vdm else None, targets)
            # CNet's loss (cross entropy per non-pad target) summed over this process's share of
            # the batch and divided by the whole batch's count of those targets
            return {"loss": F.cross_entropy(logits.reshape(-1, logits.shape[-1]), targets.reshape(-1),
                                            ignore_index=PAD_ID, reduction="sum")
                    / int((captions[batch.indices] != PAD_ID).sum())}

    def evaluate() -> dict:
        """The share of the val clips whose greedy caption is their command exactly."""
        if not val:
            return {"val_exact": None}
        predicted = predict(run.model, features["frames"][val_rows], vdm_features(features, run.model.config)[val_rows])
        return {"val_exact": sum(c == clip.command for c, clip in zip(predicted, val)) / len(val)}

    phase = Phase(recipe.name, recipe.epochs, recipe.batch_size, recipe.optimizer, recipe.schedule,
                  recipe.grad_clip)
    history = fit(run, phase, torch.utils.data.TensorDataset(frames, vdm, captions), step, evaluate,
                  progress=progress)
    if proc.main:
        run.model.save(out, recipe=recorded)
    proc.barrier()  # the weights are there for every process
    return _summary(history, start, masker_name) | {"clips": len(train)}


def _summary(history: list[dict], start: float, masker: str) -> dict:
    losses = [h["loss"] for h in history]
    return {"epochs": len(history), "loss": losses[-1] if losses else float("nan"), "losses": losses,
            "wall_s": time.perf_counter() - start, "masker": masker}


def _folders(data: str | pathlib.Path | list[str | pathlib.Path]) -> list[pathlib.Path]:
    """One data set folder or several, as a list of paths."""
    return [pathlib.Path(d) for d in ([data] if isinstance(data, (str, pathlib.Path)) else data)]


def _settings(recorded: dict) -> dict:
    """What a resumed run must share with its checkpoint: the recipe but its data set's
    description and the epoch count."""
    return {k: v for k, v in recorded.items() if k not in ("data", "epochs")}
