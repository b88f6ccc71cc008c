"""Multi-Object Grasp (v2c_drake.detectors.multiobject): output shapes, RoI align, decoding what
a perfect network would output through both stages, the loss falling on tiny synthetic RG-D
images, GNet data-set images through a DataLoader, detect, save/load, and the paper-size
network."""

import math

import cv2
import numpy as np
import pytest
import torch

from v2c_drake.data.gnet_dataset import Example
from v2c_drake.detectors import anchors as A
from v2c_drake.detectors.loss_terms import combine
from v2c_drake.detectors.multiobject import (MULTIOBJECT_PAPER, MultiObjectConfig, MultiObjectGrasp, anchors_for,
                                             decode, proposals, rgd_input, roi_align, roi_targets, targets,
                                             training_pair)
from v2c_drake.gnet.grasp import Grasp, angle_difference, rectangle_corners
from v2c_drake.kit.optim import OptimizerConfig, make_optimizer

torch.set_num_threads(1)

TINY = MultiObjectConfig(stem=8, widths=(8, 8, 16), head_width=8, rpn_width=16, anchor_sizes=(12.0, 24.0),
                         resolution=None, pool_size=4, rpn_pre_nms=200, proposals_train=32, proposals_test=16,
                         rois_per_image=32)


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


def test_output_shapes():
    model = MultiObjectGrasp(TINY).eval()
    out = model(torch.rand(2, 3, 64, 96))
    a = 4 * 6 * TINY.anchors_per_cell
    assert anchors_for(TINY, (64, 96)).shape == (a, 4)
    assert out["objectness"].shape == (2, a) and out["rpn_deltas"].shape == (2, a, 4)
    r = len(out["rois"])
    assert 0 < r <= 2 * TINY.proposals_test
    assert out["batch_index"].shape == (r,) and set(out["batch_index"].tolist()) == {0, 1}
    assert out["class_logits"].shape == (r, 20) and out["deltas"].shape == (r, 4)


def test_roi_align_samples_the_feature_map_bilinearly():
    h, w, stride = 6, 8, 16
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    features = torch.stack([xs, ys, torch.ones(h, w)])[None].repeat(2, 1, 1, 1)  # (2, 3, h, w) cell coordinates
    features[1] *= 2
    rois = torch.tensor([[40.0, 30.0, 32.0, 16.0], [64.0, 48.0, 48.0, 48.0]])  # inside the map
    pooled = roi_align(features, rois, torch.tensor([0, 1]), stride, size=4)
    assert pooled.shape == (2, 3, 4, 4)
    # bin p of a box from x0 to x1 averages the samples around x0 + (p + 1/2) (x1 - x0) / 4
    x0, y0, x1, y1 = (A.box_corners(rois) / stride).unbind(-1)
    centres = (torch.arange(4) + 0.5) / 4
    assert torch.allclose(pooled[0, 0, 0], x0[0] + centres * (x1 - x0)[0], atol=1e-5)
    assert torch.allclose(pooled[0, 1, :, 0], y0[0] + centres * (y1 - y0)[0], atol=1e-5)
    assert torch.allclose(pooled[1, 0, 2], 2 * (x0[1] + centres * (x1 - x0)[1]), atol=1e-5)
    assert torch.allclose(pooled[:, 2], torch.tensor([1.0, 2.0])[:, None, None].expand(2, 4, 4))


def test_perfect_outputs_decode_to_the_ground_truth():
    truth = [Grasp(30.0, 26.0, 0.6, 30.0, 12.0), Grasp(80.0, 40.0, -1.2, 18.0, 10.0)]
    rects = A.grasps_to_rects(truth)
    size = (64, 96)
    t = targets(rects, size, TINY)
    # stage 1: graspable where the anchor is positive, the offsets exact
    objectness = torch.where(t["rpn_labels"] == 1, 10.0, -10.0)
    boxes, scores = proposals(anchors_for(TINY, size), objectness, t["rpn_deltas"], size, TINY.proposals_test, TINY)
    assert len(boxes) >= 2 and (scores[:2] > 0.99).all()
    # stage 2: every proposal's class and offsets as its targets say
    classes, deltas = roi_targets(boxes, rects, TINY)
    assert (classes > 0).sum() >= 2
    logits = torch.nn.functional.one_hot(classes, TINY.angle_bins + 1).float() * 10
    found, found_scores = decode(boxes, logits, deltas, TINY)
    assert len(found) == 2 and (found_scores[:-1] >= found_scores[1:]).all()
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
        rgb, depth = scene((64, 64), gs, i)
        images.append(rgd_input(rgb, depth, (64, 64)))
        per_image.append(targets(A.grasps_to_rects(gs), (64, 64), TINY))
    images = torch.stack(images)
    assert images.shape == (3, 3, 64, 64) and float(images[:, 2].max()) > 0.3  # the height map in place of B
    batch = {k: torch.stack([t[k] for t in per_image]) for k in per_image[0]}
    model = MultiObjectGrasp(TINY)
    optimizer = make_optimizer(model.parameters(), OptimizerConfig(lr=3e-3))
    losses = []
    for _ in range(20):
        terms = model.loss_terms(images, batch, torch.Generator().manual_seed(0))
        loss = combine(terms)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert set(terms) == {"rpn_grasp", "rpn_box", "angle", "box"}
    assert losses[-1] < 0.6 * losses[0], losses


def test_dataset_images_batch_through_a_dataloader():
    config = MultiObjectConfig(stem=8, widths=(8, 8, 16), head_width=8, rpn_width=16, proposals_train=32,
                               rois_per_image=16, max_grasps=4)  # the default 180x240 input
    truth = [Grasp(200.0, 150.0, 0.4, 60.0, 30.0), Grasp(350.0, 260.0, -0.2, 40.0, 36.0)]
    rgb, depth = scene((360, 480), truth, 0)
    pairs = [training_pair(fake_example(rgb, depth, truth), config) for _ in range(2)]
    image, t = pairs[0]
    assert image.shape == (3, 180, 240)
    assert t["valid"].tolist() == [True, True, False, False]
    # at half size: the first rectangle's centre (200, 150) is at (99.75, 74.75), 30 x 15
    assert torch.allclose(t["rects"][0], torch.tensor([99.75, 74.75, 30.0, 15.0, 0.4]))
    assert (t["rpn_labels"] == 1).any()
    images, batch = next(iter(torch.utils.data.DataLoader(pairs, batch_size=2)))
    assert images.shape == (2, 3, 180, 240) and batch["rects"].shape == (2, 4, 5)
    loss = combine(MultiObjectGrasp(config).loss_terms(images, batch))
    assert torch.isfinite(loss)
    with pytest.raises(ValueError, match="max_grasps"):
        training_pair(fake_example(rgb, depth, truth * 3), config)


def test_detect_returns_full_size_grasps_best_first(tmp_path):
    config = MultiObjectConfig(stem=8, widths=(8, 8, 16), head_width=8, rpn_width=16, proposals_test=16,
                               max_detections=10)
    model = MultiObjectGrasp(config).train()
    with torch.no_grad():  # graspable, whatever the proposal, so that there are grasps to check
        model.classes.bias[0] = -5.0
    rgb, depth = scene((360, 480), [Grasp(240.0, 180.0, 0.3, 60.0, 30.0)], 0)
    grasps = model.detect(rgb, depth)
    assert model.training
    assert 1 <= len(grasps) <= 10 and all(isinstance(g, Grasp) for g in grasps)
    assert [g.score for g in grasps] == sorted((g.score for g in grasps), reverse=True)
    assert all(-50 < g.x < 530 and -50 < g.y < 410 for g in grasps)
    with pytest.raises(ValueError, match="depth"):
        model.detect(rgb, None)
    model.save(tmp_path / "multiobject.pt")
    loaded = MultiObjectGrasp.load(tmp_path / "multiobject.pt")
    assert loaded.config == config and not loaded.training
    assert [g.to_dict() for g in loaded.detect(rgb, depth)] == [g.to_dict() for g in model.detect(rgb, depth)]


def test_paper_config_builds():
    model = MultiObjectGrasp(MULTIOBJECT_PAPER)
    count = sum(p.numel() for p in model.parameters())
    # ResNet-50's convolutions (23.5 M) and the 512-wide proposal layer over 1024 channels (4.7 M)
    assert 27.5e6 < count < 29e6
    assert sum(p.numel() for p in MultiObjectGrasp().parameters()) < 1e6
