"""PythonCaptionSystem: a scenario's own captioner (``!PythonCaption``) on the demonstration."""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from systems.frame_log import FrameLog, read_only
from v2c_drake.blocks import CaptionBlock, caption_frames


class PythonCaptionSystem(LeafSystem):
    """Inputs ``frame`` (ImageRgba8U) and ``clip_done`` (AbstractValue bool); output
    ``sentence`` (AbstractValue str): empty until the clip has ended, then the caption.

    Every 1/``fps`` seconds (the clip's rate) it appends the current frame (RGB) to its abstract
    state (a FrameLog), as CNetSystem does; at the first update with ``clip_done`` set it calls
    ``block.caption(frames)`` (``v2c_drake.blocks.make_caption_block``; frames: a list of
    read-only HxWx3 uint8 arrays) once and keeps the sentence in its state. ``factory``: the
    scenario's ``captioner.factory``, named when ``caption`` raises or returns a non-str (a
    ``v2c_drake.errors.BlockError``: ``blocks.caption_frames``).
    """

    def __init__(self, block: CaptionBlock, fps: float, factory: str):
        super().__init__()
        if fps <= 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.block = block
        self.factory = factory
        self.DeclareAbstractInputPort("frame", AbstractValue.Make(ImageRgba8U()))
        self.DeclareAbstractInputPort("clip_done", AbstractValue.Make(False))
        self._frames = self.DeclareAbstractState(AbstractValue.Make(FrameLog()))
        self._sentence = self.DeclareAbstractState(AbstractValue.Make(None))  # None: not yet
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / fps, 0.0, self._sample)
        self.DeclareAbstractOutputPort("sentence", lambda: AbstractValue.Make(""),
                                       self._calc_sentence)

    def _sample(self, context, state) -> None:
        if context.get_abstract_state(self._sentence).get_value() is not None:
            return  # captioned already
        frame = read_only(self.GetInputPort("frame").Eval(context).data[:, :, :3])
        frames = context.get_abstract_state(self._frames).get_value().appended(frame)
        state.get_mutable_abstract_state(self._frames).set_value(frames)
        if self.GetInputPort("clip_done").Eval(context):
            sentence = caption_frames(self.block, list(frames), self.factory)
            state.get_mutable_abstract_state(self._sentence).set_value(sentence)

    def _calc_sentence(self, context, output) -> None:
        output.set_value(context.get_abstract_state(self._sentence).get_value() or "")
