"""Training the four detectors on a `v2c data gnet` set by a recipe (`v2c train detector`).

Each detector has its recipe dataclass (``GRConvNetRecipe``, ``MultiModalRecipe``,
``HybridRecipe``, ``MultiObjectRecipe``: the network's config and a ``DetectorTrainConfig``) and
its recipe file, ``configs/<detector>.yaml``, read by ``kit.recipes.load_recipe``. The networks are
trained from scratch, from random weights: the papers start from ImageNet-trained weights
(ResNet-50, ZF-net), which cannot be had here (no downloads, no torchvision). So every recipe
trains by AdamW with a warm-up and a cosine (``kit.optim.Schedule``), our choice for random
weights on two CPU cores (GNet needed Adam there too: ``gnet.train``), not the papers' SGD.

The data: GNet's. The training split's images (the first ``train.images`` of the set, or all) and
their visible objects' ground-truth rectangles (``gnet.grasp.visible_objects``), each detector
seeing them through its own targets: GR-ConvNet's maps (``grconvnet.GRConvNetDataset``),
Multi-Modal Grasp's crops, one per visible object (``multimodal.MultiModalDataset``), and the
anchor targets of Hybrid and Multi-Object Grasp (their ``training_pair``). No augmentation (as
GNet's joint training). Each epoch visits every training example once in an order drawn from the
run's generator, ``train.batch_size`` examples a step (images; Multi-Modal: crops), the loss each
network defines (``loss``; the anchor detectors draw their minibatches of references from the run's
generator too). After each epoch the mean loss of up to ``train.val_images`` val-split images
(their crops for Multi-Modal; the training images when the set has no val image) in eval mode is
recorded, and the run's state goes to ``<out>.ckpt`` (the loop is ``kit.fit``'s, the detectors
adding their step and validation loss), from which a rerun resumes, bit-exactly on the CPU (the
weights of a run killed after an epoch and resumed are those of one never interrupted). A
checkpoint of other settings (anything but the epoch count, which may grow: the cosine then
stretches) is refused. The weights file (``kit.weights.save_weights``) records the recipe.

``cache`` keeps every example in memory after its first read, floating-point tensors as float16
(as GNet's cache): later epochs skip the PNG decoding and target making. With
``loader_workers`` > 0 the examples are read by DataLoader worker processes instead, every
epoch (the same examples in the same batches).

A run takes a device (``kit.distributed.Process``: the CPU, or a GPU with mixed precision) and, under
torchrun, several processes, each computing its share of every global batch. Each loss is a sum
of means kept as sums and counts (``loss_terms``): a process divides its sums by the counts of
the whole batch, and the reference minibatches of each image are drawn from a generator seeded
for that image (``image_generators``, the seeds drawn for the whole batch from the run's
generator), so the processes together take the step one process would, to float rounding.
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Callable
from dataclasses import asdict, dataclass

import torch

from v2c_drake.data.gnet_dataset import Example, dataset_indices
from v2c_drake.detectors import check_name, network_class
from v2c_drake.detectors.grconvnet import GRConvNetConfig, GRConvNetDataset
from v2c_drake.detectors.hybrid import HybridConfig, HybridGrasp
from v2c_drake.detectors.hybrid import training_pair as hybrid_pair
from v2c_drake.detectors.loss_terms import LossTerm, combine
from v2c_drake.detectors.multimodal import MultiModalConfig, MultiModalDataset
from v2c_drake.detectors.multiobject import MultiObjectConfig, MultiObjectGrasp
from v2c_drake.detectors.multiobject import training_pair as multiobject_pair
from v2c_drake.errors import InputError
from v2c_drake.kit.checkpoints import checkpoint_path
from v2c_drake.kit.devices import map_tensors
from v2c_drake.kit.distributed import Process, start_process
from v2c_drake.kit.fit import Batch, Phase, fit, start_run
from v2c_drake.kit.optim import OptimizerConfig, ScheduleConfig
from v2c_drake.kit.recipes import recipe_dict
from v2c_drake.kit.weights import save_weights

DATA = "v2c data gnet --out data/gnet --images 5160 --seed 0"  # the set the recipes assume (GNet's)
STAGE = "train"  # the checkpoint's stage (one stage)


@dataclass(frozen=True)
class DetectorTrainConfig:
    """How a detector trains; the defaults are GR-ConvNet's recipe's."""

    epochs: int = 6
    batch_size: int = 8  # examples per step: images (Multi-Modal Grasp: crops, one per object)
    optimizer: OptimizerConfig = OptimizerConfig("adam", lr=1e-3, weight_decay=1e-4)
    schedule: ScheduleConfig = ScheduleConfig("cosine", warmup=50)
    clip: float | None = None  # the gradient's norm is clipped to this (None: not clipped)
    images: int | None = None  # train on the set's first N images only (None: all)
    val_images: int = 24  # val-split images whose examples give the per-epoch validation loss
    cache: bool = True  # keep examples in memory (float16) after their first read
    seed: int = 0

    def __post_init__(self):
        if min(self.epochs, self.batch_size) < 1 or self.val_images < 0:
            raise ValueError(f"need epochs >= 1, batch_size >= 1 and val_images >= 0, got {self.epochs}, "
                             f"{self.batch_size}, {self.val_images}")
        if self.images is not None and self.images < 1:
            raise ValueError(f"images must be >= 1 or null, got {self.images}")
        if self.clip is not None and self.clip <= 0:
            raise ValueError(f"clip must be > 0 or null, got {self.clip}")


@dataclass(frozen=True)
class GRConvNetRecipe:
    """GR-ConvNet's recipe, ``configs/grconvnet.yaml``: batch 8 and Adam at 1e-3 as the paper."""

    data: str = DATA
    model: GRConvNetConfig = GRConvNetConfig()
    train: DetectorTrainConfig = DetectorTrainConfig()


@dataclass(frozen=True)
class MultiModalRecipe:
    """Multi-Modal Grasp's recipe, ``configs/multimodal.yaml``."""

    data: str = DATA
    model: MultiModalConfig = MultiModalConfig()
    train: DetectorTrainConfig = DetectorTrainConfig(epochs=12, batch_size=32)


@dataclass(frozen=True)
class HybridRecipe:
    """Hybrid Grasp's recipe, ``configs/hybrid.yaml``."""

    data: str = DATA
    model: HybridConfig = HybridConfig()
    train: DetectorTrainConfig = DetectorTrainConfig(epochs=20)


@dataclass(frozen=True)
class MultiObjectRecipe:
    """Multi-Object Grasp's recipe, ``configs/multiobject.yaml``."""

    data: str = DATA
    model: MultiObjectConfig = MultiObjectConfig()
    train: DetectorTrainConfig = DetectorTrainConfig(epochs=4, batch_size=4, clip=10.0)


RECIPES: dict[str, type] = {"grconvnet": GRConvNetRecipe, "multimodal": MultiModalRecipe, "hybrid": HybridRecipe,
                            "multiobject": MultiObjectRecipe}


def override(recipe, *, epochs: int | None = None, seed: int | None = None, batch_size: int | None = None):
    """``recipe`` with the train values given (not None) put in: `v2c train detector`'s flags
    over its recipe file."""
    for flag, value in (("--epochs", epochs), ("--batch-size", batch_size)):
        if value is not None and value < 1:
            raise InputError(f"{flag} must be >= 1, got {value}")
    flags = {k: v for k, v in (("epochs", epochs), ("seed", seed), ("batch_size", batch_size)) if v is not None}
    return dataclasses.replace(recipe, train=dataclasses.replace(recipe.train, **flags))


# ---------------------------------------------------------------------------------------------
# examples


class PairDataset(torch.utils.data.Dataset):
    """Item k: ``pair(Example(root, indices[k]))``, an (input, targets) pair."""

    def __init__(self, root: pathlib.Path, indices: list[int], pair: Callable[[Example], tuple]):
        self.root, self.indices, self.pair = root, list(indices), pair

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, k: int):
        return self.pair(Example(self.root, self.indices[k]))


def examples(detector: str, root: pathlib.Path, config, indices: list[int]) -> torch.utils.data.Dataset:
    """Detector ``detector``'s training examples (input, targets) of images ``indices`` of the
    set at ``root``, for its network ``config``."""
    wanted = set(indices)
    if detector == "grconvnet":
        data = GRConvNetDataset(root, config, "all")
        return torch.utils.data.Subset(data, [k for k, i in enumerate(data.indices) if i in wanted])
    if detector == "multimodal":
        data = MultiModalDataset(root, config, "all")
        return torch.utils.data.Subset(data, [k for k, (i, _) in enumerate(data.items) if i in wanted])
    pair = hybrid_pair if detector == "hybrid" else multiobject_pair
    return PairDataset(root, indices, lambda ex: pair(ex, config))


class CachedDataset(torch.utils.data.Dataset):
    """``dataset``'s items kept in memory after their first read, floating-point tensors as
    float16 (every read, the first too, gives the float32 of the float16)."""

    def __init__(self, dataset: torch.utils.data.Dataset):
        self.dataset, self.items = dataset, {}

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, k: int):
        if k not in self.items:
            self.items[k] = map_tensors(self.dataset[k], lambda t: t.half() if t.is_floating_point() else t)
        return map_tensors(self.items[k], lambda t: t.float() if t.is_floating_point() else t)


class LossTerms(torch.nn.Module):
    """A detector's ``loss_terms`` as a module's forward, for DistributedDataParallel to wrap:
    (inputs, targets, generators) -> {name: LossTerm}; the anchor detectors draw their
    minibatches of references from ``generators`` (one per image), the others take none."""

    def __init__(self, model: torch.nn.Module):
        super().__init__()
        self.model = model

    def forward(self, inputs, targets, generators: list[torch.Generator]) -> dict[str, LossTerm]:
        if isinstance(self.model, (HybridGrasp, MultiObjectGrasp)):
            return self.model.loss_terms(inputs, targets, generator=generators)
        return self.model.loss_terms(inputs, targets)


def image_generators(seeds: torch.Tensor) -> list[torch.Generator]:
    """One CPU generator per image of a batch, seeded with ``seeds`` (drawn from the run's
    generator for the whole global batch, so an image's draws do not depend on which process
    takes it)."""
    return [torch.Generator().manual_seed(int(s)) for s in seeds]


# ---------------------------------------------------------------------------------------------
# the loop


def train(detector: str, data: str | pathlib.Path, out: str | pathlib.Path, recipe, progress: bool = True,
          log=print, device: str = "cpu", loader_workers: int = 0) -> list[dict]:
    """Makes the weights file ``out`` of detector ``detector`` from the set at ``data`` by
    ``recipe`` (its ``RECIPES`` dataclass), resuming from ``<out>.ckpt`` where there is one (see
    the module docstring), on ``device`` (``kit.devices.resolve_device``'s names; under torchrun,
    one of its processes: ``kit.distributed.start_process``), the training examples read by
    ``loader_workers`` DataLoader worker processes (0: by this one, which then keeps them in
    memory when the recipe's ``cache`` is on). Returns the per-epoch history (``kit.fit``):
    dicts with ``epoch``, ``loss`` and the loss's parts (``loss_<part>``), ``val_loss`` and
    ``seconds``."""
    check_name(detector)
    proc = start_process(device)
    if not proc.main:
        progress, log = False, lambda _: None
    if not isinstance(recipe, RECIPES[detector]):
        raise TypeError(f"a {detector} run takes a {RECIPES[detector].__name__}, got {type(recipe).__name__}")
    config, root, out = recipe.train, pathlib.Path(data), pathlib.Path(out)
    train_indices = dataset_indices(root, "train", config.images)
    try:
        val_indices = dataset_indices(root, "val", config.images)
    except InputError:  # a tiny set may have no val image: validate on training images then
        val_indices = train_indices
    train_set = examples(detector, root, recipe.model, train_indices)
    val_set = examples(detector, root, recipe.model, val_indices[: config.val_images])
    if len(train_set) == 0:
        raise InputError(f"{root}: its {len(train_indices)} training images hold no visible object to learn from")
    if config.cache:  # in this process's memory: with loader workers, only the val set
        train_set = train_set if loader_workers else CachedDataset(train_set)
        val_set = CachedDataset(val_set)
    recorded = recipe_dict(recipe)
    settings = {"detector": detector, "model": asdict(recipe.model),
                "train": {k: v for k, v in asdict(config).items() if k != "epochs"},
                "examples": len(train_set)}
    run = start_run(checkpoint_path(out), settings, recorded, config.seed,
                    lambda: network_class(detector)(recipe.model), proc, log)
    loss_terms = proc.parallel(LossTerms(run.model))

    def step(batch: Batch) -> dict[str, torch.Tensor]:
        seeds = torch.randint(2**62, (len(batch.indices),), generator=run.generator)  # the global batch's
        return share_losses(loss_terms, batch.data, proc.share(seeds), proc)

    phase = Phase(STAGE, config.epochs, config.batch_size, config.optimizer, config.schedule, config.clip)
    evaluate = lambda: {"val_loss": validation_loss(run.model, val_set, config.batch_size)}
    history = fit(run, phase, train_set, step, evaluate, loader_workers=loader_workers, progress=progress)
    run.model.eval()
    if proc.main:
        save_weights(out, run.model, recorded)
    proc.barrier()  # the weights are there for every process
    return history


def share_losses(loss_terms: torch.nn.Module, batch, seeds: torch.Tensor, proc: Process) -> dict[str, torch.Tensor]:
    """This process's part of the losses of a global batch (see ``loss_terms``: its share's sums
    over the whole batch's counts): "loss", what the step takes, and each term's mean. ``batch``:
    the collated (inputs, targets) of its share (no rows when the share is empty, so that the
    process takes part in the step's collectives), ``seeds`` their per-image seeds of the
    reference sampling."""
    batch = map_tensors(batch, lambda t: t.to(proc.device, non_blocking=True))
    with proc.autocast():
        terms = loss_terms(*batch, image_generators(seeds))
    counts = proc.total(torch.tensor([float(t.count) for t in terms.values()], dtype=torch.float64,
                                     device=proc.device))
    return {"loss": combine(terms, counts),
            **{name: t.sum / max(float(n), 1.0) for (name, t), n in zip(terms.items(), counts.tolist())}}


def validation_loss(model: torch.nn.Module, data: torch.utils.data.Dataset, batch_size: int) -> float | None:
    """The mean loss of ``data``'s examples (batches of ``batch_size``, weighted by their size)
    by ``model`` (in eval mode, without gradients: ``kit.fit``'s evaluation), the anchor
    minibatches drawn from a generator of its own (seed 0), so the run's random states are
    untouched; None when there are none."""
    if len(data) == 0:
        return None
    device = next(model.parameters()).device
    generator = torch.Generator().manual_seed(0)
    total = 0.0
    for start in range(0, len(data), batch_size):
        items = [data[i] for i in range(start, min(start + batch_size, len(data)))]
        inputs, targets = map_tensors(torch.utils.data.default_collate(items), lambda t: t.to(device))
        loss = combine(LossTerms(model)(inputs, targets, [generator] * len(items)))
        total += loss.item() * len(items)
    return total / len(data)
