"""Multi-Modal Grasp (v2c_drake.detectors.multimodal): shapes, training, crops and targets."""

import math

import cv2
import numpy as np
import pytest
import torch

from v2c_drake.data.gnet_dataset import Example
from v2c_drake.detectors.loss_terms import combine
from v2c_drake.detectors.multimodal import (MULTIMODAL_PAPER, TARGETS, Crop, MultiModalConfig,
                                            MultiModalDataset, MultiModalGrasp, crop_input)
from v2c_drake.gnet.grasp import Grasp, angle_difference, rectangle_corners, rectangle_iou, visible_objects
from v2c_drake.apps.gnet_data import generate_dataset

torch.set_num_threads(1)

TINY = MultiModalConfig(crop_size=32, stem=8, widths=(8, 16), blocks=(1, 1), hidden=(32,), min_side_px=16.0)


def scene(seed: int, size: int = 64):
    """A grey table 1 m below the camera with one coloured block 5 cm tall, placed and turned by
    ``seed``: rgb (size, size, 3) uint8, depth (size, size) metres, its mask and its grasp."""
    rng = np.random.default_rng(seed)
    rgb = np.clip(rng.normal(110, 6, (size, size, 3)), 0, 255).astype(np.uint8)
    depth = np.full((size, size), 1.0, np.float32)
    g = Grasp(*rng.uniform(24, size - 24, 2), rng.uniform(-1.5, 1.5), rng.uniform(18, 26), rng.uniform(9, 14))
    corners = np.round(rectangle_corners(g)).astype(np.int32)
    mask = np.zeros((size, size), np.uint8)
    cv2.fillPoly(mask, [corners], 1)
    rgb[mask > 0] = (200, 40, 40)
    depth[mask > 0] = 0.95
    return rgb, depth, mask, g


def assert_same_grasp(found: Grasp, truth: Grasp, tolerance_px: float = 1e-4):
    assert math.hypot(found.x - truth.x, found.y - truth.y) <= tolerance_px
    assert math.degrees(angle_difference(found.closing_angle, truth.closing_angle)) <= 1e-3
    assert found.opening_px == pytest.approx(truth.opening_px, abs=tolerance_px)
    assert max(found.width, found.height) == pytest.approx(max(truth.width, truth.height), abs=tolerance_px)
    assert found.width >= found.height


def test_output_shapes():
    net = MultiModalGrasp(TINY)
    assert net(torch.zeros(3, 4, 32, 32)).shape == (3, len(TARGETS))
    assert MultiModalGrasp()(torch.zeros(1, 4, 64, 64)).shape == (1, 6)
    with pytest.raises(ValueError, match="32x32"):
        net(torch.zeros(1, 4, 48, 48))
    with pytest.raises(ValueError):
        MultiModalConfig(widths=(8, 16), blocks=(1,))


def test_parameter_counts_slim_and_paper():
    count = lambda module: sum(p.numel() for p in module.parameters())
    assert count(MultiModalGrasp()) == 1_276_710
    paper = MultiModalGrasp(MULTIMODAL_PAPER)  # built, not run
    assert count(paper.rgb) == count(paper.depth) == 23_508_032  # ResNet-50 without its classifier
    assert count(paper) == 49_379_462


def test_loss_falls_over_twenty_adam_steps():
    torch.manual_seed(0)
    crops, targets = [], []
    for seed in range(3):
        rgb, depth, mask, g = scene(seed)
        crop = Crop.around(mask, TINY)
        crops.append(crop_input(rgb, depth, crop, TINY.crop_size))
        targets.append(crop.encode(g))
    crops, targets = torch.stack(crops), torch.stack(targets)  # (3, 4, 32, 32), (3, 6)
    net = MultiModalGrasp(TINY)
    optimizer = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(20):
        terms = net.loss_terms(crops, targets)
        loss = combine(terms)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert set(terms) == {"position", "angle", "size"}
    means = [float(terms[k].sum.detach()) / terms[k].count for k in ("position", "angle", "size")]
    assert loss.item() == pytest.approx(sum(means) / 3, rel=1e-5)
    assert losses[-1] < 0.5 * losses[0], losses


def test_crop_is_a_square_around_the_mask_box():
    mask = np.zeros((100, 120), bool)
    mask[30:50, 50:90] = True  # box centre (69.5, 39.5), 40 x 20
    assert Crop.around(mask, MultiModalConfig()) == Crop(69.5, 39.5, 60.0)  # 1.5 x 40
    mask[:] = False
    mask[10:14, 10:12] = True
    assert Crop.around(mask, MultiModalConfig()).side == 48.0  # min_side_px
    with pytest.raises(ValueError, match="empty"):
        Crop.around(np.zeros((8, 8)), MultiModalConfig())


@pytest.mark.parametrize("crop, size", [(Crop(60.0, 50.0, 40.0), 40), (Crop(61.3, 47.2, 57.0), 32)])
def test_crop_image_samples_where_the_transform_says(crop, size):
    """A bright spot at image point p shows in the crop at the pixel the sampling matrix maps to p."""
    yy, xx = np.mgrid[0:100, 0:120]
    for px, py in [(70.0, 40.0), (45.5, 63.0)]:
        rgb = (255 * np.exp(-((xx - px) ** 2 + (yy - py) ** 2) / 50)).astype(np.uint8)[..., None].repeat(3, 2)
        depth = np.ones((100, 120), np.float32)
        window = crop_input(rgb, depth, crop, size)
        assert window.shape == (4, size, size) and window.dtype == torch.float32
        v, u = np.unravel_index(int(window[0].argmax()), (size, size))
        x, y = crop.sampling_matrix(size) @ np.array([u, v, 1.0])
        assert math.hypot(x - px, y - py) <= crop.side / size  # within a crop pixel


def test_crop_outside_the_image_is_zero():
    rgb, depth = np.full((40, 40, 3), 255, np.uint8), np.ones((40, 40), np.float32)
    window = crop_input(rgb, depth, Crop(0.0, 20.0, 40.0), 20)  # its left half lies left of the image
    assert window[:3, :, :10].abs().max() == 0 and window[:3, :, 10:].min() == 1


def test_targets_round_trip_through_the_crop():
    crop = Crop(61.3, 47.2, 57.0)
    for g in [Grasp(65.0, 47.0, 0.3, 30.0, 14.0), Grasp(50.2, 60.9, -1.4, 22.0, 21.0),
              Grasp(70.0, 40.0, 1.2, 12.0, 26.0), Grasp(55.0, 50.0, 0.6, 18.0, 18.0)]:
        t = crop.encode(g)
        assert t.shape == (6,) and t.dtype == torch.float32
        phi = g.closing_angle
        assert t[2:4].tolist() == pytest.approx([math.cos(2 * phi), math.sin(2 * phi)], abs=1e-6)
        assert t[4] * crop.side == pytest.approx(g.opening_px, abs=1e-4)
        found = crop.decode(t)
        assert_same_grasp(found, g)
        assert rectangle_iou(found, g) > 0.999


def test_decoding_keeps_the_closing_direction_of_odd_predictions():
    crop = Crop(50.0, 50.0, 40.0)
    phi = 0.4
    # jaw predicted shorter than the opening: a square of the opening, still closing along phi
    g = crop.decode(torch.tensor([0.1, -0.2, math.cos(2 * phi), math.sin(2 * phi), 0.5, 0.3]))
    assert (g.x, g.y, g.width, g.height) == pytest.approx((54.0, 42.0, 20.0, 20.0))
    assert g.closing_angle == pytest.approx(phi)
    g = crop.decode(torch.tensor([0.0, 0.0, math.cos(2 * phi), math.sin(2 * phi), -0.1, 0.5]))
    assert g.opening_px == 0 and g.width == pytest.approx(20.0)


def test_detect_returns_the_grasp_in_full_image_pixels(monkeypatch):
    rgb, depth, mask, truth = scene(3, size=96)
    net = MultiModalGrasp(TINY).train()
    crop = Crop.around(mask, TINY)
    seen = []
    monkeypatch.setattr(net, "forward", lambda x: seen.append(x) or crop.encode(truth)[None])
    (found,) = net.detect(rgb, depth, mask)
    assert torch.equal(seen[0][0], crop_input(rgb, depth, crop, TINY.crop_size))
    assert_same_grasp(found, truth)
    assert net.training and found.score == 1.0 and found.label == ""


def test_save_and_load_round_trip(tmp_path):
    net = MultiModalGrasp(TINY).eval()
    net.save(tmp_path / "multimodal.pt")
    loaded = MultiModalGrasp.load(tmp_path / "multimodal.pt")
    assert loaded.config == TINY
    x = torch.rand(2, 4, 32, 32)
    assert torch.equal(net(x), loaded(x))


@pytest.fixture(scope="module")
def gnet_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("gnet_data")
    generate_dataset(root, 2, seed=0, progress=False)
    return root


def test_dataset_has_one_item_per_visible_object(gnet_data):
    data = MultiModalDataset(gnet_data, split="all")
    examples = [Example(gnet_data, i) for i in (0, 1)]
    objects = [(k, o) for k, ex in enumerate(examples) for o in visible_objects(ex)]
    assert len(data) == len(objects) > 2
    for i in (0, len(data) - 1):
        crops, target = data[i]
        k, obj = objects[i]
        ex = examples[k]
        crop = Crop.around(ex.instances == obj["instance"], data.config)
        assert crops.shape == (4, 64, 64) and target.shape == (6,)
        assert torch.equal(crops, crop_input(ex.rgb, ex.depth, crop, 64))
        assert_same_grasp(crop.decode(target), Grasp.from_dict(obj["grasp"]))
    batch, targets = next(iter(torch.utils.data.DataLoader(data, batch_size=3)))
    assert batch.shape == (3, 4, 64, 64) and targets.shape == (3, 6)
