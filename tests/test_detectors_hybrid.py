"""Hybrid Grasp (v2c_drake.detectors.hybrid): output shapes, decoding what a perfect network
would output, the loss falling on tiny synthetic images, GNet data-set images through a
DataLoader, detect, save/load, and the paper-size network."""

import math

import cv2
import numpy as np
import pytest
import torch

from v2c_drake.data.gnet_dataset import Example
from v2c_drake.detectors import anchors as A
from v2c_drake.detectors.hybrid import (HYBRID_PAPER, HybridConfig, HybridGrasp, anchors_for, decode,
                                        targets, training_pair)
from v2c_drake.detectors.loss_terms import combine
from v2c_drake.gnet.grasp import Grasp, angle_difference, rectangle_corners
from v2c_drake.kit.optim import OptimizerConfig, make_optimizer

torch.set_num_threads(1)

TINY = HybridConfig(widths=(8, 16, 16, 16, 16), head_width=16, anchor_sizes=(12.0, 24.0), resolution=None)


def scene(size: tuple[int, int], grasps: list[Grasp], seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A grey table with each grasp's rectangle drawn in a bright colour (rgb HxWx3 uint8) and
    5 cm above it in a depth image from 0.8 m (HxW float32 metres)."""
    rng = np.random.default_rng(seed)
    rgb = np.full((*size, 3), 90, np.uint8)
    depth = np.full(size, 0.8, np.float32)
    for g in grasps:
        corners = np.round(rectangle_corners(g)).astype(np.int32)
        cv2.fillPoly(rgb, [corners], tuple(int(c) for c in rng.integers(150, 256, 3)))
        cv2.fillPoly(depth, [corners], 0.75)
    return rgb, depth


def fake_example(rgb: np.ndarray, depth: np.ndarray, grasps: list[Grasp]) -> Example:
    """An ``Example`` as read from a data set, its objects those grasps."""
    example = Example.__new__(Example)
    example.rgb, example.depth = rgb, depth
    example.record = {"objects": [{"instance": i + 1, "pixels": 10_000, "grasp": g.to_dict()}
                                  for i, g in enumerate(grasps)]}
    return example


def test_output_shapes_follow_the_anchor_grid():
    model = HybridGrasp(TINY)
    out = model(torch.rand(2, 3, 64, 96))
    a = 4 * 6 * TINY.anchors_per_cell
    assert anchors_for(TINY, (64, 96)).shape == (a, 4)
    assert out["grasp"].shape == (2, a)
    assert out["angle"].shape == (2, a, TINY.angle_bins)
    assert out["deltas"].shape == (2, a, 4)


def perfect_outputs(t: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """What a network that learnt ``targets`` exactly would output."""
    positive = t["labels"] == 1
    grasp = torch.where(positive, 10.0, -10.0)
    angle = torch.nn.functional.one_hot(t["angles"], TINY.angle_bins).float() * 10
    return grasp, angle, t["deltas"]


def test_perfect_outputs_decode_to_the_ground_truth():
    truth = [Grasp(30.0, 26.0, 0.6, 30.0, 12.0), Grasp(80.0, 40.0, -1.2, 18.0, 10.0)]
    rects = A.grasps_to_rects(truth)
    t = targets(rects, (64, 96), TINY)
    found, scores = decode(anchors_for(TINY, (64, 96)), *perfect_outputs(t), TINY)
    assert len(found) == 2 and (scores[:-1] >= scores[1:]).all()
    for g in truth:
        d = (found[:, :2] - torch.tensor([g.x, g.y])).norm(dim=1)
        r = found[d.argmin()]
        assert float(d.min()) < 1.0
        assert r[2:4].tolist() == pytest.approx([g.width, g.height], abs=1.0)
        assert angle_difference(float(r[4]), g.theta) <= math.pi / TINY.angle_bins


def test_loss_falls_on_tiny_synthetic_images():
    torch.manual_seed(0)
    grasps = [[Grasp(24.0, 30.0, 0.3, 28.0, 12.0)], [Grasp(40.0, 20.0, -0.8, 24.0, 10.0), Grasp(16, 48, 1.5, 20, 12)],
              [Grasp(32.0, 32.0, 0.0, 30.0, 14.0)]]
    images, per_image = [], []
    for i, gs in enumerate(grasps):
        rgb, _ = scene((64, 64), gs, i)
        images.append(torch.from_numpy(rgb).permute(2, 0, 1).float() / 255)
        per_image.append(targets(A.grasps_to_rects(gs), (64, 64), TINY))
    images = torch.stack(images)
    batch = {k: torch.stack([t[k] for t in per_image]) for k in per_image[0]}
    model = HybridGrasp(TINY)
    optimizer = make_optimizer(model.parameters(), OptimizerConfig(lr=3e-3))
    losses = []
    for _ in range(20):
        terms = model.loss_terms(images, batch, torch.Generator().manual_seed(0))
        loss = combine(terms)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert set(terms) == {"grasp", "angle", "box"}
    assert losses[-1] < 0.6 * losses[0], losses


def test_dataset_images_batch_through_a_dataloader():
    config = HybridConfig(widths=(8, 16, 16, 16, 16), head_width=16)  # the default 180x240 input
    truth = [Grasp(200.0, 150.0, 0.4, 60.0, 30.0), Grasp(350.0, 260.0, -0.2, 40.0, 36.0)]
    rgb, depth = scene((360, 480), truth, 0)
    pairs = [training_pair(fake_example(rgb, depth, truth), config) for _ in range(2)]
    image, t = pairs[0]
    assert image.shape == (3, 180, 240)
    assert (t["labels"] == 1).any()
    positive = t["labels"] == 1
    boxes = A.decode(anchors_for(config, (180, 240))[positive], t["deltas"][positive])
    # at half size: the first rectangle's centre (200, 150) is at (99.75, 74.75), 30 x 15
    assert torch.isclose(boxes, torch.tensor([99.75, 74.75, 30.0, 15.0]), atol=1e-3).all(dim=1).any()
    images, batch = next(iter(torch.utils.data.DataLoader(pairs, batch_size=2)))
    assert images.shape == (2, 3, 180, 240) and batch["labels"].shape == (2, t["labels"].shape[0])
    loss = combine(HybridGrasp(config).loss_terms(images, batch))
    assert torch.isfinite(loss)


def test_detect_returns_full_size_grasps_best_first(tmp_path):
    config = HybridConfig(widths=(8, 16, 16, 16, 16), head_width=16, score_threshold=0.0, max_detections=10)
    model = HybridGrasp(config).train()
    rgb, _ = scene((360, 480), [Grasp(240.0, 180.0, 0.3, 60.0, 30.0)], 0)
    grasps = model.detect(rgb)
    assert model.training
    assert 1 <= len(grasps) <= 10 and all(isinstance(g, Grasp) for g in grasps)
    assert [g.score for g in grasps] == sorted((g.score for g in grasps), reverse=True)
    assert all(-50 < g.x < 530 and -50 < g.y < 410 for g in grasps)
    model.save(tmp_path / "hybrid.pt")
    loaded = HybridGrasp.load(tmp_path / "hybrid.pt")
    assert loaded.config == config and not loaded.training
    assert [g.to_dict() for g in loaded.detect(rgb)] == [g.to_dict() for g in model.detect(rgb)]


def test_paper_config_builds():
    model = HybridGrasp(HYBRID_PAPER)
    count = sum(p.numel() for p in model.parameters())
    assert 4.0e6 < count < 4.8e6  # ZF-net's five convolutions and the 256-wide window
    assert sum(p.numel() for p in HybridGrasp().parameters()) < 0.5e6
