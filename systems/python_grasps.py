"""PythonGraspSystem: a scenario's own grasp detector (``!PythonGrasps``) on the robot camera."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from v2c_drake.blocks import GraspBlock, detect_grasps
from v2c_drake.planning.grasp_pose import CameraModel


class PythonGraspSystem(LeafSystem):
    """Inputs ``color_image`` (ImageRgba8U) and ``depth_image`` (ImageDepth32F, metres along the
    optical axis; unused by an "rgb" block); output ``grasps`` (list[Grasp], pixel rectangles in
    the robot camera's image), from ``block.detect(rgb, depth, camera)``.

    ``block``: a grasp block (``v2c_drake.blocks.make_grasp_block``): rgb HxWx3 uint8, depth HxW
    float32 (None for an "rgb" block), both copies; ``camera``: the robot camera's
    ``CameraModel`` (intrinsics, pixels, and pose X_WC); ``factory``: the scenario's
    ``grasp_detector.factory``, named when ``detect`` raises or returns something that is not a
    list of valid Grasp (a ``v2c_drake.errors.BlockError``: ``blocks.detect_grasps``).

    Detection runs only when ``grasps`` is evaluated and is cached on the images it reads, as
    in GNetSystem.
    """

    def __init__(self, block: GraspBlock, camera: CameraModel, factory: str):
        super().__init__()
        self.block = block
        self.camera = camera
        self.factory = factory
        color = self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U()))
        depth = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F()))
        images = {color.ticket(), depth.ticket()} if block.input == "rgbd" else {color.ticket()}
        self._grasps = self.DeclareCacheEntry(
            description="grasps",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make([]),
                                         calc=self._calc_grasps),
            prerequisites_of_calc=images,
        )
        self.DeclareAbstractOutputPort("grasps", lambda: AbstractValue.Make([]),
                                       lambda c, out: out.set_value(list(self._grasps.Eval(c))),
                                       prerequisites_of_calc={self._grasps.ticket()})

    def _calc_grasps(self, context, value) -> None:
        rgb = np.array(self.GetInputPort("color_image").Eval(context).data[:, :, :3])
        depth = None
        if self.block.input == "rgbd":
            depth = np.array(self.GetInputPort("depth_image").Eval(context).data[:, :, 0])
        value.set_value(detect_grasps(self.block, rgb, depth, self.camera, self.factory))
