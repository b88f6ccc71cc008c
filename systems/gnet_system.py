"""GNetSystem: the learned grasp detector (GNet) on the robot camera's images."""

from __future__ import annotations

import pathlib

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from v2c_drake.errors import InputError
from v2c_drake.gnet.model import Detection, GNet
from v2c_drake.kit.devices import cpu_interface, resolve_device
from v2c_drake.paths import resolve
from v2c_drake.scenario import GNetGrasps


class GNetSystem(LeafSystem):
    """Inputs ``color_image`` (ImageRgba8U) and ``depth_image`` (ImageDepth32F, metres; unused
    by an "rgb" network); outputs ``grasps`` (list[Grasp], pixel rectangles labelled by the
    classifier, as OracleGraspSystem gives), ``object_mask`` (HxW bool array) and ``colour_mask``
    (HxWx3 uint8 array), all from one ``GNet.detect`` call.

    Detection runs only when an output is evaluated and is cached on the input images, so a
    simulation that never asks costs nothing, and asking for all three outputs runs GNet once.

    ``weights``: a GNet checkpoint path (relative paths are tried from the working directory,
    then from the repository root) or a scenario ``!GNetGrasps`` config (its ``weights``,
    ``input`` and ``device``); ``input`` ("rgbd" or "rgb") must be what the network was trained
    on; the networks run on ``device`` (``kit.devices.resolve_device``'s names). A missing or
    unreadable file, or a mismatched input, is an InputError naming the file and how to train one.
    """

    def __init__(self, weights: str | pathlib.Path | GNetGrasps, input: str = "rgbd", device: str = "cpu"):
        super().__init__()
        if isinstance(weights, GNetGrasps):
            weights, input, device = weights.weights, weights.input, weights.device
        path = resolve(weights)
        self._model = GNet.load(path).to(resolve_device(device))
        if self._model.config.input != input:
            raise InputError(f"{path}: a GNet-{self._model.config.input.upper()} network, but input "
                             f"{input!r} was asked for; train one with `v2c train gnet --input {input}`")
        color = self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U()))
        depth = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F()))
        empty = Detection([], np.zeros((0, 0), bool), np.zeros((0, 0, 3), np.uint8))
        self._detection = self.DeclareCacheEntry(
            description="detection",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(empty), calc=self._calc_detection),
            prerequisites_of_calc={color.ticket(), depth.ticket()},
        )
        prerequisites = {self._detection.ticket()}
        self.DeclareAbstractOutputPort("grasps", lambda: AbstractValue.Make([]),
                                       lambda c, out: out.set_value(list(self._detect(c).grasps)),
                                       prerequisites_of_calc=prerequisites)
        self.DeclareAbstractOutputPort("object_mask", lambda: AbstractValue.Make(empty.object_mask),
                                       lambda c, out: out.set_value(self._detect(c).object_mask),
                                       prerequisites_of_calc=prerequisites)
        self.DeclareAbstractOutputPort("colour_mask", lambda: AbstractValue.Make(empty.colour_mask),
                                       lambda c, out: out.set_value(self._detect(c).colour_mask),
                                       prerequisites_of_calc=prerequisites)

    @property
    def model(self) -> GNet:
        return self._model

    def _detect(self, context) -> Detection:
        return self._detection.Eval(context)

    def _calc_detection(self, context, value) -> None:
        rgb = np.ascontiguousarray(self.GetInputPort("color_image").Eval(context).data[:, :, :3])
        depth = None
        if self._model.config.input == "rgbd":
            depth = self.GetInputPort("depth_image").Eval(context).data[:, :, 0]
        with cpu_interface(self._model.segnet, self._model.classifier):
            value.set_value(self._model.detect(rgb, depth))
