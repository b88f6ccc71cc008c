"""FrameLog: an append-only log of images to keep in a LeafSystem's abstract state.

Drake copies a system's abstract state on every unrestricted update event (for a Python value,
with ``copy.deepcopy``), whether or not the handler changes it. A plain list of images held there
is copied whole at each event, so recording a clip costs time quadratic in its length (and a
finished clip is copied again at every event that follows). A FrameLog is an immutable tuple of
read-only items: its copies are itself.
"""

from __future__ import annotations

import numpy as np


def read_only(image: np.ndarray) -> np.ndarray:
    """A read-only copy of ``image`` (a view into a Drake image would change with it)."""
    image = np.array(image)
    image.flags.writeable = False
    return image


class FrameLog(tuple):
    """An immutable sequence of immutable items (read-only arrays, frozen dataclasses of them)."""

    def __deepcopy__(self, memo) -> FrameLog:
        return self

    def appended(self, item) -> FrameLog:
        """A new log: this one's items, then ``item``."""
        return FrameLog((*self, item))
