"""Perception blocks by import path: a scenario's ``!PythonGrasps`` and ``!PythonCaption``.

A scenario names a factory, ``factory: "my_pkg.module:make"`` (a module importable from
``sys.path`` and a callable in it), and ``args`` (any YAML mapping, as plain Python) that it is
called with, ``make(**args)``, when the diagram is built (``apps.diagrams``), before the
simulation. What it returns is a block:

- a grasp detector (``GraspBlock``) has ``input`` ("rgbd" or "rgb") and ``detect(rgb, depth,
  camera) -> list[Grasp]``: ``rgb`` the robot camera's HxWx3 uint8 image, ``depth`` its HxW
  float32 depth (metres along the optical axis; None for "rgb"), ``camera`` its ``CameraModel``
  (intrinsics in pixels and the pose X_WC); the grasps are pixel rectangles in that image
  (``v2c_drake.gnet.grasp.Grasp``).
- a captioner (``CaptionBlock``) has ``caption(frames) -> str``: ``frames`` the demonstration's
  frames sampled at the clip's rate, a list of read-only HxWx3 uint8 arrays; the sentence is what
  the command interpreter is given.

The built-in learned blocks are factories of this module too, ``gnet`` (``GRASP_BUILTINS``) and
``cnet``, ``v2c`` (``CAPTION_BUILTINS``), for code of one's own to build on; a scenario naming
one (``factory: gnet`` or ``"v2c_drake.blocks:gnet"``) gets the tag it is sugar for
(``scenario.BUILTIN_TAGS``: ``!GNetGrasps``, ``!CNetCaption``, ``!V2CCaption``), one block on one
device, its mask scale the scenario's cameras'.

The competing grasp detectors, which name no objects, are factories too (``DETECTOR_BUILTINS``:
``grconvnet``, ``multimodal``, ``hybrid``, ``multiobject``, each called with ``weights``), built by
``make_detector_block`` for a scenario's ``!DetectorGrasps {detector, weights}``. Their blocks
(``DetectorBlock``) take one thing more than a grasp block, the objects' true masks:
``detect(rgb, depth, objects) -> list[Grasp]``, ``objects`` (category, HxW mask) pairs from the
robot camera's label image, the grasps labelled by category (the oracle-localisation protocol,
``v2c_drake.detectors.localisation``).

Everything wrong with a block is an InputError naming the scenario field: the factory string, its
import, the call, the block's protocol (``make_grasp_block``, ``make_caption_block``), and what
``detect`` and ``caption`` return at run time (``checked_grasps``, ``checked_caption``). What a
block raises or returns wrongly while the simulation runs is a ``BlockError`` (an InputError
with the field), so that a trial can fail that task with the reason and go on.

A scenario with a Python block runs that block's code, as a Python program would: give only
factories you trust. Standard-library callables are not factories and are refused before any
is called.
"""

from __future__ import annotations

import importlib
import math
import reprlib
import sys
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Protocol

import numpy as np

from v2c_drake.errors import BlockError, InputError
from v2c_drake.gnet.grasp import Grasp
from v2c_drake.paths import SHIPPED_WEIGHTS, resolve

if TYPE_CHECKING:
    from v2c_drake.cnet.inference import VideoCaptioner
    from v2c_drake.detectors.localisation import Objects
    from v2c_drake.gnet.model import GNet
    from v2c_drake.planning.grasp_pose import CameraModel

GRASP_FIELD = "grasp_detector.factory"  # the scenario fields its messages name
DETECTOR_FIELD = "grasp_detector.detector"
CAPTION_FIELD = "captioner.factory"
GRASP_INPUTS = ("rgbd", "rgb")
GRASP_PROTOCOL = "input ('rgbd' or 'rgb') and detect(rgb, depth, camera) -> list[Grasp]"
CAPTION_PROTOCOL = "caption(frames) -> str"


class GraspBlock(Protocol):
    """A grasp detector: see the module docstring."""

    input: str

    def detect(self, rgb: np.ndarray, depth: np.ndarray | None,
               camera: CameraModel) -> list[Grasp]: ...


class CaptionBlock(Protocol):
    """A captioner: see the module docstring."""

    def caption(self, frames: list[np.ndarray]) -> str: ...


class GNetBlock:
    """GNet (``gnet.model.GNet``) as a grasp block: the grasps of ``GNet.detect``."""

    def __init__(self, model: GNet):
        self.model = model
        self.input = model.config.input

    def detect(self, rgb: np.ndarray, depth: np.ndarray | None,
               camera: CameraModel) -> list[Grasp]:
        return list(self.model.detect(rgb, depth).grasps)


class CNetBlock:
    """A ``cnet.inference.VideoCaptioner`` (CNet or V2C) as a caption block."""

    def __init__(self, captioner: VideoCaptioner):
        self.captioner = captioner

    def caption(self, frames: list[np.ndarray]) -> str:
        return self.captioner(np.stack(frames))


def gnet(weights: str = str(SHIPPED_WEIGHTS["gnet_rgbd"]), input: str = "rgbd") -> GNetBlock:
    """GNet from a checkpoint (found as ``scenario.GNetGrasps.weights`` is); ``input`` must be
    what it was trained on. The same grasps as ``!GNetGrasps {weights, input}``."""
    from v2c_drake.gnet.model import GNet  # torch, loaded when a GNet is made

    path = resolve(weights)
    model = GNet.load(path)
    if model.config.input != input:
        raise InputError(f"{path}: a GNet-{model.config.input.upper()} network, but input "
                         f"{input!r} was asked for")
    return GNetBlock(model)


def cnet(weights: str = str(SHIPPED_WEIGHTS["cnet"]), scale: float | None = None,
         encoder: str = str(SHIPPED_WEIGHTS["frame_encoder"]),
         masker_weights: str = str(SHIPPED_WEIGHTS["gnet_rgb"])) -> CNetBlock:
    """The CNet captioner from a checkpoint, the frame encoder and the GNet-RGB masker it was
    trained with; ``scale``: ``cnet.maskers.demo_to_robot_scale`` of the scenario's cameras
    (None: the data sets' cameras')."""
    from v2c_drake.cnet.inference import VideoCaptioner  # torch, loaded when a captioner is made

    return CNetBlock(VideoCaptioner.load(resolve(weights), resolve(encoder), scale=scale,
                                         masker_weights=resolve(masker_weights)))


def v2c(weights: str = str(SHIPPED_WEIGHTS["v2c"]), scale: float | None = None,
        encoder: str = str(SHIPPED_WEIGHTS["frame_encoder"]),
        masker_weights: str = str(SHIPPED_WEIGHTS["gnet_rgb"])) -> CNetBlock:
    """The V2C baseline captioner; as ``cnet``."""
    return cnet(weights, scale, encoder, masker_weights)


class DetectorBlock:
    """A class-agnostic grasp detector (``v2c_drake.detectors``) under the oracle-localisation
    protocol: ``input`` ("rgbd" or "rgb": what the network sees), ``detect(rgb, depth, objects)``
    the grasps of ``detectors.localisation.localised_grasps``, labelled by category."""

    def __init__(self, name: str, model):
        from v2c_drake.detectors import INPUTS

        self.name = name
        self.model = model
        self.input = INPUTS[name]

    def detect(self, rgb: np.ndarray, depth: np.ndarray | None, objects: Objects) -> list[Grasp]:
        from v2c_drake.detectors.localisation import localised_grasps

        return localised_grasps(self.model, rgb, depth if self.input == "rgbd" else None, objects)


def _detector(name: str) -> Callable[..., DetectorBlock]:
    def make(weights: str = "", device: str = "cpu") -> DetectorBlock:
        from v2c_drake.detectors import load_detector  # torch, loaded when a detector is made
        from v2c_drake.kit.devices import resolve_device

        return DetectorBlock(name, load_detector(name, weights).to(resolve_device(device)))

    make.__name__ = make.__qualname__ = name
    make.__doc__ = (f"The {name} detector from its weights file (found as ``scenario.GNetGrasps.weights`` "
                    f"is; empty: ``models/weights/{name}.pt``), on ``device``.")
    return make


grconvnet = _detector("grconvnet")
multimodal = _detector("multimodal")
hybrid = _detector("hybrid")
multiobject = _detector("multiobject")

GRASP_BUILTINS: dict[str, Callable[..., GraspBlock]] = {"gnet": gnet}
CAPTION_BUILTINS: dict[str, Callable[..., CaptionBlock]] = {"cnet": cnet, "v2c": v2c}
DETECTOR_BUILTINS: dict[str, Callable[..., DetectorBlock]] = {
    "grconvnet": grconvnet, "multimodal": multimodal, "hybrid": hybrid, "multiobject": multiobject}


def import_factory(spec: str, field: str, builtins: Mapping[str, Callable]) -> Callable:
    """The callable ``spec`` names: a key of ``builtins`` or "module:name" (the module imported
    from ``sys.path``, the attribute looked up). Anything else is an InputError starting with
    ``field`` (the scenario field, e.g. ``GRASP_FIELD``)."""
    if spec in builtins:
        return builtins[spec]
    module_name, _, name = spec.partition(":")
    if not all(part.isidentifier() for part in (*module_name.split("."), name)):
        raise InputError(f"{field}: {spec!r} is not of the form 'module:name' nor a built-in "
                         f"({', '.join(builtins)})")
    if module_name.split(".")[0] in sys.stdlib_module_names:  # os:makedirs, shutil:rmtree, ...
        raise InputError(f"{field}: {spec!r} is in Python's standard library, not a perception "
                         f"factory; give a module of your own ('my_pkg.module:make') or a "
                         f"built-in ({', '.join(builtins)})")
    try:
        module = importlib.import_module(module_name)
    except Exception as error:  # the module's own code may raise anything
        raise InputError(f"{field}: cannot import {module_name!r}: {_describe(error)}") from None
    if not hasattr(module, name):
        raise InputError(f"{field}: module {module_name!r} has no attribute {name!r}")
    factory = getattr(module, name)
    if not callable(factory):
        raise InputError(f"{field}: {spec!r} is {_describe_value(factory)}, not a callable")
    return factory


def make_grasp_block(spec: str, args: Mapping) -> GraspBlock:
    """``import_factory(spec)(**args)`` (built-ins: ``GRASP_BUILTINS``), checked to be a grasp
    block; any problem is an InputError naming ``grasp_detector.factory``."""
    block = _call(spec, args, GRASP_FIELD, GRASP_BUILTINS)
    detect = getattr(block, "detect", None)
    if not callable(detect) or not hasattr(block, "input"):
        missing = "a detect method" if not callable(detect) else "an input attribute"
        raise InputError(f"{GRASP_FIELD}: {spec!r} returned {_describe_value(block)} without "
                         f"{missing}; a grasp detector has {GRASP_PROTOCOL}")
    if block.input not in GRASP_INPUTS:
        raise InputError(f"{GRASP_FIELD}: {spec!r} returned a grasp detector whose input is "
                         f"{block.input!r}; allowed: {', '.join(GRASP_INPUTS)}")
    return block


def make_detector_block(detector: str, weights: str = "", device: str = "cpu") -> DetectorBlock:
    """``DETECTOR_BUILTINS[detector](weights, device)``: an InputError naming
    ``grasp_detector.detector`` for an unknown name, and the weights file (and how to train one)
    when it cannot be loaded."""
    if detector not in DETECTOR_BUILTINS:
        raise InputError(f"{DETECTOR_FIELD}: {detector!r}; allowed: {', '.join(DETECTOR_BUILTINS)}")
    return DETECTOR_BUILTINS[detector](weights, device)


def make_caption_block(spec: str, args: Mapping) -> CaptionBlock:
    """``import_factory(spec)(**args)`` (built-ins: ``CAPTION_BUILTINS``), checked to be a
    caption block; any problem is an InputError naming ``captioner.factory``."""
    block = _call(spec, args, CAPTION_FIELD, CAPTION_BUILTINS)
    if not callable(getattr(block, "caption", None)):
        raise InputError(f"{CAPTION_FIELD}: {spec!r} returned {_describe_value(block)} without a "
                         f"caption method; a captioner has {CAPTION_PROTOCOL}")
    return block


def detect_grasps(block: GraspBlock, rgb: np.ndarray, depth: np.ndarray | None,
                  camera: CameraModel, spec: str) -> list[Grasp]:
    """``block.detect(rgb, depth, camera)`` checked (``checked_grasps``); whatever it raises is
    a ``BlockError`` naming ``grasp_detector.factory`` and what was raised."""
    try:
        grasps = block.detect(rgb, depth, camera)
    except Exception as error:  # a user's block may raise anything
        raise BlockError(GRASP_FIELD, f"{spec!r}: detect raised {_describe(error)}") from None
    return checked_grasps(grasps, spec, rgb.shape[:2])


def caption_frames(block: CaptionBlock, frames: list[np.ndarray], spec: str) -> str:
    """``block.caption(frames)`` checked (``checked_caption``); whatever it raises is a
    ``BlockError`` naming ``captioner.factory`` and what was raised."""
    try:
        sentence = block.caption(frames)
    except Exception as error:  # a user's block may raise anything
        raise BlockError(CAPTION_FIELD, f"{spec!r}: caption raised {_describe(error)}") from None
    return checked_caption(sentence, spec)


_GRASP_NUMBERS = ("x", "y", "theta", "width", "height", "score")


def checked_grasps(grasps, spec: str, image_shape: tuple[int, int]) -> list[Grasp]:
    """``grasps`` (what the ``detect`` of factory ``spec``'s block returned for an image of
    ``image_shape`` (H, W) pixels) if it is a list of Grasp whose numbers are finite reals,
    whose centre lies inside the image, whose sides are > 0 pixels and whose label is a str;
    else a ``BlockError`` naming ``grasp_detector.factory`` and what was wrong."""
    if not isinstance(grasps, list):
        raise BlockError(GRASP_FIELD, f"{spec!r}: detect returned {_describe_value(grasps)}, "
                                      f"not a list of Grasp")
    height, width = image_shape
    for i, grasp in enumerate(grasps):
        where = f"{spec!r}: detect returned"
        if not isinstance(grasp, Grasp):
            raise BlockError(GRASP_FIELD, f"{where} a list holding {_describe_value(grasp)} at "
                                          f"[{i}], not a list of Grasp")
        for name in _GRASP_NUMBERS:
            value = getattr(grasp, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise BlockError(GRASP_FIELD, f"{where} grasp [{i}] with {name} "
                                              f"{_describe_value(value)}; it must be a real number")
            if not math.isfinite(value):
                raise BlockError(GRASP_FIELD, f"{where} grasp [{i}] with {name} {value}; it must "
                                              f"be finite")
        if not (-0.5 <= grasp.x <= width - 0.5 and -0.5 <= grasp.y <= height - 0.5):
            raise BlockError(GRASP_FIELD, f"{where} grasp [{i}] centred at ({grasp.x:g}, "
                                          f"{grasp.y:g}), outside the {width}x{height} image")
        if not (grasp.width > 0 and grasp.height > 0):
            raise BlockError(GRASP_FIELD, f"{where} grasp [{i}] of {grasp.width:g}x"
                                          f"{grasp.height:g} pixels; its sides must be > 0")
        if not isinstance(grasp.label, str):
            raise BlockError(GRASP_FIELD, f"{where} grasp [{i}] labelled "
                                          f"{_describe_value(grasp.label)}; a label is a str")
    return grasps


def checked_caption(sentence, spec: str) -> str:
    """``sentence`` (what the ``caption`` of factory ``spec``'s block returned) if it is a str,
    else a ``BlockError`` naming ``captioner.factory`` and what was returned."""
    if not isinstance(sentence, str):
        raise BlockError(CAPTION_FIELD, f"{spec!r}: caption returned "
                                        f"{_describe_value(sentence)}, not a str")
    return sentence


def _call(spec: str, args: Mapping, field: str, builtins: Mapping[str, Callable]):
    factory = import_factory(spec, field, builtins)
    try:
        return factory(**args)
    except Exception as error:  # a user's factory may raise anything
        raise InputError(f"{field}: {spec!r} raised {_describe(error)}") from None


def _describe(error: BaseException) -> str:
    """``Type: message`` of an exception, on one line."""
    message = " ".join(str(error).split())
    return f"{type(error).__name__}: {message}" if message else type(error).__name__


def _describe_value(value) -> str:
    """A value's type and, unless it is the default ``<... object at 0x...>``, a short repr of
    it, on one line: ``a dict ({'x': 1})``, ``a Detector``."""
    if value is None:
        return "None"
    name = type(value).__name__
    described = f"{'an' if name[0].lower() in 'aeiou' else 'a'} {name}"
    if type(value).__repr__ is object.__repr__:
        return described
    return f"{described} ({' '.join(reprlib.repr(value).split())})"
