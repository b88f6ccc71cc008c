"""SegNet, the classifier, the colour mask and GNet (v2c_drake.gnet)."""

import math

import numpy as np
import pytest
import torch

from v2c_drake.errors import InputError
from v2c_drake.gnet.classifier import Classifier, ClassifierConfig
from v2c_drake.gnet.colour_mask import classifier_input, colour_mask, crop_box, mask_box
from v2c_drake.gnet.grasp import Grasp, merge_touching_pieces
from v2c_drake.gnet.height_map import fill_holes, table_height_map
from v2c_drake.gnet.model import Detection, GNet, GNetConfig, preprocess, segmentation_target
from v2c_drake.gnet.segnet import SEGNET_PAPER, SegNet, SegNetConfig
from v2c_drake.gnet.train import JointLoss
from v2c_drake.gnet.upsample import full_size_segmentation
from v2c_drake.labels import CATEGORIES, CATEGORY_NAMES

torch.set_num_threads(1)

# a network small enough to train in seconds at 48x64
TINY = GNetConfig(
    input="rgbd",
    segnet=SegNetConfig(in_channels=4, widths=(8, 16, 32), convs_per_stage=(1, 1, 1)),
    classifier=ClassifierConfig(input_size=32, widths=(8, 16, 16, 32, 32), hidden=(32, 32), dropout=0.0),
    resolution=(48, 64),
)


def scene(seed, h=48, w=64):
    """A grey table with two coloured blocks: rgb (h, w, 3) uint8, depth (h, w) m, labels (h, w)."""
    rng = np.random.default_rng(seed)
    rgb = np.clip(rng.normal(110, 6, (h, w, 3)), 0, 255).astype(np.uint8)
    depth = np.full((h, w), 1.0, np.float32)
    labels = np.zeros((h, w), np.uint8)
    for k, (r0, c0) in enumerate([(6, 6), (26, 36)]):
        cat = CATEGORIES[(seed + 3 * k) % 7]  # blocks
        r0, c0 = r0 + rng.integers(0, 6), c0 + rng.integers(0, 6)
        sl = np.s_[r0 : r0 + 14, c0 : c0 + 18]
        rgb[sl] = np.array(cat.colour) * 255
        depth[sl] = 0.95
        labels[sl] = cat.class_index
    return rgb, depth, labels


def joint_loss(model, batch):
    """The training loss of one process on ``batch`` (``gnet.train.JointLoss``): L, and its
    parts as floats."""
    seg, cls = JointLoss(model)(batch["images"], batch["seg_target"], batch["crops"], batch["crop_labels"],
                                pixels=batch["seg_target"].numel(), crop_count=len(batch["crops"]))
    total = seg + cls
    return total, {"total": total.item(), "seg": seg.item(), "cls": cls.item()}


def batch_of(scenes, config):
    images, targets, crops, crop_labels = [], [], [], []
    for rgb, depth, labels in scenes:
        images.append(preprocess(rgb, depth, input=config.input, resolution=config.resolution))
        targets.append(segmentation_target(labels, config.segnet.num_classes, config.resolution))
        for c in np.unique(labels[labels > 0]):
            crops.append(classifier_input(rgb, labels == c, config.classifier.input_size))
            crop_labels.append(int(c) - 1)
    return {
        "images": torch.stack(images),
        "seg_target": torch.stack(targets),
        "crops": torch.stack(crops),
        "crop_labels": torch.tensor(crop_labels),
    }


@pytest.fixture(scope="module")
def trained():
    """TINY trained for 40 Adam steps on four scenes, and the losses along the way."""
    torch.manual_seed(0)
    model = GNet(TINY)
    batch = batch_of([scene(s) for s in range(4)], TINY)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(40):
        total, parts = joint_loss(model, batch)
        opt.zero_grad()
        total.backward()
        opt.step()
        losses.append(parts)
    return model, losses


@pytest.mark.parametrize("channels", [4, 3])
@pytest.mark.parametrize("num_classes", [2, 18])
def test_segnet_shapes(channels, num_classes):
    net = SegNet(SegNetConfig(in_channels=channels, num_classes=num_classes))
    assert net(torch.rand(2, channels, 48, 64)).shape == (2, num_classes, 48, 64)
    # sizes not divisible by 2**stages come back at their own size
    assert net(torch.rand(1, channels, 45, 61)).shape == (1, num_classes, 45, 61)
    with pytest.raises(ValueError):
        net(torch.rand(1, channels, 8, 64))


def test_segnet_slim_default():
    net = SegNet(SegNetConfig()).eval()
    assert 300_000 < sum(p.numel() for p in net.parameters()) < 600_000
    with torch.no_grad():
        assert net(torch.rand(1, 4, 180, 240)).shape == (1, 2, 180, 240)


def test_segnet_paper_config():
    net = SegNet(SEGNET_PAPER).eval()
    assert sum(p.numel() for p in net.parameters()) == pytest.approx(24.9e6, rel=0.005)
    assert len([m for m in net.modules() if isinstance(m, torch.nn.Conv2d)]) == 2 * 13 + 1
    with torch.no_grad():
        assert net(torch.rand(1, 4, 64, 64)).shape == (1, 2, 64, 64)


def test_classifier_shape():
    net = Classifier(ClassifierConfig())
    assert len([m for m in net.modules() if isinstance(m, torch.nn.Conv2d)]) == 5
    assert len([m for m in net.modules() if isinstance(m, torch.nn.Linear)]) == 3
    out = net(torch.rand(5, 3, 64, 64))
    assert out.shape == (5, 17)
    p = net.eval().predict(torch.rand(2, 3, 64, 64))
    assert torch.allclose(p.sum(-1), torch.ones(2))
    with pytest.raises(ValueError):
        ClassifierConfig(input_size=50)


def test_colour_mask_and_crop():
    rgb, _, labels = scene(0, 48, 64)
    m = labels == labels[labels > 0][0]
    cm = colour_mask(rgb, m)
    assert cm.dtype == np.uint8 and (cm[~m] == 0).all() and (cm[m] == rgb[m]).all()
    x, y, w, h = mask_box(m)
    assert (w, h) == (18, 14)
    assert crop_box(rgb, (x, y, w, h), pad=0).shape == (14, 18, 3)
    assert crop_box(rgb, (x, y, w, h), pad=2).shape == (18, 22, 3)
    assert crop_box(rgb, Grasp(x, y, 0.0, w, h), pad=0).shape == (14, 18, 3)
    t = classifier_input(rgb, m, size=32)
    assert t.shape == (3, 32, 32) and t.dtype == torch.float32 and 0 <= t.min() and t.max() <= 1
    # aspect kept: a 22 x 18 crop fills the width and is padded at top and bottom
    assert (t[:, 0] == 0).all() and (t[:, :, 16] > 0).any()


def test_preprocess():
    rgb = np.full((360, 480, 3), 255, np.uint8)
    depth = np.full((360, 480), 0.75, np.float32)  # the table
    depth[:10] = np.nan
    depth[10:20] = 0
    depth[20:30] = 9.0  # below the table
    depth[200:240, 200:240] = 0.75 - 0.075  # a box 7.5 cm tall
    depth[300:340, 100:140] = 0.75 - 0.5  # something far taller than the scale
    x = preprocess(rgb, depth)
    assert x.shape == (4, 180, 240) and x.dtype == torch.float32
    assert torch.all(x[:3] == 1)
    assert torch.all(x[3, :5] == 0) and torch.all(x[3, 5:10] == 0)  # holes
    assert torch.all(x[3, 10:15] == 0)  # below the table: height clipped to 0
    assert x[3, 110, 110] == pytest.approx(0.5, abs=1e-3)  # 7.5 cm / 15 cm
    assert x[3, 160, 60] == 1 and x[3, 60, 60] == pytest.approx(0, abs=1e-3)
    assert preprocess(rgb, None, input="rgb", resolution=None).shape == (3, 360, 480)
    with pytest.raises(ValueError):
        preprocess(rgb, None, input="rgbd")


def test_table_height_map_follows_a_tilted_table():
    # a camera 0.8 m above a table it sees tilted: inverse depth affine in the pixels
    rows, cols = np.mgrid[0:120, 0:160]
    table = 1.0 / (1 / 0.8 + 0.0004 * (cols - 80) + 0.0002 * (rows - 60))
    depth = table.astype(np.float32)
    depth[40:60, 40:60] -= 0.05  # a 5 cm block
    depth[0:5, 0:5] = 0  # a hole
    height = table_height_map(depth)
    assert height[50, 50] == pytest.approx(0.05, abs=1e-3)
    assert np.abs(height[100:, 100:]).max() < 1e-3 and (height[0:5, 0:5] == 0).all()


def test_depth_holes_are_filled_from_the_surface_around_them_before_the_height_map():
    # a camera 0.8 m above the table, a 5 cm block at rows and columns 40-59, and the holes a
    # depth camera leaves: one inside the block, one across its left edge, one too wide to fill
    depth = np.full((120, 160), 0.8, np.float32)
    depth[40:60, 40:60] = 0.75
    holed = depth.copy()
    holed[47:53, 47:53] = 0  # inside the block
    holed[40:60, 39:42] = 0  # across the block's left edge
    holed[80:120, 100:160] = 0  # 40 px wide on the table
    filled = fill_holes(holed, reach_px=12)
    assert (holed[47:53, 47:53] == 0).all()  # the input is left as it is
    assert filled[47:53, 47:53] == pytest.approx(0.75)  # the block's surface, not the table
    # the edge's hole is split between the two sides (the silhouette neither grows nor shrinks
    # by more than a pixel): the table's column beside the table, the block's beside the block
    assert filled[41:59, 39] == pytest.approx(0.8) and filled[41:59, 41] == pytest.approx(0.75)
    assert filled[80:92, 100:160] == pytest.approx(0.8) and filled[100, 130] == 0
    # GNet's depth channel: the block whole, as without the holes
    rgb = np.zeros((120, 160, 3), np.uint8)
    channel = preprocess(rgb, holed, input="rgbd", resolution=None)[3].numpy()
    whole = preprocess(rgb, depth, input="rgbd", resolution=None)[3].numpy()
    assert channel[41:59, 41:60] == pytest.approx(0.05 / 0.15, abs=1e-3)
    assert channel[:70, 42:] == pytest.approx(whole[:70, 42:], abs=1e-6)


def test_config():
    assert GNetConfig(input="rgb").segnet.in_channels == 3
    assert GNetConfig().segnet == SegNetConfig(in_channels=4)
    with pytest.raises(ValueError):
        GNetConfig(input="rgb", segnet=SegNetConfig(in_channels=4))
    with pytest.raises(ValueError):
        GNetConfig(segnet=SegNetConfig(num_classes=5))


def test_training_lowers_the_loss(trained):
    _, losses = trained
    first, last = losses[0], losses[-5:]
    assert np.mean([p["total"] for p in last]) < 0.5 * first["total"]
    assert np.mean([p["seg"] for p in last]) < first["seg"]
    assert np.mean([p["cls"] for p in last]) < first["cls"]


def test_detect_after_training(trained):
    model, _ = trained
    rgb, depth, labels = scene(1)
    det = model.detect(rgb, depth)
    assert model.training  # the mode is restored
    assert isinstance(det, Detection)
    assert det.object_mask.shape == (48, 64) and det.object_mask.dtype == bool
    assert det.colour_mask.shape == (48, 64, 3) and det.colour_mask.dtype == np.uint8
    assert (det.object_mask == (labels > 0)).mean() > 0.9
    assert 1 <= len(det.grasps) <= 4
    for g in det.grasps:
        assert isinstance(g, Grasp) and g.label in CATEGORY_NAMES and 0 < g.score <= 1
        assert -math.pi / 2 < g.theta <= math.pi / 2


def test_detect_at_full_size_and_per_category():
    torch.manual_seed(0)
    model = GNet(GNetConfig(input="rgb", segnet=SegNetConfig(in_channels=3, num_classes=18), resolution=(96, 128),
                            split_by_category=True))
    rgb = np.random.default_rng(0).integers(0, 255, (192, 256, 3), dtype=np.uint8)
    det = model.detect(rgb)  # untrained: any clusters at all, but they come back at full size
    assert det.object_mask.shape == (192, 256)
    assert all(0 <= g.x < 256 and 0 <= g.y < 192 and g.label in CATEGORY_NAMES for g in det.grasps)


def _constant_gnet(num_classes: int, segmentation_bias: dict[str, float], classifier_probs: dict[str, float]) -> GNet:
    """A GNet-RGB whose segmentation logits (background 0, the named categories their bias,
    others -8) and classifier probabilities are the same whatever the image."""
    model = GNet(GNetConfig(input="rgb", segnet=SegNetConfig(in_channels=3, widths=(8, 16), convs_per_stage=(1, 1),
                                                             num_classes=num_classes),
                            classifier=TINY.classifier, resolution=(48, 64), split_by_category=num_classes == 18))
    with torch.no_grad():
        head = model.segnet.classifier
        head.weight.zero_()
        head.bias.fill_(-8.0)
        head.bias[0] = 0.0
        for name, bias in segmentation_bias.items():
            head.bias[CATEGORY_NAMES.index(name) + 1 if num_classes == 18 else 1] = bias
        last = model.classifier.head[-1]
        last.weight.zero_()
        last.bias.fill_(-30.0)
        for name, p in classifier_probs.items():
            last.bias[CATEGORY_NAMES.index(name)] = math.log(p)
    return model.eval()


def test_the_label_is_the_classifier_times_the_segmentation_where_the_segmentation_has_categories():
    rgb = np.full((48, 64, 3), 120, np.uint8)
    classifier = {"lemon": 0.6, "yellow_block": 0.4}  # alone, the classifier says lemon
    per_category = _constant_gnet(18, {"yellow_block": 3.0, "lemon": 1.0}, classifier)
    (grasp,) = per_category.detect(rgb).grasps  # every pixel an object: one cluster
    p_seg = np.exp([3.0, 1.0]) / np.exp([3.0, 1.0]).sum()  # yellow_block, lemon (the others ~e-5)
    product = np.array([0.4, 0.6]) * p_seg
    assert grasp.label == "yellow_block"
    assert grasp.score == pytest.approx(product[0] / product.sum(), abs=1e-3)
    binary = _constant_gnet(2, {"object": 3.0}, classifier)  # no categories: the classifier alone
    (grasp,) = binary.detect(rgb).grasps
    assert grasp.label == "lemon" and grasp.score == pytest.approx(0.6, abs=1e-6)


def test_loss_without_crops():
    model = GNet(TINY)
    rgb, depth, labels = scene(0)
    batch = batch_of([(rgb, depth, labels)], TINY)
    batch["crops"], batch["crop_labels"] = batch["crops"][:0], batch["crop_labels"][:0]
    total, parts = joint_loss(model, batch)
    assert parts["cls"] == 0 and total.item() == pytest.approx(parts["seg"])


def test_save_load_round_trip(trained, tmp_path):
    model, _ = trained
    path = tmp_path / "sub" / "gnet.pt"
    model.save(path)
    assert [p.name for p in path.parent.iterdir()] == ["gnet.pt"]  # no temp file left behind
    loaded = GNet.load(path)
    assert loaded.config == model.config and not loaded.training
    model.eval()
    try:
        x = batch_of([scene(2)], TINY)
        a, b = model(x["images"], x["crops"]), loaded(x["images"], x["crops"])
        assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
        rgb, depth, _ = scene(3)
        assert model.detect(rgb, depth).grasps == loaded.detect(rgb, depth).grasps
    finally:
        model.train()


def test_load_bad_files(tmp_path):
    missing = tmp_path / "nothing.pt"
    with pytest.raises(InputError, match="nothing.pt") as e:
        GNet.load(missing)
    assert "v2c train gnet --data DIR --out FILE" in str(e.value)
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"this is not a checkpoint")
    with pytest.raises(InputError, match="corrupt.pt") as e:
        GNet.load(corrupt)
    assert "\n" not in str(e.value) and "v2c train gnet" in str(e.value)
    wrong = tmp_path / "wrong.pt"
    torch.save({"config": {"input": "rgbd"}, "state_dict": {}}, wrong)
    with pytest.raises(InputError, match="wrong.pt"):
        GNet.load(wrong)


def test_touching_pieces_with_one_label_merge_into_one_object():
    from v2c_drake.gnet.grasp import find_clusters

    def piece(r0, r1, c0, c1):
        mask = np.zeros((120, 160), bool)
        mask[r0:r1, c0:c1] = True
        return find_clusters(mask, 10)[0]

    left, right = piece(20, 60, 20, 40), piece(20, 60, 40, 60)  # one 40x40 block split in two
    apart = piece(80, 110, 100, 130)
    merged = merge_touching_pieces([(left, "red_block", 0.6), (right, "red_block", 0.9),
                                    (apart, "red_block", 0.8)], 10)
    assert [(c.pixels, name, score) for c, name, score in merged] == [(1600, "red_block", 0.9),
                                                                      (900, "red_block", 0.8)]
    whole = merged[0][0].grasp
    assert abs(whole.x - 39.5) < 1 and abs(whole.y - 39.5) < 1 and abs(whole.width - 40) < 1.5
    kept = merge_touching_pieces([(left, "red_block", 0.6), (right, "orange_block", 0.9)], 10)
    assert sorted(name for _, name, _ in kept) == ["orange_block", "red_block"]  # two objects


@pytest.mark.parametrize("num_classes", [2, 18])
@pytest.mark.parametrize("size", [(96, 128), (192, 256), (48, 64), (72, 96)])  # scale 2, 4, 1, 1.5 (no windows)
def test_full_size_segmentation_is_the_upsampled_softmax(num_classes, size):
    """Upsampling only near objects gives exactly the mask and categories of upsampling the
    whole image: objects at the border, small ones, ones that fade out, and background."""
    torch.manual_seed(num_classes)
    h, w = 48, 64
    logits = torch.randn(num_classes, h, w) * 0.5
    logits[0] += 4.0  # background almost everywhere
    blobs = [(0, 9, 0, 12, 8.0), (20, 23, 30, 32, 5.0), (30, 48, 50, 64, 8.0),
             (10, 18, 40, 47, 4.1),  # near P = 1/2
             (40, 41, 10, 11, 40.0)]  # one strong pixel: its neighbours' full-size pixels are objects too
    for r0, r1, c0, c1, strength in blobs:
        logits[1 + (r0 % (num_classes - 1)), r0:r1, c0:c1] += strength
    up = torch.nn.functional.interpolate(logits[None], size=size, mode="bilinear", align_corners=False)[0]
    probs = up.softmax(0)
    expected_mask = (probs[0] < 0.5).numpy()
    expected_category = np.where(expected_mask, probs[1:].max(0).indices.numpy() + 1, 0)
    object_mask, category = full_size_segmentation(logits, size)
    assert 0 < expected_mask.sum() < expected_mask.size / 2
    np.testing.assert_array_equal(object_mask, expected_mask)
    np.testing.assert_array_equal(category, expected_category)
