"""Training GNet on a `v2c data gnet` set by a recipe (``GNetRecipe``; the shipped networks' are
``configs/gnet_rgbd.yaml`` and ``configs/gnet_rgb.yaml``): L = L_seg + L_cls (paper eqs. 3-5), by
Adam or SGD with momentum (the paper).

Each step takes ``batch_size`` training images (the paper: 10), the pixel-wise cross entropy of
the segmentation, and the classifier's cross entropy on the colour-mask crops of the images'
visible objects (ground-truth instance masks; at most ``max_crops`` of them per step, drawn at
random, which bounds the step's cost). The learning rate warms up linearly over the first
``schedule.warmup`` steps and then follows a cosine to zero at the last step
(``kit.optim.Schedule``).

Optimiser "adam" (AdamW, peak lr 2e-3, weight decay 1e-4) is what the shipped weights were
trained with and the default; "sgd" is the paper's (``PAPER_SGD``: momentum 0.9, weight decay
5e-4, peak lr 0.05). On 2 CPU cores only a few hundred steps fit, and there SGD was still
predicting background everywhere after 280 steps (val foreground IoU 0.0 after 1-2 epochs of the
2000-image set, at lr 0.03 and 0.05) while Adam segments objects within tens of steps.

The trained network labels pixels with categories (``SegNetConfig.num_classes`` 18, our
improvement over the paper's binary mask: clusters are taken per category, so a fruit on a plate
and two blocks side by side stay apart); its grasp labels still come from the classifier.

Then, for ``classifier_epochs`` more epochs (our addition), the classifier alone is fine-tuned
on crops of the trained SegNet's own clusters of the training images, each labelled with the
ground-truth object covering most of it (clusters mostly background are left out), together
with the ground-truth crops, turned by random quarter turns and mirrored. At inference the
classifier sees predicted masks, rounder and coarser than the renderer's: on ground-truth crops
the jointly trained classifier is 98.7% right, on predicted ones 70% (a red block's blob reads
as a red cup, a lemon's as a yellow block).

With ``colour_augment`` every training image is relit as it is used (``augment.relight``): its
colour channels, and those of its crops, times a brightness and a colour balance drawn from
``shifts.TRAINING``, in the joint epochs and in the classifier stage alike; with
``table_augment`` some images' backgrounds are repainted (``augment.repaint``) and with
``blur_augment`` some are smeared (``augment.blur``), both in the joint epochs (the SegNet's
images, not the classifier's crops). They widen the lighting, the table tops and the sharpness
GNet learns from beyond the rendered ones while staying clear of the held-out ``lighting``,
``table`` and ``noise`` shifts' values.

A recipe's ``stages`` run in order, each starting from the weights of the one before (the first
from ``init``, or random weights); a stage before the last writes its weights beside ``out`` as
``<out stem>.<stage name>.pt``. A stage's ``runs`` each go on from the last one's checkpoint with
larger epoch counts, as a run was extended by resuming it (which stretches the cosine). A run
trains by ``kit.fit`` in two phases, "joint" (``joint_step``) and "classifier"
(``classifier_step``): every epoch's state goes to ``<weights>.ckpt``, a rerun resumes from it,
bit-exactly, and a checkpoint of other settings (all but the epoch counts and
``split_by_category``, which only changes how clusters are taken) is refused. Per-epoch metrics:
the mean loss parts and a quick foreground IoU on up to ``val_images`` val-split images at the
network's resolution; in the classifier phase, the accuracy on the val split's cluster crops.

Training runs on a device (``train``'s ``device``: the CPU, or a GPU with mixed precision) and,
under torchrun, in several processes (``kit.distributed.Process``): each reads its share of every
batch's images and takes its share of the batch's crops, so the processes train the network
one process would, to float rounding. DataLoader worker processes may read the images
(``loader_workers``) in the same batches. ``ARCHS`` names SegNet's widths: the shipped slim
ones or the paper's VGG16 ones (``override``'s ``arch``).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F

from v2c_drake.data.gnet_dataset import Example, dataset_indices
from v2c_drake.errors import InputError
from v2c_drake.gnet.augment import blur, blur_draws, colour_gains, relight, repaint, repaint_draws
from v2c_drake.gnet.colour_mask import classifier_input
from v2c_drake.gnet.grasp import visible_objects
from v2c_drake.gnet.model import INPUT_CHANNELS, GNet, GNetConfig, preprocess, segmentation_target
from v2c_drake.gnet.segnet import SEGNET_PAPER, SegNetConfig
from v2c_drake.kit.checkpoints import checkpoint_path, load_checkpoint
from v2c_drake.kit.devices import cpu_interface
from v2c_drake.kit.distributed import Process, start_process
from v2c_drake.kit.fit import Batch, Phase, TrainingRun, fit, start_run
from v2c_drake.kit.optim import OptimizerConfig, ScheduleConfig
from v2c_drake.kit.recipes import recipe_dict
from v2c_drake.labels import CATEGORY_NAMES, NUM_CLASSES
from v2c_drake.paths import resolve
from v2c_drake.progress import progress_bar

SHIPPED_ADAM = OptimizerConfig("adam", lr=2e-3, weight_decay=1e-4)
PAPER_SGD = OptimizerConfig("sgd", lr=0.05, weight_decay=5e-4, momentum=0.9)
OPTIMIZER_DEFAULTS = {"adam": SHIPPED_ADAM, "sgd": PAPER_SGD}
# SegNet's widths: the shipped networks' slim ones (for 2 CPU cores), or the paper's VGG16 ones
ARCHS = {"slim": SegNetConfig(), "paper": SEGNET_PAPER}


@dataclass(frozen=True)
class ClassifierStageConfig:
    """The classifier stage: the classifier alone on crops of the SegNet's own clusters."""

    optimizer: OptimizerConfig = OptimizerConfig("adam", lr=1e-3, weight_decay=1e-4)
    schedule: ScheduleConfig = ScheduleConfig("cosine")  # over the stage's steps, no warm-up
    batch_size: int = 64  # crops per step
    min_cluster_overlap: float = 0.5  # share of a cluster its object must cover to label it


@dataclass(frozen=True)
class GNetTrainConfig:
    """How a stage trains (the epochs it trains to are its ``runs``: ``EpochCounts``)."""

    batch_size: int = 10  # images per step (the paper's 10)
    optimizer: OptimizerConfig = SHIPPED_ADAM
    schedule: ScheduleConfig = ScheduleConfig("cosine", warmup=20)
    max_crops: int = 24  # classifier crops per step, a random subset of the batch's objects
    val_images: int = 24  # val-split images for the per-epoch foreground IoU
    seed: int = 0
    colour_augment: bool = False  # relight each training image and its crops (``augment.relight``)
    table_augment: bool = False  # repaint some training images' backgrounds (``augment.repaint``)
    blur_augment: bool = False  # smear some training images (``augment.blur``)
    classifier: ClassifierStageConfig = ClassifierStageConfig()

    def __post_init__(self):
        if min(self.batch_size, self.max_crops, self.classifier.batch_size) < 1:
            raise ValueError(f"batch sizes and max_crops must be >= 1, got {self.batch_size}, "
                             f"{self.classifier.batch_size}, {self.max_crops}")


@dataclass(frozen=True)
class EpochCounts:
    """Epoch counts a stage trains to, counted from the stage's start."""

    epochs: int = 1  # joint epochs (SegNet and classifier)
    classifier_epochs: int = 0  # then classifier-stage epochs

    def __post_init__(self):
        if self.epochs < 1 or self.classifier_epochs < 0:
            raise ValueError(f"need epochs >= 1 and classifier_epochs >= 0, got {self.epochs}, "
                             f"{self.classifier_epochs}")


@dataclass(frozen=True)
class Stage:
    name: str = "train"  # also names its weights file when it is not the last stage
    runs: tuple[EpochCounts, ...] = (EpochCounts(),)  # each resumes the one before with larger counts
    images: int | None = None  # train on the data set's first N images only (None: all)

    def __post_init__(self):
        if not self.name.isidentifier() or not self.runs:
            raise ValueError(f"a stage needs a name (letters, digits, _) and runs, got {self.name!r}")


@dataclass(frozen=True)
class GNetRecipe:
    """How a GNet is made. The defaults are GNet-RGBD's, ``configs/gnet_rgbd.yaml``."""

    data: str = "v2c data gnet --out data/gnet --images 5160 --seed 0"  # the set it assumes
    model: GNetConfig = GNetConfig(input="rgbd", segnet=SegNetConfig(in_channels=4, num_classes=NUM_CLASSES + 1),
                                   split_by_category=True)
    train: GNetTrainConfig = GNetTrainConfig(val_images=100, colour_augment=True)
    init: str | None = None  # GNet weights the first stage starts from (None: random weights)
    stages: tuple[Stage, ...] = (Stage("train", (EpochCounts(10, 4),)), Stage("fine_tune", (EpochCounts(8, 4),)))

    def __post_init__(self):
        names = [s.name for s in self.stages]
        if not names or len(set(names)) != len(names):
            raise ValueError(f"stages need distinct names, got {names}")


def override(recipe: GNetRecipe, *, input: str | None = None, arch: str | None = None, epochs: int | None = None,
             classifier_epochs: int | None = None, batch_size: int | None = None, seed: int | None = None,
             optimizer: str | None = None, init: str | None = None,
             split_by_category: bool | None = None) -> GNetRecipe:
    """``recipe`` with the values given (not None) put in: `v2c train gnet`'s flags over its
    recipe file. ``input`` sets the network's input (and SegNet's input channels); ``arch`` sets
    SegNet's widths and convolutions per stage to those of ``ARCHS`` ("slim" or "paper"; the
    classifier keeps its widths: the paper gives none); ``epochs`` and ``classifier_epochs`` set
    those of every run of every stage (a run left equal to the one before is dropped);
    ``optimizer`` keeps the recipe's parameters when it names the same optimiser, else takes
    ``OPTIMIZER_DEFAULTS``; ``init`` is the first stage's starting weights. The command line
    checks the flags' values (``apps.gnet_commands``)."""
    model, train = recipe.model, recipe.train
    if input is not None:
        model = dataclasses.replace(model, input=input,
                                    segnet=dataclasses.replace(model.segnet, in_channels=INPUT_CHANNELS[input]))
    if arch is not None:
        widths = ARCHS[arch]
        model = dataclasses.replace(model, segnet=dataclasses.replace(
            model.segnet, widths=widths.widths, convs_per_stage=widths.convs_per_stage))
    if split_by_category is not None:
        model = dataclasses.replace(model, split_by_category=split_by_category)
    if optimizer is not None and optimizer != train.optimizer.name:
        train = dataclasses.replace(train, optimizer=OPTIMIZER_DEFAULTS[optimizer])
    train = dataclasses.replace(train, **{k: v for k, v in (("batch_size", batch_size), ("seed", seed)) if v is not None})
    counts = {k: v for k, v in (("epochs", epochs), ("classifier_epochs", classifier_epochs)) if v is not None}
    stages = tuple(dataclasses.replace(s, runs=_distinct(dataclasses.replace(r, **counts) for r in s.runs))
                   for s in recipe.stages)
    return dataclasses.replace(recipe, model=model, train=train, stages=stages,
                               init=recipe.init if init is None else init)


def _distinct(runs) -> tuple[EpochCounts, ...]:
    """``runs`` without those equal to the one before (they would train nothing)."""
    kept: list[EpochCounts] = []
    for run in runs:
        if not kept or run != kept[-1]:
            kept.append(run)
    return tuple(kept)


def stage_weights(out: str | pathlib.Path, stage: str) -> pathlib.Path:
    """Where a stage before the last writes its weights: ``<out stem>.<stage>.pt`` beside ``out``."""
    out = pathlib.Path(out)
    return out.with_name(f"{out.stem}.{stage}{out.suffix}")


class GNetDataset(torch.utils.data.Dataset):
    """Training examples for ``JointLoss``: item i is a dict with "image" (C, h, w), "seg_target"
    (h, w), "crops" (n, 3, S, S) and "crop_labels" (n,), for the n visible objects (see
    ``gnet.grasp.visible_objects``); batch them with ``collate``. ``images``: only the set's first
    that many images (None: all).

    An item is held compactly (image float16, target and crops uint8: about 0.5 MB an image)
    and expanded when read, cached or not, so a read gives the same item either way.
    ``cache=True`` keeps every item in memory after its first read, so later epochs skip PNG
    decoding (in this process: DataLoader workers each hold their own copy of the data set).
    """

    def __init__(self, root: str | pathlib.Path, config: GNetConfig, split: str = "train",
                 cache: bool = False, images: int | None = None):
        self.root = pathlib.Path(root)
        self.config = config
        self.indices = dataset_indices(self.root, split, images)
        self._cache: dict[int, dict] | None = {} if cache else None

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int) -> dict:
        item = None if self._cache is None else self._cache.get(i)
        if item is None:
            item = self._compact(self._load(i))
            if self._cache is not None:
                self._cache[i] = item
        return {"image": item["image"].float(), "seg_target": item["seg_target"].long(),
                "crops": item["crops"].float().div_(255), "crop_labels": item["crop_labels"]}

    @staticmethod
    def _compact(item: dict) -> dict:
        return {"image": item["image"].half(), "seg_target": item["seg_target"].to(torch.uint8),
                "crops": item["crops"].mul(255).round().to(torch.uint8), "crop_labels": item["crop_labels"]}

    def _load(self, i: int) -> dict:
        ex = Example(self.root, self.indices[i])
        c = self.config
        size = c.classifier.input_size
        objects = visible_objects(ex)
        crops = [classifier_input(ex.rgb, ex.instances == o["instance"], size) for o in objects]
        return {
            "image": preprocess(ex.rgb, ex.depth, input=c.input, resolution=c.resolution),
            "seg_target": segmentation_target(ex.classes, c.segnet.num_classes, c.resolution),
            "crops": torch.stack(crops) if crops else torch.zeros(0, 3, size, size),
            "crop_labels": torch.tensor([o["class_index"] - 1 for o in objects], dtype=torch.long),
        }


def collate(items: list[dict]) -> dict:
    """A list of ``GNetDataset`` items -> a batch dict: "images" (B, C, h, w), "seg_target"
    (B, h, w), "crops" (N, 3, S, S), "crop_labels" (N,) and "crop_counts" (B,), the number of
    crops of each image."""
    return {
        "images": torch.stack([it["image"] for it in items]),
        "seg_target": torch.stack([it["seg_target"] for it in items]),
        "crops": torch.cat([it["crops"] for it in items]),
        "crop_labels": torch.cat([it["crop_labels"] for it in items]),
        "crop_counts": torch.tensor([len(it["crops"]) for it in items], dtype=torch.long),
    }


class JointLoss(torch.nn.Module):
    """The multi-task loss L = L_seg + L_cls (paper eqs. 3-5) of one process's share of a global
    batch, as the share's part of the global batch's: L_seg its pixels' cross entropies summed
    and divided by the global batch's ``pixels``, L_cls its crops' by the global batch's
    ``crop_count`` (0: no crops anywhere, so no L_cls and the classifier unused). In a single
    process these are the means over the batch's pixels and crops. A module, so that
    DistributedDataParallel wraps it: its forward is the network's."""

    def __init__(self, model: GNet):
        super().__init__()
        self.model = model

    def forward(self, images: torch.Tensor, seg_target: torch.Tensor, crops: torch.Tensor,
                crop_labels: torch.Tensor, pixels: int, crop_count: int) -> tuple[torch.Tensor, torch.Tensor]:
        """images (b, C, h, w), seg_target (b, h, w), crops (n, 3, S, S), crop_labels (n,) ->
        (L_seg part, L_cls part)."""
        seg = F.cross_entropy(self.model.segnet(images), seg_target, reduction="sum") / pixels
        if not crop_count:
            return seg, seg.new_zeros(())
        return seg, F.cross_entropy(self.model.classifier(crops), crop_labels, reduction="sum") / crop_count


def kept_crops(counts: torch.Tensor, proc: Process, max_crops: int,
               generator: torch.Generator) -> tuple[torch.Tensor | None, int]:
    """Which of this process's crops a step's L_cls takes, and how many the global batch's takes:
    at most ``max_crops`` of the global batch's, drawn at random (the same draw in every
    process). ``counts``: the crops of each image of the global batch, in its order (``proc``
    holds every ``world_size``-th image from its rank, their crops concatenated). Returns
    (positions among this process's crops, or None for all of them; the global count)."""
    total = int(counts.sum())
    if total <= max_crops:
        return None, total
    chosen = torch.randperm(total, generator=generator)[:max_crops]  # among the global batch's crops
    image = torch.repeat_interleave(counts)  # the image of each of the global batch's crops
    first = counts.cumsum(0) - counts  # each image's first crop among the global batch's
    mine = counts[proc.rank::proc.world_size]
    local_first = torch.zeros_like(counts)
    local_first[proc.rank::proc.world_size] = mine.cumsum(0) - mine  # ... and among this process's
    chosen = chosen[image[chosen] % proc.world_size == proc.rank]
    return local_first[image[chosen]] + chosen - first[image[chosen]], max_crops


def quick_foreground_iou(model: GNet, data: GNetDataset, count: int) -> float:
    """Foreground IoU (any object vs background, object where P(background) < 1/2, as
    ``GNet.detect``) over the first ``count`` items of ``data``, at the network's resolution, on
    the network's device (in eval mode, without gradients: ``kit.fit``'s evaluation)."""
    device = next(model.parameters()).device
    inter = union = 0
    for i in range(min(count, len(data))):
        item = data[i]
        pred = model.segnet(item["image"][None].to(device))[0].softmax(0)[0].cpu() < 0.5  # as GNet.detect
        truth = item["seg_target"] > 0
        inter += int((pred & truth).sum())
        union += int((pred | truth).sum())
    return inter / max(union, 1)


def train(data: str | pathlib.Path, out: str | pathlib.Path, recipe: GNetRecipe = GNetRecipe(),
          device: str = "cpu", loader_workers: int = 0, progress: bool = True, log=print) -> list[dict]:
    """Makes the GNet weights file ``out`` from the set at ``data`` by ``recipe``: its stages in
    order, each resumed from its checkpoint where there is one (module docstring), on
    ``device`` (``kit.devices.resolve_device``'s names; under torchrun, one of its processes:
    ``kit.distributed.start_process``), the training images read by ``loader_workers`` DataLoader
    worker processes (0: by this one). Returns the last stage's per-epoch history (dicts of
    floats: the joint epochs', then the classifier stage's)."""
    proc = start_process(device)
    if not proc.main:
        progress, log = False, lambda _: None
    out = pathlib.Path(out)
    init = None if recipe.init is None else resolve(recipe.init)
    recorded = recipe_dict(recipe)
    stage_outputs = [out if k == len(recipe.stages) - 1 else stage_weights(out, stage.name)
                     for k, stage in enumerate(recipe.stages)]
    for weights in stage_outputs[1:]:  # the later stages' checkpoints: one line before any work
        load_checkpoint(checkpoint_path(weights), settings=None)  # (the first's is read first anyway)
    for k, (stage, weights) in enumerate(zip(recipe.stages, stage_outputs)):
        if len(recipe.stages) > 1:
            log(f"stage {k + 1}/{len(recipe.stages)} ({stage.name}): {weights}")
        for counts in stage.runs:
            history = train_stage(data, weights, recipe, stage, counts, init, recorded, proc, loader_workers,
                                  progress, log)
        init = weights
    return history


def train_stage(data: str | pathlib.Path, out: pathlib.Path, recipe: GNetRecipe, stage: Stage, counts: EpochCounts,
                init: pathlib.Path | None, recorded: dict, proc: Process = Process(), loader_workers: int = 0,
                progress: bool = True, log=print) -> list[dict]:
    """One run of one stage: ``counts.epochs`` joint epochs then ``counts.classifier_epochs``
    classifier epochs (``kit.fit`` phases "joint" and "classifier"), resumed from ``out``.ckpt
    when present, the weights written to ``out`` (recording the recipe dict ``recorded``) by the
    main process. ``init``: GNet weights of the same networks to start from instead of random
    ones."""
    config = recipe.train
    train_set = GNetDataset(data, recipe.model, "train", cache=loader_workers == 0, images=stage.images)
    try:
        val_set = GNetDataset(data, recipe.model, "val", cache=True, images=stage.images)
    except InputError:  # a tiny set may have no val image; validate on training images then
        val_set = train_set
    settings = {"model": {k: v for k, v in asdict(recipe.model).items() if k != "split_by_category"},
                "train": asdict(config), "stage": stage.name, "images": len(train_set),
                "init": None if init is None else init.name}
    run = start_run(checkpoint_path(out), settings, recorded, config.seed, lambda: GNet(recipe.model), proc, log)
    model = run.model
    if run.fresh and init is not None:
        start = GNet.load(init)
        if (start.config.segnet, start.config.classifier) != (recipe.model.segnet, recipe.model.classifier):
            raise InputError(f"{init}: its SegNet or classifier differs from the network being trained")
        model.load_state_dict(start.state_dict())
        log(f"starting from the weights of {init}")
    joint = Phase("joint", counts.epochs, config.batch_size, config.optimizer, config.schedule)
    fit(run, joint, train_set, joint_step(run, len(train_set), config), collate=collate,
        evaluate=lambda: {"val_foreground_iou": quick_foreground_iou(model, val_set, config.val_images)},
        loader_workers=loader_workers, progress=progress)
    c = config.classifier
    classifier = Phase("classifier", counts.classifier_epochs, c.batch_size, c.optimizer, c.schedule)
    if run.resume(classifier, model.classifier.parameters()) < classifier.epochs:
        crops, labels = cluster_crops(model, data, "train", c.min_cluster_overlap, progress, stage.images)
        try:
            val_crops, val_labels = cluster_crops(model, data, "val", c.min_cluster_overlap, False, stage.images)
        except InputError:  # a tiny set may have no val image
            val_crops, val_labels = crops, labels
        fit(run, classifier, torch.utils.data.TensorDataset(crops, labels),
            classifier_step(run, config.colour_augment), trains=model.classifier,
            evaluate=lambda: {"crop_accuracy": crop_accuracy(model, val_crops, val_labels)},
            progress=progress)
    model.eval()
    if proc.main:
        model.save(out, recipe=recorded)
    proc.barrier()  # the next stage, or run, starts from these files in every process
    return run.history


def joint_step(run: TrainingRun, images: int, config: GNetTrainConfig):
    """The step of the joint phase, L = L_seg + L_cls, over ``images`` training images.

    A batch's crops are those of its images' visible objects, of which L_cls takes at most
    ``max_crops`` (``kept_crops``); those and the augmentations' values (``repaint_draws``,
    ``colour_gains``, ``blur_draws``) are drawn for the global batch from the run's generator,
    so every process draws alike. With several processes every batch needs an image for each
    (InputError otherwise)."""
    proc, generator = run.proc, run.generator
    steps = math.ceil(images / config.batch_size)
    last = images - (steps - 1) * config.batch_size
    if last < proc.world_size:
        raise InputError(f"{proc.world_size} processes need at least {proc.world_size} images in every batch, "
                         f"and the last batch of {images} training images by {config.batch_size} has "
                         f"{last}; change the batch size")
    pixels = math.prod(run.model.config.resolution)  # of an image
    joint = proc.parallel(JointLoss(run.model), find_unused_parameters=True)  # no crops: no classifier
    to_device = lambda t: t.to(proc.device, non_blocking=True)

    def step(batch: Batch) -> dict[str, torch.Tensor]:
        b, size = batch.data, len(batch.indices)
        counts = torch.zeros(size, dtype=torch.long)
        counts[proc.rank::proc.world_size] = b["crop_counts"]
        keep, crop_count = kept_crops(proc.total(counts), proc, config.max_crops, generator)
        images, crops, labels = b["images"], b["crops"], b["crop_labels"]
        if keep is not None:
            crops, labels = crops[keep], labels[keep]
        if config.table_augment:  # drawn for the global batch, as the gains below
            images = repaint(images, b["seg_target"], repaint_draws(size, generator).share(proc.share))
        if config.colour_augment:  # drawn for the global batch, so every process draws alike
            gains = proc.share(colour_gains(size, generator))  # (this process's images, 3)
            images = relight(images, gains)
            crop_gains = gains.repeat_interleave(b["crop_counts"], dim=0)  # each crop its image's
            crops = relight(crops, crop_gains if keep is None else crop_gains[keep])
        if config.blur_augment:  # the camera's smear, after the scene's light
            images = blur(images, blur_draws(size, generator).share(proc.share))
        with proc.autocast():
            seg, cls = joint(to_device(images), to_device(b["seg_target"]), to_device(crops), to_device(labels),
                             size * pixels, crop_count)
        return {"loss": seg + cls, "seg": seg, "cls": cls}

    return step


def classifier_step(run: TrainingRun, colour_augment: bool):
    """The step of the classifier phase: the mean cross entropy of a batch of crops (uint8),
    all turned by one random quarter turn, mirrored or not, and with ``colour_augment`` each
    relit (``relight``), drawn for the global batch from the run's generator."""
    proc, generator = run.proc, run.generator
    classifier = proc.parallel(run.model.classifier)

    def step(batch: Batch) -> dict[str, torch.Tensor]:
        crops, labels = batch.data
        x = torch.rot90(crops.float().div_(255), int(torch.randint(4, (1,), generator=generator)), dims=(2, 3))
        if torch.rand(1, generator=generator) < 0.5:
            x = x.flip(3)
        if colour_augment:
            x = relight(x, proc.share(colour_gains(len(batch.indices), generator)))
        with proc.autocast():  # this process's part of the batch's mean cross entropy
            return {"loss": F.cross_entropy(classifier(x.to(proc.device)), labels.to(proc.device),
                                            reduction="sum") / len(batch.indices)}

    return step


def cluster_crops(model: GNet, data: str | pathlib.Path, split: str = "train", min_overlap: float = 0.5,
                  progress: bool = True, images: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Classifier crops uint8 (N, 3, S, S) and labels (N,) (position in CATEGORY_NAMES) of the
    images of ``split`` (among the first ``images``; None: all): every cluster ``model.segment``
    finds (on the model's device) whose largest ground-truth object covers at least
    ``min_overlap`` of it, labelled with that object, and every visible object's ground-truth
    crop."""
    crops, labels = [], []
    root = pathlib.Path(data)
    for index in progress_bar(dataset_indices(root, split, images), desc="classifier crops", unit="img",
                              disable=not progress):
        ex = Example(root, index)
        objects = {o["instance"]: o for o in visible_objects(ex)}
        with cpu_interface(model.segnet):
            _, clusters = model.segment(ex.rgb, ex.depth if model.config.input == "rgbd" else None)
        masks, names = [], []
        for c in clusters:
            ids, counts = np.unique(ex.instances[c.mask], return_counts=True)
            best = int(np.argmax(np.where(ids > 0, counts, -1)))
            if ids[best] in objects and counts[best] >= min_overlap * c.pixels:
                masks.append(c.mask)
                names.append(objects[ids[best]]["category"])
        masks += [ex.instances == i for i in objects]
        names += [o["category"] for o in objects.values()]
        size = model.config.classifier.input_size
        for mask, name in zip(masks, names):
            crops.append(classifier_input(ex.rgb, mask, size).mul(255).round().to(torch.uint8))
            labels.append(CATEGORY_NAMES.index(name))
    return torch.stack(crops), torch.tensor(labels)


def crop_accuracy(model: GNet, crops: torch.Tensor, labels: torch.Tensor) -> float:
    """The share of ``crops`` (uint8 (N, 3, S, S)) whose class by ``model``'s classifier is
    their label."""
    predicted = torch.cat([model.classifier(crops[i:i + 256].float().div_(255).to(next(model.parameters()).device))
                           .argmax(-1).cpu() for i in range(0, len(crops), 256)])
    return float((predicted == labels).float().mean())
