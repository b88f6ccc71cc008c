"""CameraRecorder: samples a camera's images at a fixed period and keeps them in its state."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from systems.frame_log import FrameLog, read_only


@dataclasses.dataclass(frozen=True)
class CameraFrame:
    """One sampled frame: time (s), RGB (H, W, 3) uint8, depth (H, W) float32 metres, labels
    (H, W) int16, each read-only; None for a port that is not connected."""

    time: float
    rgb: np.ndarray | None
    depth: np.ndarray | None
    label: np.ndarray | None


class CameraRecorder(LeafSystem):
    """Reads whichever of ``color_image``, ``depth_image``, ``label_image`` are connected every
    ``period`` seconds (so the camera renders at that rate) and appends a CameraFrame to its
    abstract state (a FrameLog); ``frames(context)`` returns them in time order."""

    def __init__(self, period: float):
        super().__init__()
        self.period = period
        self._color = self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U()))
        self._depth = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F()))
        self._label = self.DeclareAbstractInputPort("label_image", AbstractValue.Make(ImageLabel16I()))
        self._frames_index = self.DeclareAbstractState(AbstractValue.Make(FrameLog()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._record)

    def _record(self, context, state) -> None:
        def read(port, channels):
            if not port.HasValue(context):
                return None
            data = port.Eval(context).data
            return read_only(data[:, :, :channels] if channels == 3 else data[:, :, 0])

        frame = CameraFrame(time=context.get_time(), rgb=read(self._color, 3),
                            depth=read(self._depth, 1), label=read(self._label, 1))
        frames = context.get_abstract_state(self._frames_index).get_value()
        state.get_mutable_abstract_state(self._frames_index).set_value(frames.appended(frame))

    def frames(self, context) -> list[CameraFrame]:
        return list(context.get_abstract_state(self._frames_index).get_value())
