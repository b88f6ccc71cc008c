"""Argument types of the `v2c` command: counts, seeds, durations and output paths checked when
the command line is parsed, before any work starts.

Each is an ``argparse`` ``type=``: a bad value makes the parser print one line naming the flag
and what is allowed, with exit status 2. An output path is refused when it names a folder, when
its suffix is not one the command writes, or when it cannot be written there: the file (and
any missing folder above it) is created and removed again, so that a read-only or virtual file
system or a name too long is found before the work, not after it.
"""

from __future__ import annotations

import argparse
import math
import pathlib
from collections.abc import Callable

from v2c_drake.devices import DEVICE_NAMES, is_device_name
from v2c_drake.errors import InputError
from v2c_drake.io import probe_writable


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def positive_int(text: str) -> int:
    """A count: an integer >= 1."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


MAX_IMAGES = 1_000_000  # GNet images are named with six digits
MAX_CLIPS = 100_000  # demonstration clips with five
MAX_TRIALS = 100_000  # grasp trials or imitation tasks of one run (at seconds each: weeks)


def count(maximum: int, why: str) -> Callable[[str], int]:
    """A count from 1 to ``maximum`` (``why``: the reason for the limit, for the message)."""
    def check(text: str) -> int:
        value = positive_int(text)
        if value > maximum:
            raise argparse.ArgumentTypeError(f"expected at most {maximum:,} ({why}), got {value:,}")
        return value
    check.__name__ = "count"
    return check


IMAGE_COUNT = count(MAX_IMAGES, "image files are named with six digits")
CLIP_COUNT = count(MAX_CLIPS, "clip files are named with five digits")
TRIAL_COUNT = count(MAX_TRIALS, "the most one run takes; split more over --seed")


def nonnegative_int(text: str) -> int:
    """A count that may be zero: an integer >= 0."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def seed(text: str) -> int:
    """A random seed: an integer >= 0."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a seed >= 0, got {value}")
    return value


def positive_seconds(text: str) -> float:
    """A duration: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0, got {text}")
    return value


def device(text: str) -> str:
    """A torch device name: auto, cpu, cuda or cuda:N (whether this machine has it is checked
    when the command starts, ``kit.devices.resolve_device``)."""
    if is_device_name(text):
        return text
    raise argparse.ArgumentTypeError(f"expected one of {DEVICE_NAMES}, got {text!r}")


def add_device_argument(parser: argparse.ArgumentParser, runs: str, torchrun: bool = False,
                        note: str = "") -> None:
    """``--device`` (``device``; default auto) on ``parser``; ``runs``: what runs there, and
    ``note``, for the help; ``torchrun``: a training command, whose processes under torchrun
    take a GPU each."""
    help = ("auto (default: the first CUDA GPU if there is one, else the CPU), cpu, cuda or cuda:N: "
            f"where {runs} run" + (f" ({note})" if note else "")
            + ("; under torchrun each process takes GPU LOCAL_RANK" if torchrun else ""))
    parser.add_argument("--device", type=device, default="auto", help=help)


def _writable(text: str, folder: bool) -> None:
    """``text`` (a file, or with ``folder`` a folder) can be written: the nearest existing folder
    above it is a folder, and a file is created there and removed (``io.probe_writable``); else
    one line saying why."""
    path = pathlib.Path(text)
    try:
        nearest = next(p for p in ((path,) if folder else ()) + tuple(path.parents) if p.exists())
        if not nearest.is_dir():
            raise argparse.ArgumentTypeError(f"{_shown(text)}: {nearest} is not a folder")
        probe_writable(path, folder=folder)
    except OSError as error:
        raise _unwritable(text, error) from None


def _unwritable(text: str, error: OSError) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(f"{_shown(text)}: cannot create a file there "
                                      f"({error.strerror or type(error).__name__})")


def _shown(text: str) -> str:
    """``text`` as an error names it: whole, or its ends when it is very long."""
    return text if len(text) <= 200 else f"{text[:80]}...{text[-80:]} ({len(text)} characters)"


def output_file(*suffixes: str) -> Callable[[str], str]:
    """A file the command writes, with one of ``suffixes`` (e.g. ".json"), that can be written
    there: a file is created at that place and removed again when the command line is read."""
    def check(text: str) -> str:
        path = pathlib.Path(text)
        try:
            if path.is_dir():
                raise argparse.ArgumentTypeError(f"{_shown(text)}: is a folder; give a file name")
        except OSError as error:  # a name too long for the file system
            raise _unwritable(text, error) from None
        if path.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(f"{_shown(text)}: expected a {' or '.join(suffixes)} file")
        _writable(text, folder=False)
        return text
    check.__name__ = f"{'/'.join(s.lstrip('.') for s in suffixes)} file"
    return check


def output_folder(text: str) -> str:
    """A folder the command writes into (made if missing), checked by writing a file into it."""
    path = pathlib.Path(text)
    try:
        if path.exists() and not path.is_dir():
            raise argparse.ArgumentTypeError(f"{_shown(text)}: is a file; give a folder")
    except OSError as error:  # a name too long for the file system
        raise _unwritable(text, error) from None
    _writable(text, folder=True)
    return text


def checked_output(text: str, *suffixes: str) -> str:
    """``output_file(*suffixes)`` for a path the command computes (a default under out/): an
    ``InputError`` naming it when it cannot be written."""
    try:
        return output_file(*suffixes)(text)
    except argparse.ArgumentTypeError as error:
        raise InputError(str(error)) from None


def block_name(*names: str) -> Callable[[str], str]:
    """One of ``names`` (a built-in perception block) or ``module:name``, a factory of your own
    (``v2c_drake.blocks.import_factory`` checks, imports and calls it when the command starts)."""
    def check(text: str) -> str:
        if text in names or ":" in text:
            return text
        raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from "
                                         f"{', '.join(names)}, or give module:name)")
    check.__name__ = "block"
    return check


def shift_names(figure: str | None) -> Callable[[str], tuple[str, ...]]:
    """``NAME[,NAME]``: held-out shifts (``v2c_drake.shifts``) that reach ``figure`` (None: any)."""
    def check(text: str) -> tuple[str, ...]:
        from v2c_drake.errors import InputError
        from v2c_drake.shifts import parse_shifts

        try:
            return parse_shifts(text, applies_to=figure)
        except InputError as error:
            raise argparse.ArgumentTypeError(str(error).removeprefix("--shift: ")) from None
    check.__name__ = "shift list"
    return check


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (no usage block), exit status 2;
    ``-h`` still prints the usage. Its subcommands' parsers are of the same class."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {self._explained(message)}\n")

    def _explained(self, message: str) -> str:
        """``message``, with what a flag takes when its value is missing (argparse reads a value
        that starts with '-', as in ``--shard -1/2``, as the next flag)."""
        flag = message.removeprefix("argument ").removesuffix(": expected one argument")
        if flag == message:
            return message
        for action in self._actions:
            if action.option_strings and flag == "/".join(action.option_strings) and action.help:
                return (f"{message}: {action.help.replace('%%', '%')} (a value starting with '-' "
                        f"is given as {action.option_strings[-1]}=VALUE)")
        return message
