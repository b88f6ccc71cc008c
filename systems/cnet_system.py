"""CNetSystem: samples the demonstration's frame stream and captions the clip once it has ended."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydrake.common.value import AbstractValue

from systems.clip_caption import Caption, ClipCaptionSystem
from systems.frame_log import FrameLog
from v2c_drake.cnet.inference import VdmViews


class CNetSystem(ClipCaptionSystem):
    """A ``ClipCaptionSystem`` (inputs ``frame``, ``clip_done``; output ``sentence``, empty
    until the clip has ended, then the caption) whose caption is ``captioner``'s (uint8
    (T, H, W, 3) frames -> (sentence, VdmViews), e.g. ``cnet.inference.VideoCaptioner
    .caption_clip``); output ``vdm_views`` (AbstractValue ``VdmViews`` or None): None until
    then, then the clip's VDM and the two views the caption was made from."""

    def __init__(self, captioner: Callable[[np.ndarray], tuple[str, VdmViews]], fps: float):
        super().__init__(fps)
        self.captioner = captioner
        self.DeclareAbstractOutputPort("vdm_views", lambda: AbstractValue.Make(None),
                                       lambda context, out: out.set_value(self._views(context)))

    def caption_clip(self, frames: FrameLog) -> Caption:
        sentence, vdm_views = self.captioner(np.stack(frames))
        return Caption(sentence, vdm_views)

    def _views(self, context) -> VdmViews | None:
        caption = self.caption(context)
        return None if caption is None else caption.details
