"""The synthetic GNet data set (v2c_drake.synth.gnet_scenes, v2c_drake.data.gnet_dataset) and
its command line: files and fields, depth in millimetres, resume, shards, the workers' split,
the reader."""

import json

import cv2
import numpy as np
import pytest
import torch

from v2c_drake.apps.cli import main
from v2c_drake.data.gnet_dataset import dataset_indices
from v2c_drake.gnet.classifier import ClassifierConfig
from v2c_drake.gnet.grasp import Grasp
from v2c_drake.gnet.model import GNet, GNetConfig
from v2c_drake.gnet.segnet import SegNetConfig
from v2c_drake.gnet.train import GNetDataset, JointLoss, collate
from v2c_drake.labels import CATEGORY_NAMES
from v2c_drake.parallel import contiguous_parts
from v2c_drake.apps.gnet_data import generate_dataset

torch.set_num_threads(1)

N = 3
SUFFIXES = ("_rgb.png", "_depth.png", "_class.png", "_instance.png", ".json")
TINY = GNetConfig(
    input="rgbd",
    segnet=SegNetConfig(in_channels=4, widths=(8, 16, 32), convs_per_stage=(1, 1, 1), num_classes=18),
    classifier=ClassifierConfig(input_size=32, widths=(8, 16, 16, 32, 32), hidden=(32, 32), dropout=0.0),
    resolution=(48, 64),
)


def files(root):
    return {p.name: p.read_bytes() for p in sorted(root.iterdir())}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("gnet")
    assert main(["data", "gnet", "--out", str(root), "--images", str(N), "--seed", "3", "--workers", "2"]) == 0
    return root


def test_files_and_fields(dataset):
    names = {p.name for p in dataset.iterdir()}
    assert names == {f"{i:06d}{s}" for i in range(N) for s in SUFFIXES}
    for i in range(N):
        rec = json.loads((dataset / f"{i:06d}.json").read_text())
        assert rec["index"] == i and rec["split"] in ("train", "test")
        assert (rec["width"], rec["height"]) == (480, 360)
        assert np.array(rec["camera"]["X_WC"]).shape == (4, 4)
        assert rec["camera"]["fx"] == pytest.approx(180 / np.tan(np.radians(22.5)))
        assert 3 <= len(rec["objects"]) <= 10
        classes = cv2.imread(str(dataset / f"{i:06d}_class.png"), cv2.IMREAD_UNCHANGED)
        instances = cv2.imread(str(dataset / f"{i:06d}_instance.png"), cv2.IMREAD_UNCHANGED)
        assert classes.shape == instances.shape == (360, 480)
        for o in rec["objects"]:
            assert o["category"] in CATEGORY_NAMES
            assert o["class_index"] == CATEGORY_NAMES.index(o["category"]) + 1
            mask = instances == o["instance"]
            assert o["pixels"] == mask.sum()
            if o["pixels"]:
                assert np.all(classes[mask] == o["class_index"])
                g = Grasp.from_dict(o["grasp"])
                assert g.label == o["category"]
                x, y, w, h = o["box"]
                assert abs(g.x - x) <= w / 2 and abs(g.y - y) <= h / 2
        assert set(np.unique(instances)) <= {0} | {o["instance"] for o in rec["objects"]}


def test_depth_in_millimetres(dataset):
    """The table top is 0.85 m below the camera (+-3 cm jitter): background depth ~850 mm,
    objects nearer; holes are 0."""
    depth = cv2.imread(str(dataset / "000000_depth.png"), cv2.IMREAD_UNCHANGED)
    instances = cv2.imread(str(dataset / "000000_instance.png"), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16
    table = depth[(instances == 0) & (depth > 0)]
    assert 780 < np.median(table) < 920
    objects = depth[(instances > 0) & (depth > 0)]
    assert np.median(objects) < np.median(table) - 10
    assert 0 < (depth == 0).mean() < 0.2


def test_resume_skips_complete_images_and_redoes_missing(dataset, tmp_path):
    before = files(dataset)
    assert generate_dataset(dataset, N, seed=3, progress=False) == (0, N)
    (dataset / "000001.json").unlink()  # as if interrupted before image 1 was complete
    assert generate_dataset(dataset, N, seed=3, progress=False) == (1, N - 1)
    assert files(dataset) == before


def test_shards_equal_a_single_run(dataset, tmp_path):
    """Two shards rendered one after the other in this process write the files of the 2-worker run."""
    for shard in ("1/2", "0/2"):
        assert main(["data", "gnet", "--out", str(tmp_path), "--images", str(N), "--seed", "3",
                     "--shard", shard, "--workers", "1"]) == 0
    assert files(tmp_path) == files(dataset)


def test_workers_take_runs_of_consecutive_images():
    """Every pending image goes to exactly one worker, the workers' shares differ by at most one
    image, and each share is consecutive, so a worker builds only the batches it renders."""
    pending = [3, 4, 7, 10, 11, 12, 25, 26]
    assert contiguous_parts(pending, 3) == [[3, 4, 7], [10, 11, 12], [25, 26]]
    assert contiguous_parts(pending, 1) == [pending]
    assert contiguous_parts(pending[:2], 4) == [[3], [4]]
    assert contiguous_parts([], 2) == []


def test_reader_batches_go_into_the_loss(dataset):
    data = GNetDataset(dataset, TINY, split="all")
    batch = collate([data[i] for i in range(len(data))])
    assert batch["images"].shape == (N, 4, 48, 64)
    assert batch["seg_target"].shape == (N, 48, 64) and batch["seg_target"].max() <= 17
    assert batch["crops"].shape[1:] == (3, 32, 32) and len(batch["crops"]) == len(batch["crop_labels"])
    seg, cls = JointLoss(GNet(TINY))(batch["images"], batch["seg_target"], batch["crops"], batch["crop_labels"],
                                     pixels=batch["seg_target"].numel(), crop_count=len(batch["crops"]))
    assert torch.isfinite(seg) and cls > 0
    assert sorted(dataset_indices(dataset, "train") + dataset_indices(dataset, "test")) == list(range(N))


@pytest.mark.parametrize("argv", [
    ["data", "gnet", "--out", "{tmp}/d", "--images", "2", "--shard", "2/2"],
    ["data", "gnet", "--out", "{tmp}/d", "--images", "0"],
    ["data", "gnet", "--out", "{tmp}/d", "--images", "2", "--workers", "0"],
    ["train", "gnet", "--data", "{tmp}/missing", "--out", "{tmp}/w.pt"],
    ["train", "gnet", "--data", "{tmp}", "--out", "{tmp}/w.pt", "--input", "depth"],
    ["eval", "gnet", "--data", "{tmp}/missing", "--json", "{tmp}/m.json"],
    ["eval", "gnet", "--data", "{tmp}", "--json", "{tmp}/m.json", "--input", "bgr"],
    ["detect", "{tmp}/missing.png", "--out", "{tmp}/o.png", "--weights", "{tmp}/none.pt"],
])
def test_bad_input_is_one_line_and_exit_2(argv, tmp_path, capsys):
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err
    assert not (tmp_path / "d").exists() and not (tmp_path / "w.pt").exists()
