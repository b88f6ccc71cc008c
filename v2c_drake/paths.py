"""Where the project's own files are: the repository root, the Drake models, the shipped weights.

Every default path is absolute (found from this package, never from the working directory), so
the `v2c` command works from any folder. A relative path a user gives (on the command line or in
a scenario) is taken from the working directory when it exists there, else from the repository
root (``resolve``): ``models/weights/cnet.pt`` in a scenario names the shipped file from anywhere.
"""

from __future__ import annotations

import os
import pathlib

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent
MODELS_DIR = REPO_ROOT / "models"
MODELS_PACKAGE_XML = MODELS_DIR / "package.xml"
WEIGHTS_DIR = MODELS_DIR / "weights"
SCENARIOS_DIR = REPO_ROOT / "scenarios"
CONFIGS_DIR = REPO_ROOT / "configs"
DEFAULT_SCENARIO = SCENARIOS_DIR / "stack_blocks.yaml"

# The shipped networks, by name: GNet for each input, the frame encoder, CNet and V2C.
SHIPPED_WEIGHTS = {
    "gnet_rgbd": WEIGHTS_DIR / "gnet_rgbd.pt",
    "gnet_rgb": WEIGHTS_DIR / "gnet_rgb.pt",
    "frame_encoder": WEIGHTS_DIR / "frame_encoder.pt",
    "cnet": WEIGHTS_DIR / "cnet.pt",
    "v2c": WEIGHTS_DIR / "v2c.pt",
}


def gnet_weights(input: str) -> pathlib.Path:
    """The shipped GNet weights for ``input`` ("rgbd" or "rgb")."""
    return SHIPPED_WEIGHTS[f"gnet_{input}"]


def repo_relative(path: pathlib.Path) -> str:
    """``path`` (a file of the repository) from the repository root, as a recipe names a shipped
    file: the same text on every machine, and ``resolve`` finds it from anywhere."""
    return path.relative_to(REPO_ROOT).as_posix()


def resolve(path: str | os.PathLike) -> pathlib.Path:
    """``path`` as given when it is absolute or exists from the working directory; otherwise
    the same relative path from the repository root (which need not exist either)."""
    candidate = pathlib.Path(path)
    if candidate.is_absolute() or candidate.exists():
        return candidate
    return REPO_ROOT / candidate
