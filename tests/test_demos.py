"""Synthetic demonstration clips (`v2c data demos`): files, annotations, VDM, resume, shards."""

import json

import numpy as np
import pytest

from v2c_drake.apps.caption_commands import RANGE_NAMES
from v2c_drake.apps.cli import main
from v2c_drake.cnet.maskers import GroundTruthMasker
from v2c_drake.cnet.vdm import video_difference_map
from v2c_drake.commands import parse
from v2c_drake.data.demo_clips import instance_masks, load_split
from v2c_drake.gnet.colour_mask import colour_mask
from v2c_drake.errors import InputError
from v2c_drake.shifts import DEMO_RANGES
from v2c_drake.apps.demo_data import generate_demos
from v2c_drake.video import read_video

SEED = 33  # clip 0 puts a block into a cup, clip 1 is a wait clip


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("demos")
    summary = generate_demos(out, 2, SEED, progress=False)
    assert summary.rendered == 2
    return out


def _records(out):
    return [json.loads((out / "clips" / f"demo_{i:05d}.json").read_text()) for i in range(2)]


def changed_fraction(vdm: np.ndarray) -> float:
    """The share of a VDM's pixels with any non-zero channel."""
    return float(np.count_nonzero(vdm.any(axis=2))) / (vdm.shape[0] * vdm.shape[1])


def test_videos_and_annotations(dataset):
    clips = load_split(dataset, "all")
    assert sorted(c.clip_id for c in clips) == ["demo_00000", "demo_00001"]
    records = {r["clip_id"]: r for r in _records(dataset)}
    for clip in clips:
        record = records[clip.clip_id]
        frames, fps = read_video(dataset / "clips" / f"{clip.clip_id}.mp4")
        assert fps == pytest.approx(15)
        assert len(frames) == record["num_frames"] == clip.last_frame + 1
        assert 3 * 15 <= len(frames) <= 6 * 15 + 1
        assert frames.shape[1] == frames.shape[2]  # cropped square
        assert clip.first_frame == 0 and clip.command == record["command"]
        parse(clip.command)
        # the hand is out of view in the first and last frame, in view in between
        assert not record["hand_visible"][0] and not record["hand_visible"][-1]
        assert any(record["hand_visible"])


def test_moved_object_moved_and_wait_vdm_is_empty(dataset):
    moved, wait = _records(dataset)
    assert moved["moved"] is not None and parse(moved["command"]).verb != "wait"
    assert wait["moved"] is None and parse(wait["command"]).verb == "wait"
    energies = []
    for record in (moved, wait):
        first, last = instance_masks(dataset, record["clip_id"])
        names = [o["name"] for o in record["objects"]]
        if record["moved"]:
            k = names.index(record["moved"]) + 1
            assert (first == k).any() and (last == k).any()
            assert ((first == k) != (last == k)).sum() > 20  # its mask moved
        frames, _ = read_video(dataset / "clips" / f"{record['clip_id']}.mp4")
        masker = GroundTruthMasker(first, last)
        masks = [colour_mask(f, masker.object_mask(f, w)) for f, w in ((frames[0], "first"), (frames[-1], "last"))]
        energies.append(changed_fraction(video_difference_map(*masks)))
    assert energies[0] > 0.002
    assert energies[1] < 0.0005


def test_resume_skips_finished_clips(dataset):
    stamps = [p.stat().st_mtime_ns for p in sorted((dataset / "clips").iterdir())]
    summary = generate_demos(dataset, 2, SEED, progress=False)
    assert summary.rendered == 0 and summary.skipped == 2
    assert stamps == [p.stat().st_mtime_ns for p in sorted((dataset / "clips").iterdir())]


def test_a_shard_renders_what_the_single_run_rendered(dataset, tmp_path):
    summary = generate_demos(tmp_path, 2, SEED, shard=(1, 2), progress=False)
    assert summary.rendered == 1
    for name in ("demo_00001.json", "demo_00001_first.png", "demo_00001_last.png"):
        assert (tmp_path / "clips" / name).read_bytes() == (dataset / "clips" / name).read_bytes()
    assert not (tmp_path / "clips" / "demo_00000.json").exists()


def test_two_workers_write_what_one_process_wrote(dataset, tmp_path):
    summary = generate_demos(tmp_path, 2, SEED, progress=False, workers=2)
    assert summary.rendered == 2 and sum(summary.splits.values()) == 2
    for i in range(2):
        for suffix in (".json", "_first.png", "_last.png"):
            name = f"demo_{i:05d}{suffix}"
            assert (tmp_path / "clips" / name).read_bytes() == (dataset / "clips" / name).read_bytes()
    for split in ("train.txt", "val.txt", "test.txt"):
        assert (tmp_path / split).read_text() == (dataset / split).read_text()


@pytest.mark.parametrize("argv", [
    ["data", "demos", "--out", "X", "--clips", "2", "--shard", "2/2"],
    ["data", "demos", "--out", "X", "--clips", "2", "--shard", "one"],
    ["data", "demos", "--out", "X", "--clips", "2", "--workers", "0"],
    ["data", "demos", "--out", "X", "--clips", "2", "--ranges", "sideways"],
])
def test_bad_input_is_one_line_and_exit_2(argv, tmp_path, capsys):
    argv = [a if a != "X" else str(tmp_path / "d") for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and any(flag in err for flag in ("--shard", "--workers", "--ranges"))
    assert not (tmp_path / "d").exists()


def test_a_wide_set_is_recorded_and_not_resumed_as_the_station_s(tmp_path):
    assert RANGE_NAMES == tuple(DEMO_RANGES)  # the command line offers every range
    generate_demos(tmp_path, 1, SEED, progress=False, ranges="wide")
    assert json.loads((tmp_path / "clips" / "demo_00000.json").read_text())["ranges"] == "wide"
    with pytest.raises(InputError, match="'wide' ranges"):
        generate_demos(tmp_path, 2, SEED, progress=False)
    assert not (tmp_path / "clips" / "demo_00001.json").exists()
