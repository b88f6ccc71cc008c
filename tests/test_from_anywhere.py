"""The `v2c` command finds its shipped weights and models from any working directory.

Default paths come from the installed package (``v2c_drake.paths``), never from the working
directory: these runs start in an empty temporary folder.
"""

from __future__ import annotations

import pathlib
import subprocess
import sys

import numpy as np

from v2c_drake.commands import parse
from v2c_drake.video import write_video


def _v2c(args: list[str], cwd: pathlib.Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "v2c_drake", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_caption_uses_the_shipped_weights_from_anywhere(tmp_path):
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (30, 120, 120, 3), dtype=np.uint8)  # the 30 CNet samples
    write_video(tmp_path / "clip.mp4", frames)
    result = _v2c(["caption", "clip.mp4"], tmp_path)
    assert result.returncode == 0, result.stderr
    parse(result.stdout.strip())  # a sentence of the command grammar


def test_detect_renders_a_scenario_from_anywhere(tmp_path, tmp_path_factory, scenario_yaml):
    scenario = tmp_path_factory.mktemp("elsewhere") / "scenario.yaml"
    scenario.write_text(scenario_yaml(grasp_detector="!GNetGrasps {}"))
    result = _v2c(["detect", str(scenario), "--out", "view.png"], tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "view.png").stat().st_size > 0
    assert "Found" in result.stdout
