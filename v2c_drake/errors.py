"""The one exception type for bad user input.

The `v2c` command prints an ``InputError`` as a single line and exits with status 2. Its message
names the file or value at fault and says what is allowed.
"""


class InputError(Exception):
    """A user-supplied file, field or value is not acceptable."""


class BlockError(InputError):
    """A scenario's perception block (``!PythonGrasps``, ``!PythonCaption``) raised or returned
    something it may not while it ran; ``field`` is the scenario field that names the block
    (``grasp_detector.factory`` or ``captioner.factory``)."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field
