"""ClipCaptionSystem: the sampling every captioner of a demonstration shares (CNetSystem,
PythonCaptionSystem): the clip's frames in, one caption out once the clip has ended."""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from systems.frame_log import FrameLog, read_only


@dataclass(frozen=True)
class Caption:
    """A clip's caption: the ``sentence`` and what the captioner made it from (``details``:
    CNet's ``VdmViews``; None for a captioner that says nothing more). Immutable, so its copies
    (Drake copies abstract state at every update event) are itself, as a FrameLog's are."""

    sentence: str
    details: object = None

    def __deepcopy__(self, memo) -> Caption:
        return self


class ClipCaptionSystem(LeafSystem):
    """Inputs ``frame`` (ImageRgba8U) and ``clip_done`` (AbstractValue bool); output ``sentence``
    (AbstractValue str): empty until the clip has ended, then the caption.

    Every 1/``fps`` seconds (the clip's rate) it appends the current frame (RGB, read-only) to
    its abstract state (a FrameLog); at the first update with ``clip_done`` set it calls
    ``caption_clip(frames)`` once and keeps the ``Caption`` in its state (None: not yet
    captioned, whatever the sentence: an empty one is a caption too). A subclass gives
    ``caption_clip``."""

    def __init__(self, fps: float):
        super().__init__()
        if fps <= 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.DeclareAbstractInputPort("frame", AbstractValue.Make(ImageRgba8U()))
        self.DeclareAbstractInputPort("clip_done", AbstractValue.Make(False))
        self._frames = self.DeclareAbstractState(AbstractValue.Make(FrameLog()))
        self._caption = self.DeclareAbstractState(AbstractValue.Make(None))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / fps, 0.0, self._sample)
        self.DeclareAbstractOutputPort("sentence", lambda: AbstractValue.Make(""),
                                       lambda context, out: out.set_value(self._sentence(context)))

    def caption_clip(self, frames: FrameLog) -> Caption:
        """The caption of the clip's ``frames`` (HxWx3 uint8, read-only, at the clip's rate)."""
        raise NotImplementedError

    def caption(self, context) -> Caption | None:
        """The caption in ``context`` (this system's), or None before the clip has ended."""
        return context.get_abstract_state(self._caption).get_value()

    def _sentence(self, context) -> str:
        caption = self.caption(context)
        return "" if caption is None else caption.sentence

    def _sample(self, context, state) -> None:
        if self.caption(context) is not None:
            return  # captioned already
        frame = read_only(self.GetInputPort("frame").Eval(context).data[:, :, :3])
        frames = context.get_abstract_state(self._frames).get_value().appended(frame)
        state.get_mutable_abstract_state(self._frames).set_value(frames)
        if self.GetInputPort("clip_done").Eval(context):
            state.get_mutable_abstract_state(self._caption).set_value(self.caption_clip(frames))
