"""`v2c train encoder|cnet`, `v2c eval caption` and `v2c caption` on a tiny demo data set:
training lowers the loss, resumes bit-exactly after a kill, reads its recipe file, and trains
the same weights with `--device cpu` and `auto`."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from v2c_drake.apps.cli import main
from v2c_drake.cnet import features, train
from v2c_drake.cnet.encoder import FrameEncoder
from v2c_drake.cnet.model import CNet, with_model
from v2c_drake.kit.checkpoints import checkpoint_path
from v2c_drake.kit.optim import OptimizerConfig
from v2c_drake.kit.recipes import recipe_sha256
from v2c_drake.paths import CONFIGS_DIR
from v2c_drake.apps.demo_data import generate_demos

SEED = 10  # clips 0 and 2 train, clip 1 tests


def same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny")
    data = root / "data"
    generate_demos(data, 3, SEED, progress=False)
    encoder = root / "encoder.pt"
    result = train.train_encoder(data, encoder, train.EncoderRecipe(epochs=2, masker="ground_truth"), progress=False)
    assert result["losses"][-1] < result["losses"][0]
    return data, encoder, root


def caption_recipe(encoder, epochs: int, model: str = "cnet") -> train.CaptionRecipe:
    recipe = train.CaptionRecipe(encoder=str(encoder), masker="ground_truth", epochs=epochs,
                                 optimizer=OptimizerConfig("adam", lr=3e-3, weight_decay=0.01))
    return dataclasses.replace(recipe, model=with_model(recipe.model, model))


def test_training_lowers_the_loss_and_resumes(tiny, kill_after_checkpoints):
    data, encoder, root = tiny
    out = root / "cnet.pt"
    kill_after_checkpoints(1)
    with pytest.raises(KeyboardInterrupt):
        train.train_caption_model(data, out, caption_recipe(encoder, 3), progress=False)
    assert checkpoint_path(out).is_file() and not out.exists()
    assert (data / "features_ground_truth.pt").is_file()
    result = train.train_caption_model(data, out, caption_recipe(encoder, 5), progress=False)
    assert len(result["losses"]) == 5 and result["losses"][-1] < result["losses"][0]
    saved = torch.load(out, weights_only=True)
    assert saved["recipe"]["epochs"] == 5 and saved["recipe_sha256"] == recipe_sha256(saved["recipe"])
    assert checkpoint_path(out).is_file()  # kept: a rerun with more epochs extends the run


def test_a_killed_caption_run_resumes_bit_exactly(tiny, tmp_path, kill_after_checkpoints):
    data, encoder, _ = tiny
    recipe = caption_recipe(encoder, 2)  # dropout 0.2: the global RNG matters
    train.train_caption_model(data, tmp_path / "whole.pt", recipe, progress=False)
    kill_after_checkpoints(1)
    with pytest.raises(KeyboardInterrupt):
        train.train_caption_model(data, tmp_path / "killed.pt", recipe, progress=False)
    train.train_caption_model(data, tmp_path / "killed.pt", recipe, progress=False)
    assert same_weights(CNet.load(tmp_path / "whole.pt"), CNet.load(tmp_path / "killed.pt"))


def test_a_killed_encoder_run_resumes_bit_exactly(tiny, tmp_path, kill_after_checkpoints):
    data = tiny[0]
    recipe = train.EncoderRecipe(epochs=2, masker="ground_truth")
    kill_after_checkpoints(1)
    with pytest.raises(KeyboardInterrupt):
        train.train_encoder(data, tmp_path / "killed.pt", recipe, progress=False)
    train.train_encoder(data, tmp_path / "killed.pt", recipe, progress=False)
    assert same_weights(FrameEncoder.load(tiny[1]), FrameEncoder.load(tmp_path / "killed.pt"))


def test_train_cnet_reads_the_recipe_and_flags_override_it(tiny, capsys):
    data, encoder, root = tiny
    assert main(["train", "cnet", "--config", str(CONFIGS_DIR / "v2c.yaml"), "--data", str(data),
                 "--out", str(root / "v2c.pt"), "--encoder", str(encoder), "--masker", "ground_truth",
                 "--epochs", "1"]) == 0
    assert "v2c: 2 training clips, 1 epochs" in capsys.readouterr().out
    saved = torch.load(root / "v2c.pt", weights_only=True)
    assert not saved["config"]["use_vdm"] and saved["recipe"]["model"]["use_vdm"] is False
    assert (saved["recipe"]["epochs"], saved["recipe"]["masker"], saved["recipe"]["grad_clip"]) == (1, "ground_truth", 5.0)


def test_train_cnet_joins_the_training_splits_of_several_folders(tiny, tmp_path, capsys):
    data, encoder, root = tiny
    wide = tmp_path / "wide"
    generate_demos(wide, 3, SEED, progress=False, ranges="wide")  # clips 0 and 2 train here too
    out = tmp_path / "cnet.pt"
    assert main(["train", "cnet", "--data", str(data), str(wide), "--out", str(out), "--encoder", str(encoder),
                 "--masker", "ground_truth", "--epochs", "1"]) == 0
    assert "cnet: 4 training clips, 1 epochs" in capsys.readouterr().out
    assert (wide / "features_ground_truth.pt").is_file()
    # the frame encoder too: 11 samples a clip (3 frames, 2 views in 4 orientations)
    assert main(["train", "encoder", "--data", str(data), str(wide), "--out", str(tmp_path / "encoder.pt"),
                 "--masker", "ground_truth", "--epochs", "1"]) == 0
    assert "Frame encoder: 44 samples, 1 epochs" in capsys.readouterr().out


def test_cnet_map_trains_on_the_whole_vdm_and_is_evaluated_as_cnet_map(tiny, capsys):
    data, encoder, root = tiny
    out = root / "cnet_map.pt"
    assert main(["train", "cnet", "--model", "cnet_map", "--data", str(data), "--out", str(out),
                 "--encoder", str(encoder), "--masker", "ground_truth", "--epochs", "1"]) == 0
    assert "cnet_map: 2 training clips, 1 epochs" in capsys.readouterr().out
    config = CNet.load(out).config
    assert config.use_vdm and (config.vdm_input, config.vdm_feature_dim) == ("map", 512)
    assert main(["eval", "caption", "--data", str(data), "--split", "all", "--cnet-weights", str(out),
                 "--v2c-weights", str(out), "--encoder", str(encoder), "--masker", "ground_truth"]) == 0
    header = capsys.readouterr().out.splitlines()[1].split()
    assert header[:2] == ["CNet-map", "CNet-map"]


def test_device_cpu_and_auto_train_the_same_weights(tiny, tmp_path, capsys):
    data, encoder, _ = tiny
    argv = ["train", "cnet", "--config", str(CONFIGS_DIR / "v2c.yaml"), "--data", str(data), "--encoder",
            str(encoder), "--masker", "ground_truth", "--epochs", "2"]
    for device in ("cpu", "auto"):
        assert main([*argv, "--out", str(tmp_path / f"{device}.pt"), "--device", device]) == 0
    auto = CNet.load(tmp_path / "auto.pt")
    assert same_weights(CNet.load(tmp_path / "cpu.pt"), auto)
    assert next(auto.parameters()).device.type == "cpu"  # weights files hold CPU tensors
    if not torch.cuda.is_available():
        capsys.readouterr()
        assert main([*argv, "--out", str(tmp_path / "cuda.pt"), "--device", "cuda"]) == 2
        err = capsys.readouterr().err
        assert err.strip() == "v2c train: error: device 'cuda': no CUDA device here"
        assert not (tmp_path / "cuda.pt").exists()


def test_eval_and_caption_commands(tiny, capsys):
    data, encoder, root = tiny
    report = root / "eval.json"
    assert main(["eval", "caption", "--data", str(data), "--json", str(report),
                 "--cnet-weights", str(root / "cnet.pt"), "--v2c-weights", str(root / "v2c.pt"),
                 "--encoder", str(encoder), "--masker", "ground_truth", "--device", "cpu"]) == 0
    results = json.loads(report.read_text())
    for model in ("cnet", "v2c"):
        for key in ("Bleu_1", "Bleu_4", "METEOR", "ROUGE_L", "CIDEr", "exact", "hand", "verb",
                    "object", "target"):
            assert 0.0 <= results[model][key] <= 10.0
    assert "CIDEr" in capsys.readouterr().out
    assert main(["caption", str(data / "clips" / "demo_00000.mp4"), "--weights",
                 str(root / "cnet.pt"), "--encoder", str(encoder), "--device", "auto"]) == 0
    assert capsys.readouterr().out.strip()


@pytest.mark.parametrize("argv", [
    ["caption", "no_such_clip.mp4"],
    ["caption", "NOTVIDEO"],
    ["train", "cnet", "--data", "no_such_dir", "--model", "cnet", "--out", "OUT"],
    ["train", "cnet", "--config", "BADRECIPE", "--data", "no_such_dir", "--out", "OUT"],
    ["train", "encoder", "--config", "BADRECIPE", "--data", "no_such_dir", "--out", "OUT"],
    ["eval", "caption", "--data", "no_such_dir", "--cnet-weights", "no.pt"],
])
def test_bad_input_is_one_line_and_exit_2(argv, tmp_path, capsys):
    (tmp_path / "notvideo.mp4").write_text("not a video")
    (tmp_path / "bad.yaml").write_text("optimizer: {name: adagrad}\n")
    argv = [str(tmp_path / "notvideo.mp4") if a == "NOTVIDEO" else
            str(tmp_path / "out.pt") if a == "OUT" else
            str(tmp_path / "bad.yaml") if a == "BADRECIPE" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    if str(tmp_path / "bad.yaml") in argv:
        assert "bad.yaml: optimizer: name 'adagrad'" in err
    assert not (tmp_path / "out.pt").exists()


def test_gnet_masker_maps_masks_back_to_the_frame(tmp_path, monkeypatch):
    from v2c_drake.cnet.maskers import GNetMasker
    from v2c_drake.gnet.model import GNet, GNetConfig

    GNet(GNetConfig(input="rgb")).save(tmp_path / "gnet_rgb.pt")
    masker = GNetMasker(tmp_path / "gnet_rgb.pt")
    seen = []

    def detect(rgb, depth=None):
        seen.append(rgb.shape)
        return type("D", (), {"object_mask": np.ones(rgb.shape[:2], bool)})()

    monkeypatch.setattr(masker.gnet, "detect", detect)
    frame = np.zeros((240, 240, 3), np.uint8)
    mask = masker.object_mask(frame, "first")
    assert seen == [(360, 480, 3)]  # GNet sees the robot camera's image size and scale
    assert mask.shape == (240, 240) and mask.dtype == bool
    # the scaled frame is taller than 360 rows: its top and bottom rows fall outside GNet's view
    assert mask[120].all() and not mask[0].any() and not mask[-1].any()


def test_feature_cache_is_reused_and_recomputed_when_its_key_changes(tiny, monkeypatch):
    data, encoder, _ = tiny
    first = features.extract_features(data, encoder, masker="ground_truth", progress=False)
    cache = data / "features_ground_truth.pt"
    stamp = cache.stat().st_mtime_ns
    again = features.extract_features(data, encoder, masker="ground_truth", progress=False)
    assert cache.stat().st_mtime_ns == stamp and torch.equal(again["vdm"], first["vdm"])
    # e.g. the view code changed: the cached features are stale and are computed again
    monkeypatch.setattr(features, "features_key", lambda *args: "another-key")
    redone = features.extract_features(data, encoder, masker="ground_truth", progress=False)
    assert cache.stat().st_mtime_ns != stamp and torch.equal(redone["vdm"], first["vdm"])
    assert torch.load(cache, weights_only=True)["key"] == "another-key"


def test_an_imagenet_backbone_trains_and_captions_with_its_own_weights_only(tiny, tmp_path, capsys):
    from v2c_drake.cnet.backbones import make_backbone

    data, _, _ = tiny
    weights = tmp_path / "inception_v3.pth"  # stands for torchvision's ImageNet state dict
    torch.save(make_backbone("inception_v3").module.state_dict(), weights)
    out = tmp_path / "cnet_inception.pt"
    assert main(["train", "cnet", "--data", str(data), "--out", str(out), "--backbone", "inception_v3",
                 "--backbone-weights", str(weights), "--masker", "ground_truth", "--epochs", "1"]) == 0
    saved = torch.load(out, weights_only=True)
    assert saved["config"]["backbone"] == "inception_v3"
    assert (saved["config"]["frame_feature_dim"], saved["config"]["vdm_feature_dim"]) == (2048, 4096)
    assert (data / "features_ground_truth_inception_v3.pt").is_file()  # beside, not over, the encoder's
    clip = str(data / "clips" / "demo_00000.mp4")
    capsys.readouterr()
    assert main(["caption", clip, "--weights", str(out), "--backbone-weights", str(weights)]) == 0
    assert capsys.readouterr().out.strip()
    assert main(["caption", clip, "--weights", str(out)]) == 2  # features of another network
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--backbone-weights" in err


def test_the_masker_weights_are_named_before_any_work_and_key_the_features(tiny, tmp_path, capsys):
    from v2c_drake.cnet.maskers import GNET_RGB_WEIGHTS

    data, encoder, _ = tiny
    capsys.readouterr()
    assert main(["train", "cnet", "--data", str(data), "--encoder", str(encoder), "--masker-weights",
                 str(tmp_path / "none.pt"), "--out", str(tmp_path / "c.pt"), "--epochs", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "none.pt" in err and not (tmp_path / "c.pt").exists()
    other = tmp_path / "gnet_rgb_other.pt"
    other.write_bytes(GNET_RGB_WEIGHTS.read_bytes() + b"\0")
    shipped = features.features_key(encoder, "gnet")
    assert features.features_key(encoder, "gnet", masker_weights=GNET_RGB_WEIGHTS) == shipped
    assert features.features_key(encoder, "gnet", masker_weights=other) != shipped
