"""The one exception type for bad user input.

The `v2c` command prints an ``InputError`` as a single line and exits with status 2. Its message
names the file or value at fault and says what is allowed.
"""


class InputError(Exception):
    """A user-supplied file, field or value is not acceptable."""
