"""ImageNet backbones for CNet's frame features, in plain torch with torchvision's layouts.

The paper extracts F(I_t) and F(V) with ImageNet-trained networks. Nothing can be downloaded
here, and torchvision is not a dependency, so both are written out with torchvision's exact
module names and shapes: a state dict saved from torchvision
(``torch.save(torchvision.models.vgg16(weights=...).state_dict(), "vgg16.pth")``) loads
strictly through ``from_file``.

- ``VGG16Features``: VGG16, configuration D of Simonyan and Zisserman, "Very Deep Convolutional
  Networks for Large-Scale Image Recognition" (ICLR 2015). 224x224 input; features are the
  4096-d fc7 activation. 138,357,544 parameters (134,260,544 without fc8).
- ``InceptionV3Features``: Inception-v3 of Szegedy, Vanhoucke, Ioffe, Shlens and Wojna,
  "Rethinking the Inception Architecture for Computer Vision" (CVPR 2016), as torchvision
  builds it (which follows TensorFlow's implementation, e.g. a 5x5 branch in the 35x35
  modules). 299x299 input; features are the 2048-d global average pool before ``fc``.
  27,161,264 parameters (23,834,568 without ``AuxLogits``).

Both take ImageNet-normalised (B, 3, S, S) float input and return (B, feature_dim); without a
file they are randomly initialised (PyTorch's default initialisation, seeded with
``RANDOM_INIT_SEED``: the same random network every time, so that a caption model trained on its
features reads the same features when it runs). ``.extractor()`` wraps one as a
``FeatureExtractor`` (uint8 frames in). ``make_backbone`` builds any of ``BACKBONES``, the
project's own ``FrameEncoder`` ("ours") included, as a ``FeatureExtractor``; a caption model
records which backbone it reads (``CaptionConfig.backbone``) and the sha256 of the weights it
was trained with (``backbone_digest``: the frame encoder's file, or the ImageNet weights), and
``check_backbone_weights`` refuses others.
"""

from __future__ import annotations

import hashlib
import os
import pathlib

import torch
import torch.nn as nn
import torch.nn.functional as F

from v2c_drake.cnet.encoder import FeatureExtractor, FrameEncoder, ModuleExtractor
from v2c_drake.errors import InputError


class _TorchvisionBackbone(nn.Module):
    """What both ImageNet backbones share: reading a torchvision state dict, the extractor.

    Subclasses set ``title`` (for messages), ``torchvision_name`` (the torchvision builder),
    ``input_size`` and ``feature_dim``, take ``device`` in their constructor, and say through
    ``_layout_for(state)`` which optional heads a state dict has.
    """

    title: str
    torchvision_name: str
    input_size: int
    feature_dim: int

    @classmethod
    def _layout_for(cls, state: dict[str, torch.Tensor]) -> dict:
        """Constructor arguments matching the optional parts present in ``state``."""
        raise NotImplementedError

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> _TorchvisionBackbone:
        """The network with the torchvision-format state dict (.pth) at ``path``, in eval mode.

        InputError, one line naming the file, when it is missing, not a dict of tensors, or
        its keys or shapes are not this network's (naming the first key at fault).
        """
        expected = f"expected a torchvision {cls.torchvision_name} state dict (.pth)"
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except FileNotFoundError:
            raise InputError(f"{path}: no such {cls.title} weights file; {expected}") from None
        except Exception as e:  # noqa: BLE001 - any unpickling failure is a bad file
            raise InputError(f"{path}: not a readable torch file ({type(e).__name__}); "
                             f"{expected}") from None
        if not isinstance(state, dict):
            raise InputError(f"{path}: holds a {type(state).__name__}, not a state dict; {expected}")
        for k, v in state.items():
            if not isinstance(v, torch.Tensor):
                raise InputError(f"{path}: key {k!r} holds a {type(v).__name__}, not a tensor; "
                                 f"{expected}")
        # built on the meta device and materialised uninitialised: the weights come from the file
        model = cls(**cls._layout_for(state), device="meta")
        shapes = {k: tuple(v.shape) for k, v in model.state_dict().items()}
        state = dict(state)
        for k in shapes:  # files from before PyTorch 0.4.1 have no BatchNorm step counts
            if k.endswith(".num_batches_tracked") and k not in state:
                state[k] = torch.tensor(0)
        bad = f"{path}: not a torchvision {cls.torchvision_name} state dict"
        for k in shapes:
            if k not in state:
                raise InputError(f"{bad}: no key {k!r}")
        for k in state:
            if k not in shapes:
                raise InputError(f"{bad}: unexpected key {k!r}")
        for k, shape in shapes.items():
            if tuple(state[k].shape) != shape:
                raise InputError(f"{bad}: key {k!r} has shape {tuple(state[k].shape)}, "
                                 f"expected {shape}")
        model = model.to_empty(device="cpu")
        model.load_state_dict(state, strict=True)
        return model.eval()

    def extractor(self, batch_size: int = 8, device: str | torch.device = "cpu") -> ModuleExtractor:
        """This network as a ``FeatureExtractor`` (input_size square, ImageNet normalisation)."""
        return ModuleExtractor(self, self.input_size, self.feature_dim, imagenet_normalise=True,
                               batch_size=batch_size, device=device)


# ---------------------------------------------------------------------------------------------
# VGG16 (configuration D)

# conv widths, "M" = 2x2 max-pool
_VGG16_CFG = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512, "M")


class VGG16Features(_TorchvisionBackbone):
    """VGG16 with torchvision's module names.

    ``features`` (13 3x3 convs with ReLU, 5 max-pools), ``avgpool`` (adaptive, 7x7) and
    ``classifier`` are laid out as ``torchvision.models.vgg16()`` lays them out. forward:
    (B, 3, H, W) ImageNet-normalised, H, W >= 32 (224 is the trained size) -> (B, 4096), the fc7
    activation after ReLU (``classifier[:6]``; dropout is identity in eval mode).
    ``keep_fc8=False`` drops the unused 1000-way ``classifier.6`` so that a state dict without
    it loads strictly too (``from_file`` picks this from the file).
    """

    title = "VGG16"
    torchvision_name = "vgg16"
    input_size = 224
    feature_dim = 4096

    def __init__(self, keep_fc8: bool = True, device: str | torch.device | None = None):
        super().__init__()
        layers: list[nn.Module] = []
        c = 3
        for v in _VGG16_CFG:
            if v == "M":
                layers.append(nn.MaxPool2d(kernel_size=2, stride=2))
            else:
                layers += [nn.Conv2d(c, v, kernel_size=3, padding=1, device=device),
                           nn.ReLU(inplace=True)]
                c = v
        self.features = nn.Sequential(*layers)
        self.avgpool = nn.AdaptiveAvgPool2d((7, 7))
        head: list[nn.Module] = [
            nn.Linear(512 * 7 * 7, 4096, device=device), nn.ReLU(inplace=True), nn.Dropout(0.5),
            nn.Linear(4096, 4096, device=device), nn.ReLU(inplace=True), nn.Dropout(0.5),
        ]
        if keep_fc8:
            head.append(nn.Linear(4096, 1000, device=device))  # ImageNet's classes: not a feature
        self.classifier = nn.Sequential(*head)

    @classmethod
    def _layout_for(cls, state: dict[str, torch.Tensor]) -> dict:
        return {"keep_fc8": "classifier.6.weight" in state}

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = self.features(images)  # (B, 512, H/32, W/32)
        x = self.avgpool(x).flatten(1)  # (B, 25088)
        return self.classifier[:6](x)  # (B, 4096) fc7


# ---------------------------------------------------------------------------------------------
# Inception-v3


class BasicConv2d(nn.Module):
    """Conv (no bias) -> BatchNorm (eps 0.001) -> ReLU: (B, c_in, H, W) -> (B, c_out, H', W')."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int | tuple[int, int],
                 stride: int = 1, padding: int | tuple[int, int] = 0,
                 device: str | torch.device | None = None):
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, kernel_size, stride=stride, padding=padding,
                              bias=False, device=device)
        self.bn = nn.BatchNorm2d(c_out, eps=0.001, device=device)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.bn(self.conv(x)), inplace=True)


class InceptionA(nn.Module):
    """35x35 module (the paper's figure 5, with TensorFlow's 5x5 branch): 1x1 | 1x1-5x5 |
    1x1-3x3-3x3 | avg-pool-1x1, concatenated: (B, c_in, 35, 35) -> (B, 224 + pool_features, 35, 35).
    """

    def __init__(self, c_in: int, pool_features: int, device=None):
        super().__init__()
        self.branch1x1 = BasicConv2d(c_in, 64, 1, device=device)
        self.branch5x5_1 = BasicConv2d(c_in, 48, 1, device=device)
        self.branch5x5_2 = BasicConv2d(48, 64, 5, padding=2, device=device)
        self.branch3x3dbl_1 = BasicConv2d(c_in, 64, 1, device=device)
        self.branch3x3dbl_2 = BasicConv2d(64, 96, 3, padding=1, device=device)
        self.branch3x3dbl_3 = BasicConv2d(96, 96, 3, padding=1, device=device)
        self.branch_pool = BasicConv2d(c_in, pool_features, 1, device=device)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b1 = self.branch1x1(x)
        b5 = self.branch5x5_2(self.branch5x5_1(x))
        b3 = self.branch3x3dbl_3(self.branch3x3dbl_2(self.branch3x3dbl_1(x)))
        bp = self.branch_pool(F.avg_pool2d(x, kernel_size=3, stride=1, padding=1))
        return torch.cat([b1, b5, b3, bp], 1)


class InceptionB(nn.Module):
    """Grid reduction 35 -> 17 (figure 10): stride-2 3x3 | 1x1-3x3-stride-2 3x3 | max-pool:
    (B, c_in, 35, 35) -> (B, 480 + c_in, 17, 17)."""

    def __init__(self, c_in: int, device=None):
        super().__init__()
        self.branch3x3 = BasicConv2d(c_in, 384, 3, stride=2, device=device)
        self.branch3x3dbl_1 = BasicConv2d(c_in, 64, 1, device=device)
        self.branch3x3dbl_2 = BasicConv2d(64, 96, 3, padding=1, device=device)
        self.branch3x3dbl_3 = BasicConv2d(96, 96, 3, stride=2, device=device)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b3 = self.branch3x3(x)
        b3d = self.branch3x3dbl_3(self.branch3x3dbl_2(self.branch3x3dbl_1(x)))
        bp = F.max_pool2d(x, kernel_size=3, stride=2)
        return torch.cat([b3, b3d, bp], 1)


class InceptionC(nn.Module):
    """17x17 module with 7x7 convs factorised into 1x7 and 7x1 (figure 6): 1x1 | 1x1-1x7-7x1 |
    1x1-7x1-1x7-7x1-1x7 | avg-pool-1x1, ``channels_7x7`` wide inside:
    (B, 768, 17, 17) -> (B, 768, 17, 17)."""

    def __init__(self, c_in: int, channels_7x7: int, device=None):
        super().__init__()
        c7 = channels_7x7
        self.branch1x1 = BasicConv2d(c_in, 192, 1, device=device)
        self.branch7x7_1 = BasicConv2d(c_in, c7, 1, device=device)
        self.branch7x7_2 = BasicConv2d(c7, c7, (1, 7), padding=(0, 3), device=device)
        self.branch7x7_3 = BasicConv2d(c7, 192, (7, 1), padding=(3, 0), device=device)
        self.branch7x7dbl_1 = BasicConv2d(c_in, c7, 1, device=device)
        self.branch7x7dbl_2 = BasicConv2d(c7, c7, (7, 1), padding=(3, 0), device=device)
        self.branch7x7dbl_3 = BasicConv2d(c7, c7, (1, 7), padding=(0, 3), device=device)
        self.branch7x7dbl_4 = BasicConv2d(c7, c7, (7, 1), padding=(3, 0), device=device)
        self.branch7x7dbl_5 = BasicConv2d(c7, 192, (1, 7), padding=(0, 3), device=device)
        self.branch_pool = BasicConv2d(c_in, 192, 1, device=device)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b1 = self.branch1x1(x)
        b7 = self.branch7x7_3(self.branch7x7_2(self.branch7x7_1(x)))
        b7d = x
        for conv in (self.branch7x7dbl_1, self.branch7x7dbl_2, self.branch7x7dbl_3,
                     self.branch7x7dbl_4, self.branch7x7dbl_5):
            b7d = conv(b7d)
        bp = self.branch_pool(F.avg_pool2d(x, kernel_size=3, stride=1, padding=1))
        return torch.cat([b1, b7, b7d, bp], 1)


class InceptionD(nn.Module):
    """Grid reduction 17 -> 8: 1x1-stride-2 3x3 | 1x1-1x7-7x1-stride-2 3x3 | max-pool:
    (B, 768, 17, 17) -> (B, 1280, 8, 8)."""

    def __init__(self, c_in: int, device=None):
        super().__init__()
        self.branch3x3_1 = BasicConv2d(c_in, 192, 1, device=device)
        self.branch3x3_2 = BasicConv2d(192, 320, 3, stride=2, device=device)
        self.branch7x7x3_1 = BasicConv2d(c_in, 192, 1, device=device)
        self.branch7x7x3_2 = BasicConv2d(192, 192, (1, 7), padding=(0, 3), device=device)
        self.branch7x7x3_3 = BasicConv2d(192, 192, (7, 1), padding=(3, 0), device=device)
        self.branch7x7x3_4 = BasicConv2d(192, 192, 3, stride=2, device=device)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b3 = self.branch3x3_2(self.branch3x3_1(x))
        b7 = self.branch7x7x3_4(self.branch7x7x3_3(self.branch7x7x3_2(self.branch7x7x3_1(x))))
        bp = F.max_pool2d(x, kernel_size=3, stride=2)
        return torch.cat([b3, b7, bp], 1)


class InceptionE(nn.Module):
    """8x8 module with expanded filter banks (figure 7): 1x1 | 1x1-(1x3, 3x1) | 1x1-3x3-(1x3,
    3x1) | avg-pool-1x1: (B, c_in, 8, 8) -> (B, 2048, 8, 8)."""

    def __init__(self, c_in: int, device=None):
        super().__init__()
        self.branch1x1 = BasicConv2d(c_in, 320, 1, device=device)
        self.branch3x3_1 = BasicConv2d(c_in, 384, 1, device=device)
        self.branch3x3_2a = BasicConv2d(384, 384, (1, 3), padding=(0, 1), device=device)
        self.branch3x3_2b = BasicConv2d(384, 384, (3, 1), padding=(1, 0), device=device)
        self.branch3x3dbl_1 = BasicConv2d(c_in, 448, 1, device=device)
        self.branch3x3dbl_2 = BasicConv2d(448, 384, 3, padding=1, device=device)
        self.branch3x3dbl_3a = BasicConv2d(384, 384, (1, 3), padding=(0, 1), device=device)
        self.branch3x3dbl_3b = BasicConv2d(384, 384, (3, 1), padding=(1, 0), device=device)
        self.branch_pool = BasicConv2d(c_in, 192, 1, device=device)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b1 = self.branch1x1(x)
        b3 = self.branch3x3_1(x)
        b3 = torch.cat([self.branch3x3_2a(b3), self.branch3x3_2b(b3)], 1)
        b3d = self.branch3x3dbl_2(self.branch3x3dbl_1(x))
        b3d = torch.cat([self.branch3x3dbl_3a(b3d), self.branch3x3dbl_3b(b3d)], 1)
        bp = self.branch_pool(F.avg_pool2d(x, kernel_size=3, stride=1, padding=1))
        return torch.cat([b1, b3, b3d, bp], 1)


class InceptionAux(nn.Module):
    """The auxiliary classifier on Mixed_6e's 17x17 map (avg-pool 5/3, 1x1 to 128, 5x5 to 768,
    fc to 1000). torchvision uses it for an extra loss in training; here it is held only so
    that ImageNet state dicts load strictly, and never run."""

    def __init__(self, c_in: int, num_classes: int, device=None):
        super().__init__()
        self.conv0 = BasicConv2d(c_in, 128, 1, device=device)
        self.conv1 = BasicConv2d(128, 768, 5, device=device)
        self.fc = nn.Linear(768, num_classes, device=device)


class InceptionV3Features(_TorchvisionBackbone):
    """Inception-v3 with torchvision's module names (``torchvision.models.inception_v3``).

    forward: (B, 3, 299, 299) ImageNet-normalised (H, W >= 75 work) -> (B, 2048), the global
    average pool of Mixed_7c (what torchvision feeds to dropout and ``fc``). With
    ``transform_input`` (as torchvision sets it for its ImageNet weights, which were trained on
    inputs scaled to [-1, 1]) the ImageNet normalisation is first turned into (x - 0.5) / 0.5.
    ``fc`` (2048 -> 1000) and, with ``aux_logits``, ``AuxLogits`` are held for the state dict
    only; ``aux_logits=False`` matches a state dict without them (``from_file`` picks this).
    """

    title = "Inception-v3"
    torchvision_name = "inception_v3"
    input_size = 299
    feature_dim = 2048

    def __init__(self, aux_logits: bool = True, transform_input: bool = True,
                 device: str | torch.device | None = None):
        super().__init__()
        self.transform_input = transform_input
        d = device
        # stem: 299 -> 149 -> 147 -> 147 -> pool 73 -> 73 -> 71 -> pool 35
        self.Conv2d_1a_3x3 = BasicConv2d(3, 32, 3, stride=2, device=d)
        self.Conv2d_2a_3x3 = BasicConv2d(32, 32, 3, device=d)
        self.Conv2d_2b_3x3 = BasicConv2d(32, 64, 3, padding=1, device=d)
        self.maxpool1 = nn.MaxPool2d(kernel_size=3, stride=2)
        self.Conv2d_3b_1x1 = BasicConv2d(64, 80, 1, device=d)
        self.Conv2d_4a_3x3 = BasicConv2d(80, 192, 3, device=d)
        self.maxpool2 = nn.MaxPool2d(kernel_size=3, stride=2)
        # 35x35: three InceptionA (192 -> 256 -> 288 -> 288 channels)
        self.Mixed_5b = InceptionA(192, pool_features=32, device=d)
        self.Mixed_5c = InceptionA(256, pool_features=64, device=d)
        self.Mixed_5d = InceptionA(288, pool_features=64, device=d)
        # reduction to 17x17 (768 channels), then four InceptionC
        self.Mixed_6a = InceptionB(288, device=d)
        self.Mixed_6b = InceptionC(768, channels_7x7=128, device=d)
        self.Mixed_6c = InceptionC(768, channels_7x7=160, device=d)
        self.Mixed_6d = InceptionC(768, channels_7x7=160, device=d)
        self.Mixed_6e = InceptionC(768, channels_7x7=192, device=d)
        self.AuxLogits = InceptionAux(768, 1000, device=d) if aux_logits else None
        # reduction to 8x8 (1280 channels), then two InceptionE (2048 channels)
        self.Mixed_7a = InceptionD(768, device=d)
        self.Mixed_7b = InceptionE(1280, device=d)
        self.Mixed_7c = InceptionE(2048, device=d)
        # head: global average pool -> the features; fc: ImageNet's classes, not a feature
        self.avgpool = nn.AdaptiveAvgPool2d((1, 1))
        self.fc = nn.Linear(2048, 1000, device=d)

    @classmethod
    def _layout_for(cls, state: dict[str, torch.Tensor]) -> dict:
        return {"aux_logits": any(k.startswith("AuxLogits.") for k in state)}

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = images  # (B, 3, 299, 299)
        if self.transform_input:  # ImageNet mean/std normalised -> (x - 0.5) / 0.5
            x = torch.cat([x[:, 0:1] * (0.229 / 0.5) + (0.485 - 0.5) / 0.5,
                           x[:, 1:2] * (0.224 / 0.5) + (0.456 - 0.5) / 0.5,
                           x[:, 2:3] * (0.225 / 0.5) + (0.406 - 0.5) / 0.5], 1)
        x = self.Conv2d_2b_3x3(self.Conv2d_2a_3x3(self.Conv2d_1a_3x3(x)))  # (B, 64, 147, 147)
        x = self.Conv2d_4a_3x3(self.Conv2d_3b_1x1(self.maxpool1(x)))  # (B, 192, 71, 71)
        x = self.maxpool2(x)  # (B, 192, 35, 35)
        x = self.Mixed_5d(self.Mixed_5c(self.Mixed_5b(x)))  # (B, 288, 35, 35)
        x = self.Mixed_6a(x)  # (B, 768, 17, 17)
        x = self.Mixed_6e(self.Mixed_6d(self.Mixed_6c(self.Mixed_6b(x))))  # (B, 768, 17, 17)
        x = self.Mixed_7c(self.Mixed_7b(self.Mixed_7a(x)))  # (B, 2048, 8, 8)
        return self.avgpool(x).flatten(1)  # (B, 2048)


# ---------------------------------------------------------------------------------------------
# The registry

BACKBONES = {"ours": FrameEncoder, "vgg16": VGG16Features, "inception_v3": InceptionV3Features}
RANDOM_INIT_SEED = 0  # the torch seed of an ImageNet backbone built without weights


def weights_digest(path: str | os.PathLike) -> str:
    """The sha256 (hex) of a weights file, as a caption model records its backbone's."""
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def backbone_digest(name: str, weights: str | os.PathLike | None = None,
                    frame_encoder: str | os.PathLike | None = None) -> str | None:
    """The sha256 a caption model records of the backbone ``name`` it reads, with the arguments
    of ``make_backbone``: the frame encoder's file for "ours", the ImageNet ``weights``
    otherwise (None: the seeded random initialisation, recorded as None)."""
    path = frame_encoder if name == "ours" else weights
    return None if path is None else weights_digest(path)


def check_backbone_weights(name: str, trained_sha256: str | None, weights: str | os.PathLike | None,
                           model_path: str | os.PathLike, frame_encoder: str | os.PathLike | None = None) -> None:
    """InputError, one line, unless the backbone ``name`` of ``make_backbone(name, weights,
    frame_encoder)`` reads the weights that the caption model at ``model_path`` was trained on
    (``trained_sha256``, as ``backbone_digest`` recorded it). For "ours" a model that recorded
    none is not checked; for an ImageNet backbone None is the seeded random initialisation."""
    if name == "ours":  # a missing file is named by the encoder's loader
        if trained_sha256 is not None and frame_encoder is not None and pathlib.Path(frame_encoder).is_file() \
                and weights_digest(frame_encoder) != trained_sha256:
            raise InputError(f"{frame_encoder}: not the frame encoder {model_path} was trained on "
                             f"(sha256 {trained_sha256[:16]}...); give that file with --encoder")
        return
    if trained_sha256 is None and weights is not None:
        raise InputError(f"{weights}: {model_path} was trained on a randomly initialised {name}; "
                         f"give no --backbone-weights")
    if trained_sha256 is not None:
        if weights is None:
            raise InputError(f"{model_path}: trained on {name} features from ImageNet weights "
                             f"(sha256 {trained_sha256[:16]}...); give that file with --backbone-weights")
        if not pathlib.Path(weights).is_file():
            raise InputError(f"{weights}: no such {name} weights file")
        if weights_digest(weights) != trained_sha256:
            raise InputError(f"{weights}: not the {name} weights {model_path} was trained on "
                             f"(sha256 {trained_sha256[:16]}...)")


def make_backbone(name: str, weights: str | os.PathLike | None = None,
                  frame_encoder: str | os.PathLike | None = None,
                  device: str | torch.device = "cpu") -> FeatureExtractor:
    """The backbone ``name`` of ``BACKBONES`` as a ``FeatureExtractor`` on ``device``.

    "ours": the project's ``FrameEncoder`` from its weights file ``frame_encoder``
    (``FrameEncoder.load``; ``weights`` must be None). "vgg16", "inception_v3": from the
    torchvision-format state dict ``weights``, randomly initialised (seeded) when it is None
    (``frame_encoder`` is not used). InputError, one line, for an unknown name, weights given
    to "ours", or a missing or bad file. The extractor's ``feature_dim`` is the width of F(I_t)
    (512 / 4096 / 2048). The network is frozen: in eval mode, never trained here.
    """
    if name not in BACKBONES:
        raise InputError(f"backbone {name!r}: expected one of {', '.join(BACKBONES)}")
    if name == "ours":
        if weights is not None:
            raise InputError(f"{weights}: backbone 'ours' takes no ImageNet weights (its own "
                             "come from the frame encoder's file); use vgg16 or inception_v3")
        if frame_encoder is None:
            raise ValueError("backbone 'ours' needs frame_encoder, its weights file")
        module: nn.Module = FrameEncoder.load(frame_encoder)
    else:
        cls = BACKBONES[name]
        if weights is None:
            with torch.random.fork_rng(devices=[]):  # seeded, leaving the caller's generator as it was
                torch.manual_seed(RANDOM_INIT_SEED)
                module = cls()
        else:
            module = cls.from_file(weights)
    return module.to(device).eval().extractor(device=device)
