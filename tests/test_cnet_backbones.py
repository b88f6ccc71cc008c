"""The ImageNet backbones (VGG16, Inception-v3) in torchvision's layouts, and the registry."""

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from v2c_drake.cnet.backbones import (
    BACKBONES, InceptionV3Features, VGG16Features, check_backbone_weights, make_backbone, weights_digest,
)
from v2c_drake.cnet.encoder import EncoderConfig, FeatureExtractor, FrameEncoder
from v2c_drake.cnet.model import CNet
from v2c_drake.errors import InputError
from v2c_drake.kit.weights import save_weights
from v2c_drake.paths import SHIPPED_WEIGHTS

torch.set_num_threads(1)


def _one_line_error(call, *fragments):
    """``call()`` raises a one-line InputError holding every fragment."""
    with pytest.raises(InputError) as e:
        call()
    message = str(e.value)
    assert "\n" not in message
    for f in fragments:
        assert f in message, (f, message)


# ---------------------------------------------------------------------------------------------
# VGG16

# torchvision.models.vgg16().state_dict(): its key names and shapes, written out independently
_TV_CONVS = [(0, 3, 64), (2, 64, 64), (5, 64, 128), (7, 128, 128), (10, 128, 256), (12, 256, 256),
             (14, 256, 256), (17, 256, 512), (19, 512, 512), (21, 512, 512), (24, 512, 512),
             (26, 512, 512), (28, 512, 512)]
_TV_FCS = [(0, 25088, 4096), (3, 4096, 4096), (6, 4096, 1000)]


def _vgg16_shapes(fc8=True):
    shapes = {}
    for i, c_in, c_out in _TV_CONVS:
        shapes[f"features.{i}.weight"] = (c_out, c_in, 3, 3)
        shapes[f"features.{i}.bias"] = (c_out,)
    for i, d_in, d_out in _TV_FCS[:3 if fc8 else 2]:
        shapes[f"classifier.{i}.weight"] = (d_out, d_in)
        shapes[f"classifier.{i}.bias"] = (d_out,)
    return shapes


@pytest.mark.parametrize("fc8", [True, False])
def test_vgg16_loads_torchvision_state_dict_strictly(fc8):
    shapes = _vgg16_shapes(fc8)
    state = {k: torch.empty(s, device="meta") for k, s in shapes.items()}
    model = VGG16Features(keep_fc8=fc8, device="meta")
    assert {k: tuple(v.shape) for k, v in model.state_dict().items()} == shapes
    assert sum(p.numel() for p in model.parameters()) == (138_357_544 if fc8 else 134_260_544)
    model.load_state_dict(state, strict=True)
    wrong = dict(state)
    wrong["classifier.3.weight"] = torch.empty(4096, 4095, device="meta")
    with pytest.raises(RuntimeError):
        model.load_state_dict(wrong, strict=True)


def test_vgg16_fc7_features_match_a_functional_vgg16():
    """Load generated weights and compare with VGG16 written out in torch.nn.functional."""
    g = torch.Generator().manual_seed(0)
    state = {}
    for k, s in _vgg16_shapes(fc8=False).items():
        fan_in = math.prod(s[1:]) if len(s) > 1 else 1
        state[k] = torch.randn(s, generator=g) * math.sqrt(2.0 / fan_in) if len(s) > 1 else \
            torch.randn(s, generator=g) * 0.01
    model = VGG16Features(keep_fc8=False, device="meta").to_empty(device="cpu")
    model.load_state_dict(state, strict=True)
    x = torch.randn(1, 3, 64, 64, generator=g)
    with torch.no_grad():
        got = model.eval()(x)
        y = x
        for n, (i, _, _) in enumerate(_TV_CONVS):
            y = F.relu(F.conv2d(y, state[f"features.{i}.weight"], state[f"features.{i}.bias"],
                                padding=1))
            if n in (1, 3, 6, 9, 12):
                y = F.max_pool2d(y, 2)
        y = F.adaptive_avg_pool2d(y, (7, 7)).flatten(1)
        y = F.relu(F.linear(y, state["classifier.0.weight"], state["classifier.0.bias"]))
        want = F.relu(F.linear(y, state["classifier.3.weight"], state["classifier.3.bias"]))
    assert got.shape == (1, 4096)
    assert torch.allclose(got, want, atol=1e-5, rtol=1e-4)
    ex = model.extractor()
    assert isinstance(ex, FeatureExtractor) and ex.feature_dim == 4096 and ex.input_size == 224


def test_vgg16_from_file_errors(tmp_path):
    _one_line_error(lambda: VGG16Features.from_file(tmp_path / "vgg16.pth"),
                    "vgg16.pth", "no such VGG16")
    bad = tmp_path / "bad.pth"
    torch.save({"features.0.weight": torch.zeros(64, 3, 3, 3)}, bad)  # no fc8: keep_fc8=False
    _one_line_error(lambda: VGG16Features.from_file(bad), "bad.pth", "'features.0.bias'")


# ---------------------------------------------------------------------------------------------
# Inception-v3: the layout

# torchvision.models.inception_v3(aux_logits=True).state_dict(): representative keys, written
# out independently (conv weights (out, in, kh, kw); every BasicConv2d has 6 entries)
_INCEPTION_SHAPES = {
    "Conv2d_1a_3x3.conv.weight": (32, 3, 3, 3),
    "Conv2d_1a_3x3.bn.weight": (32,),
    "Conv2d_1a_3x3.bn.num_batches_tracked": (),
    "Conv2d_2b_3x3.conv.weight": (64, 32, 3, 3),
    "Conv2d_3b_1x1.conv.weight": (80, 64, 1, 1),
    "Conv2d_4a_3x3.conv.weight": (192, 80, 3, 3),
    "Mixed_5b.branch5x5_2.conv.weight": (64, 48, 5, 5),
    "Mixed_5b.branch_pool.conv.weight": (32, 192, 1, 1),
    "Mixed_5d.branch3x3dbl_3.bn.running_mean": (96,),
    "Mixed_6a.branch3x3.conv.weight": (384, 288, 3, 3),
    "Mixed_6b.branch7x7_2.conv.weight": (128, 128, 1, 7),
    "Mixed_6e.branch7x7dbl_4.conv.weight": (192, 192, 7, 1),
    "AuxLogits.conv0.conv.weight": (128, 768, 1, 1),
    "AuxLogits.conv1.conv.weight": (768, 128, 5, 5),
    "AuxLogits.fc.weight": (1000, 768),
    "AuxLogits.fc.bias": (1000,),
    "Mixed_7a.branch7x7x3_4.conv.weight": (192, 192, 3, 3),
    "Mixed_7b.branch1x1.conv.weight": (320, 1280, 1, 1),
    "Mixed_7c.branch3x3dbl_1.conv.weight": (448, 2048, 1, 1),
    "Mixed_7c.branch3x3dbl_3b.bn.running_var": (384,),
    "fc.weight": (1000, 2048),
    "fc.bias": (1000,),
}
_INCEPTION_TOP = ["Conv2d_1a_3x3", "Conv2d_2a_3x3", "Conv2d_2b_3x3", "Conv2d_3b_1x1",
                  "Conv2d_4a_3x3", "Mixed_5b", "Mixed_5c", "Mixed_5d", "Mixed_6a", "Mixed_6b",
                  "Mixed_6c", "Mixed_6d", "Mixed_6e", "AuxLogits", "Mixed_7a", "Mixed_7b",
                  "Mixed_7c", "fc"]


@pytest.mark.parametrize("aux", [True, False])
def test_inception_v3_matches_torchvision_layout(aux):
    model = InceptionV3Features(aux_logits=aux, device="meta")
    shapes = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    for k, s in _INCEPTION_SHAPES.items():
        if aux or not k.startswith("AuxLogits."):
            assert shapes[k] == s, k
    tops = list(dict.fromkeys(k.split(".")[0] for k in shapes))  # in the state dict's order
    assert tops == [t for t in _INCEPTION_TOP if aux or t != "AuxLogits"]
    # torchvision: 96 BasicConv2d (94 without AuxLogits) and the fc layers
    assert len(shapes) == (580 if aux else 566)
    assert len(list(model.parameters())) == (292 if aux else 284)
    assert sum(p.numel() for p in model.parameters()) == (27_161_264 if aux else 23_834_568)
    bns = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    convs = [m for m in model.modules() if isinstance(m, torch.nn.Conv2d)]
    assert len(bns) == len(convs) == (96 if aux else 94)
    assert all(m.eps == 0.001 for m in bns) and all(m.bias is None for m in convs)
    assert model.feature_dim == 2048 and model.input_size == 299 and model.transform_input


def _random_inception_state(seed=0, aux=True):
    """Random weights by the layout's key names, with non-trivial BatchNorm statistics."""
    g = torch.Generator().manual_seed(seed)
    state = {}
    for k, v in InceptionV3Features(aux_logits=aux, device="meta").state_dict().items():
        s = tuple(v.shape)
        if k.endswith("num_batches_tracked"):
            state[k] = torch.tensor(0)
        elif k.endswith("conv.weight"):
            state[k] = torch.randn(s, generator=g) * math.sqrt(2.0 / math.prod(s[1:]))
        elif k.endswith(("bn.weight", "bn.running_var")):
            state[k] = 0.5 + torch.rand(s, generator=g)
        else:  # BatchNorm biases and means, the fc layers
            state[k] = torch.randn(s, generator=g) * 0.05
    return state


def _bc(s, name, x, stride=1, same=True):
    """torchvision's BasicConv2d ``name`` in torch.nn.functional: conv, BN (eps 0.001), ReLU."""
    w = s[f"{name}.conv.weight"]
    y = F.conv2d(x, w, stride=stride, padding=(w.shape[2] // 2, w.shape[3] // 2) if same else 0)
    y = F.batch_norm(y, s[f"{name}.bn.running_mean"], s[f"{name}.bn.running_var"],
                     s[f"{name}.bn.weight"], s[f"{name}.bn.bias"], False, 0.0, 0.001)
    return F.relu(y)


def _chain(s, block, names, x):
    for n in names:
        x = _bc(s, f"{block}.{n}", x)
    return x


def _functional_inception_v3(s, x):
    """torchvision's Inception3 forward up to the pooled features, for (x - 0.5) / 0.5 input."""
    x = _bc(s, "Conv2d_1a_3x3", x, stride=2, same=False)
    x = _bc(s, "Conv2d_2b_3x3", _bc(s, "Conv2d_2a_3x3", x, same=False))
    x = _bc(s, "Conv2d_4a_3x3", _bc(s, "Conv2d_3b_1x1", F.max_pool2d(x, 3, 2)), same=False)
    x = F.max_pool2d(x, 3, 2)
    pool = lambda b, x: _bc(s, f"{b}.branch_pool", F.avg_pool2d(x, 3, 1, 1))  # noqa: E731
    for b in ("Mixed_5b", "Mixed_5c", "Mixed_5d"):
        x = torch.cat([_bc(s, f"{b}.branch1x1", x),
                       _chain(s, b, ["branch5x5_1", "branch5x5_2"], x),
                       _chain(s, b, ["branch3x3dbl_1", "branch3x3dbl_2", "branch3x3dbl_3"], x),
                       pool(b, x)], 1)
    x = torch.cat([_bc(s, "Mixed_6a.branch3x3", x, stride=2, same=False),
                   _bc(s, "Mixed_6a.branch3x3dbl_3",
                       _chain(s, "Mixed_6a", ["branch3x3dbl_1", "branch3x3dbl_2"], x),
                       stride=2, same=False),
                   F.max_pool2d(x, 3, 2)], 1)
    for b in ("Mixed_6b", "Mixed_6c", "Mixed_6d", "Mixed_6e"):
        x = torch.cat([_bc(s, f"{b}.branch1x1", x),
                       _chain(s, b, [f"branch7x7_{i}" for i in (1, 2, 3)], x),
                       _chain(s, b, [f"branch7x7dbl_{i}" for i in (1, 2, 3, 4, 5)], x),
                       pool(b, x)], 1)
    x = torch.cat([_bc(s, "Mixed_7a.branch3x3_2", _bc(s, "Mixed_7a.branch3x3_1", x),
                       stride=2, same=False),
                   _bc(s, "Mixed_7a.branch7x7x3_4",
                       _chain(s, "Mixed_7a", [f"branch7x7x3_{i}" for i in (1, 2, 3)], x),
                       stride=2, same=False),
                   F.max_pool2d(x, 3, 2)], 1)
    for b in ("Mixed_7b", "Mixed_7c"):
        t = _bc(s, f"{b}.branch3x3_1", x)
        u = _chain(s, b, ["branch3x3dbl_1", "branch3x3dbl_2"], x)
        x = torch.cat([_bc(s, f"{b}.branch1x1", x),
                       _bc(s, f"{b}.branch3x3_2a", t), _bc(s, f"{b}.branch3x3_2b", t),
                       _bc(s, f"{b}.branch3x3dbl_3a", u), _bc(s, f"{b}.branch3x3dbl_3b", u),
                       pool(b, x)], 1)
    return x.mean(dim=(2, 3))


def test_inception_v3_matches_a_functional_inception_v3():
    """At the smallest input (75x75, a 1x1 map at the end): branch order, pools, strides,
    paddings and transform_input against torchvision's forward written out functionally."""
    state = _random_inception_state()
    model = InceptionV3Features(device="meta").to_empty(device="cpu")
    model.load_state_dict(state, strict=True)
    raw = torch.rand(2, 3, 75, 75, generator=torch.Generator().manual_seed(1))
    mean = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
    with torch.no_grad():
        got = model.eval()((raw - mean) / std)
        want = _functional_inception_v3(state, (raw - 0.5) / 0.5)
    assert got.shape == want.shape == (2, 2048)
    assert want.abs().max() > 1e-3  # the activations did not vanish on the way
    assert torch.allclose(got, want, rtol=1e-4, atol=1e-5 * want.abs().max().item())


# ---------------------------------------------------------------------------------------------
# Inception-v3: files, the paper-size forward


def test_inception_v3_from_file_loads_strictly_and_gives_2048_features(tmp_path):
    state = _random_inception_state(seed=2)
    full = tmp_path / "inception_v3.pth"
    torch.save(state, full)  # as torch.save(torchvision's model.state_dict(), path) writes it
    model = InceptionV3Features.from_file(full)
    assert not model.training and model.AuxLogits is not None
    for k, v in model.state_dict().items():
        assert torch.equal(v, state[k]), k
    shapes = {}
    hooks = [getattr(model, n).register_forward_hook(
        lambda m, i, o, n=n: shapes.__setitem__(n, tuple(o.shape)))
        for n in ("Conv2d_4a_3x3", "Mixed_5d", "Mixed_6e", "Mixed_7c")]
    x = torch.randn(1, 3, 299, 299, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        feats = model(x)
    for h in hooks:
        h.remove()
    assert feats.shape == (1, 2048) and torch.isfinite(feats).all() and (feats >= 0).all()
    assert shapes == {"Conv2d_4a_3x3": (1, 192, 71, 71), "Mixed_5d": (1, 288, 35, 35),
                      "Mixed_6e": (1, 768, 17, 17), "Mixed_7c": (1, 2048, 8, 8)}
    ex = make_backbone("inception_v3", weights=full)
    assert isinstance(ex, FeatureExtractor) and ex.feature_dim == 2048 and ex.input_size == 299
    assert ex.imagenet_normalise and torch.equal(ex.module.fc.weight, state["fc.weight"])


def test_inception_v3_from_file_without_aux_logits_or_step_counts(tmp_path):
    """A state dict from inception_v3(aux_logits=False), and one as old files are (no BatchNorm
    num_batches_tracked), load too."""
    state = {k: v for k, v in _random_inception_state(seed=4, aux=False).items()
             if not k.endswith("num_batches_tracked")}
    path = tmp_path / "old.pth"
    torch.save(state, path)
    model = InceptionV3Features.from_file(path)
    assert model.AuxLogits is None
    assert torch.equal(model.Mixed_7c.branch_pool.conv.weight,
                       state["Mixed_7c.branch_pool.conv.weight"])


def test_inception_v3_from_file_errors(tmp_path):
    _one_line_error(lambda: InceptionV3Features.from_file(tmp_path / "nope.pth"),
                    "nope.pth", "no such Inception-v3 weights file", "inception_v3")
    garbage = tmp_path / "garbage.pth"
    garbage.write_bytes(b"not a torch file")
    _one_line_error(lambda: InceptionV3Features.from_file(garbage), "garbage.pth", "not a readable")
    a_list = tmp_path / "list.pth"
    torch.save([torch.zeros(1)], a_list)
    _one_line_error(lambda: InceptionV3Features.from_file(a_list), "list.pth", "not a state dict")
    checkpoint = tmp_path / "checkpoint.pth"
    torch.save({"config": {}, "state_dict": {}}, checkpoint)
    _one_line_error(lambda: InceptionV3Features.from_file(checkpoint), "checkpoint.pth",
                    "key 'config'", "not a tensor")
    # every key as a scalar: checked key by key, before any weight is copied
    names = list(InceptionV3Features(device="meta").state_dict())
    dummies = {k: torch.zeros(()) for k in names}
    missing = tmp_path / "missing.pth"
    torch.save({k: v for k, v in dummies.items() if k != "Mixed_6c.branch7x7_3.bn.bias"}, missing)
    _one_line_error(lambda: InceptionV3Features.from_file(missing), "missing.pth",
                    "inception_v3 state dict", "no key 'Mixed_6c.branch7x7_3.bn.bias'")
    extra = tmp_path / "extra.pth"
    torch.save({**dummies, "head.weight": torch.zeros(())}, extra)
    _one_line_error(lambda: InceptionV3Features.from_file(extra), "extra.pth",
                    "unexpected key 'head.weight'")
    shapes = tmp_path / "shapes.pth"
    torch.save(dummies, shapes)
    _one_line_error(lambda: InceptionV3Features.from_file(shapes), "shapes.pth",
                    "key 'Conv2d_1a_3x3.conv.weight' has shape ()", "expected (32, 3, 3, 3)")


# ---------------------------------------------------------------------------------------------
# the registry


def test_make_backbone_by_name(tmp_path):
    assert list(BACKBONES) == ["ours", "vgg16", "inception_v3"]
    encoder_file = tmp_path / "frame_encoder.pt"
    torch.manual_seed(0)
    encoder = FrameEncoder(EncoderConfig(input_size=32, widths=(4, 8), feature_dim=24))
    save_weights(encoder_file, encoder)
    ours = make_backbone("ours", frame_encoder=encoder_file)
    assert isinstance(ours, FeatureExtractor) and ours.feature_dim == 24
    assert ours(np.zeros((3, 40, 50, 3), np.uint8)).shape == (3, 24)
    _one_line_error(lambda: make_backbone("resnet50"), "'resnet50'", "ours, vgg16, inception_v3")
    _one_line_error(lambda: make_backbone("ours", weights="vgg16.pth", frame_encoder=encoder_file),
                    "vgg16.pth", "'ours'")
    _one_line_error(lambda: make_backbone("ours", frame_encoder=tmp_path / "none.pt"), "none.pt")
    _one_line_error(lambda: make_backbone("vgg16", weights=tmp_path / "vgg16.pth"),
                    "vgg16.pth", "no such VGG16")
    random = make_backbone("inception_v3")  # no file: randomly initialised
    assert random.feature_dim == 2048 and not random.module.training


def test_a_random_backbone_is_the_same_network_every_time_and_leaves_the_callers_rng():
    torch.manual_seed(123)
    before = torch.random.get_rng_state()
    first, second = make_backbone("inception_v3"), make_backbone("inception_v3")
    assert torch.equal(torch.random.get_rng_state(), before)
    a, b = first.module.state_dict(), second.module.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_the_cli_names_every_backbone():
    from v2c_drake.apps.caption_commands import BACKBONE_NAMES

    assert BACKBONE_NAMES == tuple(BACKBONES)


def test_a_caption_model_reads_only_the_backbone_weights_it_was_trained_with(tmp_path):
    trained, other = tmp_path / "trained.pth", tmp_path / "other.pth"
    trained.write_bytes(b"the weights it was trained with")
    other.write_bytes(b"some other weights")
    sha = weights_digest(trained)
    check_backbone_weights("vgg16", sha, trained, "cnet.pt")  # the same file: fine
    check_backbone_weights("vgg16", None, None, "cnet.pt")  # random init, none given: fine
    check_backbone_weights("ours", None, None, "cnet.pt")
    _one_line_error(lambda: check_backbone_weights("vgg16", sha, None, "cnet.pt"),
                    "cnet.pt", "--backbone-weights")
    _one_line_error(lambda: check_backbone_weights("vgg16", sha, other, "cnet.pt"),
                    "other.pth", "not the vgg16 weights")
    _one_line_error(lambda: check_backbone_weights("vgg16", None, trained, "cnet.pt"),
                    "randomly initialised vgg16")
    _one_line_error(lambda: check_backbone_weights("vgg16", sha, tmp_path / "gone.pth", "cnet.pt"),
                    "gone.pth", "no such")


def test_a_caption_model_reads_only_the_frame_encoder_it_was_trained_with(tmp_path):
    trained, other = tmp_path / "encoder.pt", tmp_path / "other_encoder.pt"
    trained.write_bytes(b"the encoder it was trained with")
    other.write_bytes(b"another encoder")
    sha = weights_digest(trained)
    check_backbone_weights("ours", sha, None, "cnet.pt", frame_encoder=trained)
    check_backbone_weights("ours", None, None, "cnet.pt", frame_encoder=other)  # a model that recorded none
    _one_line_error(lambda: check_backbone_weights("ours", sha, None, "cnet.pt", frame_encoder=other),
                    "other_encoder.pt", "not the frame encoder", "--encoder")


def test_the_shipped_caption_models_name_the_shipped_frame_encoder():
    encoder = weights_digest(SHIPPED_WEIGHTS["frame_encoder"])
    for name in ("cnet", "v2c"):
        assert CNet.load(SHIPPED_WEIGHTS[name]).config.backbone_sha256 == encoder, name
