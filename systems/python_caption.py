"""PythonCaptionSystem: a scenario's own captioner (``!PythonCaption``) on the demonstration."""

from __future__ import annotations

from systems.clip_caption import Caption, ClipCaptionSystem
from systems.frame_log import FrameLog
from v2c_drake.blocks import CaptionBlock, caption_frames


class PythonCaptionSystem(ClipCaptionSystem):
    """A ``ClipCaptionSystem`` (inputs ``frame``, ``clip_done``; output ``sentence``, empty until
    the clip has ended, then the caption) whose caption is ``block.caption(frames)``
    (``v2c_drake.blocks.make_caption_block``; frames: a list of read-only HxWx3 uint8 arrays).
    ``factory``: the scenario's ``captioner.factory``, named when ``caption`` raises or returns
    a non-str (a ``v2c_drake.errors.BlockError``: ``blocks.caption_frames``)."""

    def __init__(self, block: CaptionBlock, fps: float, factory: str):
        super().__init__(fps)
        self.block = block
        self.factory = factory

    def caption_clip(self, frames: FrameLog) -> Caption:
        return Caption(caption_frames(self.block, list(frames), self.factory))
