"""CNet / V2C captioners, the frame encoders and the video difference map."""

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from v2c_drake.commands import EOC_ID, PAD_ID, VOCABULARY, decode, encode
from v2c_drake.cnet.encoder import EncoderConfig, FeatureExtractor, FrameEncoder, frames_to_tensor
from v2c_drake.cnet.model import CaptionConfig, CNet, model_config, uniform_frame_indices, with_backbone
from v2c_drake.cnet.vdm import VIEW_FRACTION, vdm_views, video_difference_map
from v2c_drake.errors import InputError
from v2c_drake.gnet.colour_mask import colour_mask

torch.set_num_threads(1)

# ---------------------------------------------------------------------------------------------
# captioner shapes


@pytest.mark.parametrize("use_vdm", [True, False])
def test_shapes(use_vdm):
    torch.manual_seed(0)
    m = CNet(CaptionConfig(use_vdm=use_vdm))
    frames = torch.randn(2, 30, 512)
    vdm = torch.randn(2, 1024) if use_vdm else None  # the moved and the target view, 512 each
    captions = torch.tensor([encode("righthand stack red_block on blue_block"),
                             encode("lefthand wait")])
    logits, loss = m(frames, vdm, captions)
    assert logits.shape == (2, 30, len(VOCABULARY))
    assert loss.ndim == 0 and math.isclose(loss.item(), math.log(len(VOCABULARY)), rel_tol=0.3)
    assert m.encoder.input_size == 512 and m.encoder.hidden_size == 512
    assert m.decoder.hidden_size == 512
    if use_vdm:  # frame and VDM features each feed half of the encoder's input units
        assert m.frame_proj.out_features == 256 and m.vdm_proj.out_features == 256
    else:
        assert m.frame_proj.out_features == 512 and m.vdm_proj is None
    for ids in (m.greedy(frames, vdm), m.beam_search(frames, vdm, beam=3)):
        assert ids.shape == (2, 30) and ids.dtype == torch.long
    with pytest.raises(ValueError):
        m(frames, None if use_vdm else torch.randn(2, 1024), captions)


def test_centred_frames_drop_what_stays_the_same_through_a_clip():
    """With centre_frames, a look that adds the same feature vector to every frame of a clip
    (a table top, a light) leaves the encoder's state unchanged; without it, it does not."""
    torch.manual_seed(0)
    frames, vdm = torch.randn(2, 30, 512), torch.randn(2, 1024)
    static = torch.randn(2, 1, 512)  # (B, 1, D_f): the same in every frame of a clip
    for centre in (True, False):
        m = CNet(CaptionConfig(centre_frames=centre)).eval()
        h, c = m.encode(frames, vdm)
        h_shifted, c_shifted = m.encode(frames + static, vdm)
        same = torch.allclose(h, h_shifted, atol=1e-5) and torch.allclose(c, c_shifted, atol=1e-5)
        assert same == centre
    # what changes through the clip still reaches the state
    m = CNet(CaptionConfig(centre_frames=True)).eval()
    moved = frames.clone()
    moved[:, 10:20] += 1.0
    assert not torch.allclose(m.encode(frames, vdm)[0], m.encode(moved, vdm)[0], atol=1e-3)


def test_model_config_names():
    assert model_config("cnet").use_vdm and not model_config("v2c").use_vdm
    # CNet-map reads F(V) of the paper's whole VDM: one backbone feature, not the two views'
    views, whole = model_config("cnet"), model_config("cnet_map")
    assert (views.vdm_input, views.vdm_feature_dim) == ("views", 1024)
    assert whole.use_vdm and (whole.vdm_input, whole.vdm_feature_dim) == ("map", 512)
    assert with_backbone(whole, "vgg16").vdm_feature_dim == 4096
    assert with_backbone(views, "vgg16").vdm_feature_dim == 8192
    with pytest.raises(InputError, match="expected cnet, cnet_map, v2c"):
        model_config("s2vt")
    with pytest.raises(ValueError, match="vdm_input 'mask'"):
        CaptionConfig(vdm_input="mask")


def test_uniform_frame_indices():
    idx = uniform_frame_indices(100, 30)
    assert idx.shape == (30,) and idx[0] == 0 and idx[-1] == 99
    assert np.all(np.diff(idx) > 0)
    short = uniform_frame_indices(10, 30)
    assert short[0] == 0 and short[-1] == 9 and np.all(np.diff(short) >= 0)
    assert set(short) == set(range(10))
    assert list(uniform_frame_indices(1, 3)) == [0, 0, 0]


# ---------------------------------------------------------------------------------------------
# training, decoding, checkpoints

SENTENCES = [
    "righthand stack red_block on blue_block",
    "lefthand stack green_block on yellow_block",
    "righthand place apple on green_plate",
    "lefthand place kiwi on red_plate",
    "righthand put lemon into blue_cup",
    "lefthand put orange_block into red_cup",
    "righthand wait",
    "lefthand wait",
]


def _tiny(use_vdm=True):
    return CaptionConfig(frame_feature_dim=24, vdm_feature_dim=16, use_vdm=use_vdm, hidden=64,
                         word_embed=32, dropout=0.0)


def _fake_clips(config):
    g = torch.Generator().manual_seed(1)
    frames = torch.randn(len(SENTENCES), 30, config.frame_feature_dim, generator=g)
    vdm = torch.randn(len(SENTENCES), config.vdm_feature_dim, generator=g) if config.use_vdm else None
    captions = torch.tensor([encode(s) for s in SENTENCES])
    return frames, vdm, captions


@pytest.fixture(scope="module")
def trained():
    """A tiny CNet fitted to 8 fake clips for 40 Adam steps."""
    torch.manual_seed(0)
    config = _tiny()
    m = CNet(config)
    frames, vdm, captions = _fake_clips(config)
    opt = torch.optim.Adam(m.parameters(), lr=1e-2)
    losses = []
    for _ in range(40):
        _, loss = m(frames, vdm, captions)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return m, (frames, vdm, captions), losses


def test_training_lowers_loss_and_decoding_reproduces(trained):
    m, (frames, vdm, captions), losses = trained
    assert losses[-1] < 0.2 * losses[0]
    greedy = m.greedy(frames, vdm)
    assert [decode(row) for row in greedy] == SENTENCES
    assert torch.equal(greedy, captions)  # words, <eoc>, then <pad>
    assert m.caption(frames[:3], vdm[:3], beam=3) == SENTENCES[:3]


def test_v2c_trains_too():
    torch.manual_seed(0)
    config = _tiny(use_vdm=False)
    m = CNet(config)
    frames, vdm, captions = _fake_clips(config)
    opt = torch.optim.Adam(m.parameters(), lr=1e-2)
    first = None
    for _ in range(40):
        _, loss = m(frames, None, captions)
        first = first or loss.item()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.2 * first
    assert m.caption(frames, None) == SENTENCES


def test_loss_ignores_padding():
    torch.manual_seed(0)
    m = CNet(_tiny()).eval()
    frames, vdm, captions = _fake_clips(m.config)
    logits, loss = m(frames, vdm, captions)
    mask = captions != PAD_ID
    manual = F.cross_entropy(logits[mask], captions[mask])
    assert torch.allclose(loss, manual)
    assert (captions == EOC_ID).sum() == len(SENTENCES)  # <eoc> is a target once per caption


def test_save_load_round_trip(trained, tmp_path):
    m, (frames, vdm, _), _ = trained
    path = tmp_path / "sub" / "cnet.pt"
    m.save(path)
    m2 = CNet.load(path)
    assert m2.config == m.config and not m2.training
    with torch.no_grad():
        assert torch.equal(m.eval()(frames, vdm)[0], m2(frames, vdm)[0])
    assert torch.equal(m.greedy(frames, vdm), m2.greedy(frames, vdm))
    assert sorted(torch.load(path, weights_only=True)) == ["config", "recipe", "recipe_sha256", "state_dict"]
    assert [p.name for p in path.parent.iterdir()] == ["cnet.pt"]


def test_missing_and_corrupt_checkpoints(tmp_path):
    with pytest.raises(InputError, match="v2c train cnet --data DIR --model cnet\\|cnet_map\\|v2c --out FILE"):
        CNet.load(tmp_path / "none.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match=f"{bad}.*v2c train cnet"):
        CNet.load(bad)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(2)}, other)
    with pytest.raises(InputError, match="other.pt"):
        CNet.load(other)
    truncated = tmp_path / "trunc.pt"
    CNet(_tiny()).save(truncated)
    truncated.write_bytes(truncated.read_bytes()[:1000])
    with pytest.raises(InputError, match="trunc.pt"):
        CNet.load(truncated)


def test_frame_encoder_load_names_the_file_and_how_to_make_one(tmp_path):
    with pytest.raises(InputError, match="none.pt: no frame encoder weights there; .*v2c train encoder --data DIR"):
        FrameEncoder.load(tmp_path / "none.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="bad.pt: not a readable frame encoder weights file .*v2c train encoder"):
        FrameEncoder.load(bad)


# ---------------------------------------------------------------------------------------------
# video difference map


def _colour_mask(objects, h=120, w=160):
    """A GNet-style colour mask: each (colour, (y, x)) a 20x20 square, black background."""
    m = np.zeros((h, w, 3), np.uint8)
    for colour, (y, x) in objects:
        m[y:y + 20, x:x + 20] = colour
    return m


def test_vdm_moved_object():
    red, blue = (217, 26, 26), (26, 77, 230)
    first = _colour_mask([(red, (10, 10)), (blue, (60, 100))])
    last = _colour_mask([(red, (70, 40)), (blue, (60, 100))])  # red moved, blue stayed
    vdm = video_difference_map(first, last)
    assert vdm.shape == (120, 160, 3) and vdm.dtype == np.uint8
    assert np.all(vdm[10:30, 10:30] == red)  # where it was
    assert np.all(vdm[70:90, 40:60] == red)  # where it is
    assert not vdm[60:80, 100:120].any()  # the static object cancels
    assert np.count_nonzero(vdm.any(axis=2)) == 2 * 400


def test_vdm_wait_is_near_zero():
    rng = np.random.default_rng(0)
    first = _colour_mask([((217, 26, 26), (10, 10)), ((26, 77, 230), (60, 100))])
    noise = rng.integers(-6, 7, first.shape)
    last = np.clip(first.astype(int) + noise, 0, 255).astype(np.uint8)
    vdm = video_difference_map(first, last)
    assert not vdm.any()
    assert not video_difference_map(first, first).any()
    with pytest.raises(ValueError):
        video_difference_map(first, first[:10])


def _frame_and_mask(squares):
    """A 120x160 grey table with coloured squares [(colour, (y, x), side)], and their mask."""
    frame = np.full((120, 160, 3), 90, np.uint8)
    mask = np.zeros((120, 160), bool)
    for colour, (y, x), side in squares:
        frame[y:y + side, x:x + side] = colour
        mask[y:y + side, x:x + side] = True
    return frame, mask


def test_vdm_views_show_the_moved_object_and_its_target():
    red, blue, green = (217, 26, 26), (26, 77, 230), (30, 200, 40)
    # red (12 px) is stacked onto blue (16 px); green stays
    first, first_mask = _frame_and_mask([(red, (10, 10), 12), (blue, (60, 100), 16), (green, (90, 20), 12)])
    last, last_mask = _frame_and_mask([(blue, (60, 100), 16), (red, (62, 102), 12), (green, (90, 20), 12)])
    vdm, views = vdm_views(first, last, first_mask, last_mask)
    # the VDM: what changed between the colour masks, where it was and where it is now
    np.testing.assert_array_equal(vdm, video_difference_map(colour_mask(first, first_mask),
                                                            colour_mask(last, last_mask)))
    assert vdm[10:22, 10:22].any() and vdm[62:74, 102:114].any() and not vdm[90:102, 20:32].any()
    side = round(VIEW_FRACTION * 120)
    assert views.shape == (2, side, side, 3) and views.dtype == np.uint8
    moved, target = views
    shown = lambda view, colour: int(np.all(view == colour, axis=2).sum())
    assert shown(moved, red) == 12 * 12 and not moved[np.any(moved != red, axis=2) & moved.any(axis=2)].any()
    assert shown(target, blue) == 16 * 16 and shown(target, red) == 0  # seen before it was covered
    assert shown(moved, green) == shown(target, green) == 0  # what did not move is in neither
    # the views keep the objects' sizes and centre them
    rows, cols = np.nonzero(target.any(axis=2))
    assert abs(rows.mean() - side // 2) <= 1 and abs(cols.mean() - side // 2) <= 1


def test_vdm_views_ignore_changes_along_a_static_outline():
    """A static plate whose outline changed colour between the frames (video-codec ringing at a
    high-contrast edge; GNet's masks of two frames also differ there) must not pull the target
    view away from the block that was stacked on."""
    red, blue, plate = (217, 26, 26), (26, 77, 230), (40, 160, 60)
    first, first_mask = _frame_and_mask([(red, (10, 10), 12), (blue, (20, 110), 16), (plate, (60, 20), 50)])
    last, last_mask = _frame_and_mask([(blue, (20, 110), 16), (red, (22, 112), 12), (plate, (60, 20), 50)])
    ring = np.zeros(first_mask.shape, bool)
    ring[60:110, 20:70] = True
    ring[61:109, 21:69] = False  # the plate's outermost pixel row, inside its mask
    last[ring] = (70, 190, 90)
    _, (moved, target) = vdm_views(first, last, first_mask, last_mask)
    shown = lambda view, colour: int(np.all(view == colour, axis=2).sum())
    assert shown(moved, red) == 12 * 12
    assert shown(target, blue) == 16 * 16 and shown(target, plate) == 0


def test_vdm_views_of_a_wait_clip_are_black():
    first, mask = _frame_and_mask([((217, 26, 26), (10, 10), 12), ((26, 77, 230), (60, 100), 16)])
    vdm, views = vdm_views(first, first.copy(), mask, mask)
    assert not vdm.any() and not views.any()
    with pytest.raises(ValueError):
        vdm_views(first, first, mask, mask[:10])


# ---------------------------------------------------------------------------------------------
# frame encoders


def test_frame_encoder():
    torch.manual_seed(0)
    enc = FrameEncoder(EncoderConfig())
    x = torch.rand(2, 3, 112, 112)
    assert enc(x).shape == (2, 512)
    assert enc.classify(x).shape == (2, 17)
    enc.classify(x).sum().backward()
    assert enc.body[0][0].weight.grad is not None
    ex = enc.extractor()
    assert isinstance(ex, FeatureExtractor) and ex.feature_dim == 512
    frames = np.random.default_rng(0).integers(0, 256, (5, 90, 120, 3), dtype=np.uint8)
    feats = ex(frames)
    assert feats.shape == (5, 512) and feats.dtype == torch.float32
    assert enc.training  # the extractor restores the mode


def test_frames_to_tensor():
    frames = np.full((2, 40, 60, 3), 255, np.uint8)
    x = frames_to_tensor(frames, 32)
    assert x.shape == (2, 3, 32, 32) and torch.allclose(x, torch.ones_like(x))
    y = frames_to_tensor(frames, (16, 24), imagenet_normalise=True, center_crop=True)
    assert y.shape == (2, 3, 16, 24)
    assert math.isclose(y[0, 0, 0, 0].item(), (1 - 0.485) / 0.229, rel_tol=1e-5)
    with pytest.raises(ValueError):
        frames_to_tensor(frames.astype(np.float32), 32)
