"""The grasp trials' verdict (raised 10 cm and held 3 s) and runner, and the task trials' runner.

Each trial simulates a real pick; the verdict's thresholds are moved to show that they decide.
"""

from __future__ import annotations

import dataclasses
import json
import sys

import pytest

from v2c_drake.apps.grasp_trials import TrialConfig, grasp_detector_for, run_grasp_trials, run_trial, summarise
from v2c_drake.apps.merge import merge
from v2c_drake.apps.task_trials import run_task_trials
from v2c_drake.errors import InputError
from v2c_drake.scenario import OracleGrasps

SEED = 3  # a trial whose oracle pick succeeds (the blue block, 2 distractors)


@pytest.fixture(scope="module")
def lifted():
    return run_trial("blue_block", SEED, OracleGrasps())


def test_a_pick_raised_and_held_succeeds(lifted):
    assert lifted.success and lifted.reason == ""
    assert lifted.rise_m >= TrialConfig().raise_m


def test_a_pick_not_raised_far_enough_is_missed(lifted):
    higher = dataclasses.replace(TrialConfig(), raise_m=lifted.rise_m + 0.05)
    result = run_trial("blue_block", SEED, OracleGrasps(), higher)
    assert not result.success and result.reason == "missed"
    assert result.rise_m == pytest.approx(lifted.rise_m, abs=1e-3)


def test_an_object_that_is_not_seen_is_no_plan():
    config = dataclasses.replace(TrialConfig(), object_x=(0.95, 0.96), object_y=(0.5, 0.51))
    result = run_trial("red_block", SEED, OracleGrasps(), config)  # outside the camera's view
    assert not result.success and result.reason == "ik_failed"
    (failure,) = summarise([result])["failures"]  # the report says why there was no plan
    assert failure["reason"] == "ik_failed" and "red_block" in failure["detail"]


def test_the_runner_reports_per_category_and_shards_cover_the_trials(tmp_path):
    whole, results = run_grasp_trials(3, 0, OracleGrasps(), str(tmp_path / "all.json"),
                                      progress=False)
    assert json.loads((tmp_path / "all.json").read_text()) == whole
    assert whole["trials"] == 3 and [r.seed for r in results] == [0, 1, 2]
    assert list(whole["per_category"]) == ["pink_block", "blue_block", "yellow_block"]
    assert not (tmp_path / "all.json.trials.jsonl").exists()
    parts = [run_grasp_trials(3, 0, OracleGrasps(), str(tmp_path / f"s{k}.json"), progress=False,
                              shard=(k, 2))[1] for k in (0, 1)]
    assert sorted(parts[0] + parts[1], key=lambda r: r.seed) == results
    merged = merge(tmp_path / "merged.json", [tmp_path / "s1.json", tmp_path / "s0.json"])
    assert merged == whole
    with pytest.raises(InputError, match="shard 1/2 is missing"):
        merge(tmp_path / "m.json", [tmp_path / "s0.json"])


def test_the_task_runner_judges_imitations_and_its_shards_merge(tmp_path):
    whole = run_task_trials(2, 0, "oracle", "oracle", str(tmp_path / "tasks.json"), progress=False)
    assert whole["tasks"] == 2 and whole["successes"] == 2 and whole["failures"] == []
    assert json.loads((tmp_path / "tasks.json").read_text()) == whole
    parts = [tmp_path / f"t{k}.json" for k in (0, 1)]
    for k, path in enumerate(parts):
        assert run_task_trials(2, 0, "oracle", "oracle", str(path), shard=(k, 2),
                               progress=False)["tasks"] == 1
    assert merge(tmp_path / "merged.json", parts) == whole


FLAKY_BLOCKS = '''\
from v2c_drake import blocks

CALLS = []


class FirstDetectFails:
    """GNet-RGBD's grasps, except that the first detect in this process raises."""

    input = "rgbd"

    def __init__(self):
        self.gnet = blocks.gnet()

    def detect(self, rgb, depth, camera):
        CALLS.append(1)
        if len(CALLS) == 1:
            raise RuntimeError("lost the calibration")
        return self.gnet.detect(rgb, depth, camera)


class CaptionFails:
    def caption(self, frames):
        raise ValueError("no sentence")


def first_detect_fails():
    return FirstDetectFails()


def caption_fails():
    return CaptionFails()
'''


@pytest.fixture
def flaky_blocks(tmp_path, monkeypatch):
    """``flaky_blocks.py`` (blocks of one's own that fail) importable from a temporary folder."""
    (tmp_path / "flaky_blocks.py").write_text(FLAKY_BLOCKS)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield
    sys.modules.pop("flaky_blocks", None)


def test_a_grasp_block_that_raises_fails_its_trial_and_the_others_go_on(flaky_blocks, tmp_path):
    detector = grasp_detector_for("flaky_blocks:first_detect_fails", "rgbd")
    summary, results = run_grasp_trials(2, 0, detector, str(tmp_path / "g.json"), progress=False)
    assert [r.reason for r in results] == ["block_error", ""]
    assert summary["failures_by_reason"] == {"block_error": 1}
    assert summary["failures"][0]["detail"] == ("grasp_detector.factory: 'flaky_blocks:first_detect_fails': "
                                                "detect raised RuntimeError: lost the calibration")


def test_a_caption_block_that_raises_fails_its_task_at_the_caption_stage(flaky_blocks, tmp_path):
    summary = run_task_trials(1, 0, "flaky_blocks:caption_fails", "oracle", str(tmp_path / "t.json"),
                              progress=False)
    (failure,) = summary["failures"]
    assert failure["stage"] == "caption" and failure["understood"] == ""
    assert failure["reason"] == ("captioner.factory: 'flaky_blocks:caption_fails': caption raised "
                                 "ValueError: no sentence")
    assert json.loads((tmp_path / "t.json").read_text()) == summary
