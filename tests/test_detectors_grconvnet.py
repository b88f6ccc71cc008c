"""GR-ConvNet (v2c_drake.detectors.grconvnet): shapes, training, targets and their decoding."""

import math

import cv2
import numpy as np
import pytest
import torch

from v2c_drake.data.gnet_dataset import Example
from v2c_drake.detectors.loss_terms import combine
from v2c_drake.detectors.grconvnet import (GRCONVNET_PAPER, HEIGHT_FRACTION, MAPS, GRConvNet,
                                           GRConvNetConfig, GRConvNetDataset, decode_grasps,
                                           grasp_maps, network_input)
from v2c_drake.gnet.grasp import Grasp, angle_difference, rectangle_corners, rectangle_iou, visible_objects
from v2c_drake.apps.gnet_data import generate_dataset

torch.set_num_threads(1)

TINY = GRConvNetConfig(channels=8, residual_blocks=2, resolution=(64, 64))
# width = 2 x height: the shape the decoder gives every rectangle (HEIGHT_FRACTION), so a
# decoded rectangle can equal its ground truth exactly
RECTANGLES = [Grasp(22.3, 40.6, 0.45, 28.0, 14.0), Grasp(44.8, 18.2, -1.1, 24.0, 12.0)]


def scene(seed: int, size: int = 64):
    """A grey table 1 m below the camera with RECTANGLES drawn on it as coloured blocks 5 cm tall,
    moved a little by ``seed``: rgb (size, size, 3) uint8, depth (size, size) metres, the grasps."""
    rng = np.random.default_rng(seed)
    rgb = np.clip(rng.normal(110, 6, (size, size, 3)), 0, 255).astype(np.uint8)
    depth = np.full((size, size), 1.0, np.float32)
    grasps = []
    for k, g in enumerate(RECTANGLES):
        dx, dy = rng.uniform(-3, 3, 2)
        g = Grasp(g.x + dx, g.y + dy, g.theta + rng.uniform(-0.2, 0.2), g.width, g.height)
        corners = np.round(rectangle_corners(g)).astype(np.int32)
        cv2.fillPoly(rgb, [corners], (200, 40, 40) if k == 0 else (40, 60, 200))
        cv2.fillPoly(depth, [corners], 0.95)
        grasps.append(g)
    return rgb, depth, grasps


def assert_same_grasp(found: Grasp, truth: Grasp, tolerance_px: float):
    assert math.hypot(found.x - truth.x, found.y - truth.y) <= tolerance_px
    assert math.degrees(angle_difference(found.closing_angle, truth.closing_angle)) <= 3
    assert found.opening_px == pytest.approx(truth.opening_px, abs=1.0)
    assert found.height == pytest.approx(HEIGHT_FRACTION * found.width)


def test_output_has_the_input_size_and_four_maps():
    net = GRConvNet(GRConvNetConfig(channels=4, residual_blocks=1, resolution=(45, 61)))
    assert net(torch.zeros(2, 4, 45, 61)).shape == (2, len(MAPS), 45, 61)  # odd sizes too
    assert net(torch.zeros(1, 4, 64, 64)).shape == (1, 4, 64, 64)
    with pytest.raises(ValueError, match="smaller than 4"):
        net(torch.zeros(1, 4, 3, 64))
    with pytest.raises(ValueError):
        GRConvNetConfig(resolution=(2, 64))


def test_parameter_counts_slim_and_paper():
    count = lambda config: sum(p.numel() for p in GRConvNet(config).parameters())
    assert count(GRConvNetConfig()) == 478_164
    assert 1.85e6 < count(GRCONVNET_PAPER) < 1.95e6  # the paper: 1.9 million


def test_loss_falls_over_twenty_adam_steps():
    torch.manual_seed(0)
    scenes = [scene(seed) for seed in range(3)]
    images = torch.stack([network_input(rgb, depth, TINY) for rgb, depth, _ in scenes])  # (3, 4, 64, 64)
    targets = torch.stack([grasp_maps(grasps, rgb.shape[:2], TINY) for rgb, _, grasps in scenes])
    net = GRConvNet(TINY)
    optimizer = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(20):
        terms = net.loss_terms(images, targets)
        loss = combine(terms)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
        assert set(terms) == set(MAPS)
    assert losses[-1] < 0.5 * losses[0], losses


def test_targets_fill_the_centre_third_of_each_rectangle():
    config = GRConvNetConfig(resolution=(64, 64), max_opening_px=40.0)
    g = Grasp(30.0, 32.0, 0.0, 30.0, 12.0)  # long side along x: the fingers close along y
    maps = grasp_maps([g], (64, 64), config).numpy()
    quality, cos2, sin2, width = maps
    assert maps.shape == (4, 64, 64) and maps.dtype == np.float32
    assert quality[32, 30] == 1 and width[32, 30] == pytest.approx(12 / 40)
    phi = g.closing_angle  # pi/2
    assert (cos2[32, 30], sin2[32, 30]) == pytest.approx((math.cos(2 * phi), math.sin(2 * phi)), abs=1e-6)
    assert quality[32, 30 + 15] == 1 and quality[32, 30 + 16] == 0  # along the jaws: all of it (+-15 px)
    assert quality[32 + 2, 30] == 1 and quality[32 + 3, 30] == 0  # across: the centre third (+-2 px)
    assert quality.sum() == 31 * 5 and (maps[:, quality == 0] == 0).all()
    assert grasp_maps([g], (64, 64), GRConvNetConfig(resolution=(64, 64), max_opening_px=10.0))[3].max() == 1


def test_a_small_rectangle_on_a_large_one_keeps_its_pixels():
    plate, fruit = Grasp(32.0, 32.0, 0.0, 50.0, 48.0), Grasp(32.0, 32.0, 0.7, 14.0, 12.0)
    for order in ([plate, fruit], [fruit, plate]):
        maps = grasp_maps(order, (64, 64), TINY)
        assert maps[3, 32, 32] == pytest.approx(fruit.opening_px / TINY.max_opening_px)


@pytest.mark.parametrize("image_size, resolution, tolerance_px", [
    ((64, 64), (64, 64), 1.0),  # full resolution: within a pixel
    ((128, 128), (64, 64), 2.0),  # half resolution: within a network pixel
])
def test_known_maps_decode_to_the_rectangles_that_made_them(image_size, resolution, tolerance_px):
    config = GRConvNetConfig(resolution=resolution)
    s = image_size[0] / 64
    truth = [Grasp(g.x * s, g.y * s, g.theta, g.width * s, g.height * s) for g in RECTANGLES]
    found = decode_grasps(grasp_maps(truth, image_size, config), image_size, config)
    assert len(found) == 2
    assert found[0].score >= found[1].score
    for t in truth:
        match = min(found, key=lambda f: math.hypot(f.x - t.x, f.y - t.y))
        assert_same_grasp(match, t, tolerance_px)
        assert rectangle_iou(match, t) > 0.85


def test_decoding_suppresses_non_maxima_and_thresholds():
    config = GRConvNetConfig(resolution=(64, 64))
    maps = torch.zeros(4, 64, 64)
    maps[1], maps[3] = 1.0, 0.1
    for (x, y), q in {(20, 20): 0.9, (23, 20): 0.65, (50, 45): 0.5, (10, 50): 0.1}.items():
        maps[0, y, x] = q
    found = decode_grasps(maps, (64, 64), config, sigma=0)
    # (23, 20) is within 5 pixels of a better grasp, (10, 50) under the threshold
    assert [(g.x, g.y, g.score) for g in found] == [(20, 20, pytest.approx(0.9)), (50, 45, 0.5)]
    assert [g.x for g in decode_grasps(maps, (64, 64), config, sigma=0, min_distance=2)] == [20, 23, 50]
    assert len(decode_grasps(maps, (64, 64), config, sigma=0, threshold=0.6)) == 1
    assert len(decode_grasps(maps, (64, 64), config, sigma=0, max_grasps=1)) == 1
    assert decode_grasps(torch.zeros(4, 64, 64), (64, 64), config) == []


def test_an_anisotropic_resize_is_refused():
    with pytest.raises(ValueError, match="aspect"):
        grasp_maps(RECTANGLES, (64, 80), TINY)


def test_detect_returns_grasps_in_full_image_pixels(monkeypatch):
    config = GRConvNetConfig(channels=4, residual_blocks=1, resolution=(48, 64))
    rgb, depth, _ = scene(0, size=96)
    rgb = np.pad(rgb, ((0, 0), (16, 16), (0, 0)))  # 96 x 128
    depth = np.pad(depth, ((0, 0), (16, 16)), constant_values=1.0)
    truth = Grasp(70.0, 40.0, 0.3, 36.0, 18.0)  # in the 96 x 128 image
    net = GRConvNet(config).train()
    seen = []
    monkeypatch.setattr(net, "forward", lambda x: seen.append(x.shape) or grasp_maps([truth], (96, 128), config)[None])
    (found,) = net.detect(rgb, depth)
    assert seen == [(1, 4, 48, 64)]
    assert_same_grasp(found, truth, 2.0)
    assert net.training  # restored
    assert isinstance(found.x, float) and found.label == ""


def test_save_and_load_round_trip(tmp_path):
    net = GRConvNet(TINY).eval()
    net.save(tmp_path / "grconvnet.pt")
    loaded = GRConvNet.load(tmp_path / "grconvnet.pt")
    assert loaded.config == TINY
    x = torch.rand(1, 4, 64, 64)
    assert torch.equal(net(x), loaded(x))


@pytest.fixture(scope="module")
def gnet_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("gnet_data")
    generate_dataset(root, 2, seed=0, progress=False)
    return root


def test_dataset_items_are_inputs_and_targets_of_the_visible_objects(gnet_data):
    data = GRConvNetDataset(gnet_data, split="all")
    assert len(data) == 2
    image, targets = data[0]
    ex = Example(data.root, data.indices[0])
    assert image.shape == targets.shape == (4, 180, 240)
    assert torch.equal(image, network_input(ex.rgb, ex.depth, data.config))
    quality = targets[0]
    assert set(quality.unique().tolist()) == {0.0, 1.0}
    assert 0 < targets[3][quality == 1].min() and targets[3].max() <= 1
    # every grasp decoded from the targets lies on an object (a fruit on a plate may merge with it)
    truth = [Grasp.from_dict(o["grasp"]) for o in visible_objects(ex)]
    found = decode_grasps(targets, (360, 480), data.config)
    assert found and len(found) <= len(truth)
    for f in found:
        assert any(rectangle_iou(f, t) > 0 for t in truth)
    images, batch_targets = next(iter(torch.utils.data.DataLoader(data, batch_size=2)))
    assert images.shape == batch_targets.shape == (2, 4, 180, 240)
