"""Every network family trains through kit.fit to the weights the trainers made before it (their
own epoch loops, at faca25b): the same tiny runs, on the same tiny sets, end with weights whose
tensors hash alike, bit for bit. The hashes were recorded on this project's machine (one torch
thread, CPU capability AVX512); on a CPU of another capability (other float kernels) the weights'
sums of magnitudes are compared to 0.1% instead."""

import dataclasses
import hashlib

import pytest
import torch

from v2c_drake.apps.demo_data import generate_demos
from v2c_drake.apps.gnet_data import generate_dataset
from v2c_drake.cnet import train as cnet_train
from v2c_drake.cnet.model import with_model
from v2c_drake.detectors import train as detector_train
from v2c_drake.gnet import train as gnet_train
from v2c_drake.gnet.classifier import ClassifierConfig
from v2c_drake.gnet.model import GNetConfig
from v2c_drake.gnet.segnet import SegNetConfig
from v2c_drake.kit.optim import OptimizerConfig, ScheduleConfig
from v2c_drake.kit.recipes import load_recipe
from v2c_drake.kit.weights import load_tensors

from test_detectors_integration import TINY_RECIPES

RECORDED_ON = "AVX512"
GOLDEN = {
    "gnet": {
        "sha256": "bae2e3476e2a5a35d0f3447305006b3e7b679950b2558674cc21ec93b36c8ba9",
        "abs_sum": 1831.937759796856
    },
    "frame_encoder": {
        "sha256": "dc5ec65ee4765997fc43702fead915beb293d5e4df109c1c0f5f383c42e525c7",
        "abs_sum": 6096.145634860305
    },
    "cnet": {
        "sha256": "046f7ac7cc04bc4bd99ca47a41f9afab92aed27ffa949697dbc9620014eb9c1d",
        "abs_sum": 94876.50739443798
    },
    "v2c": {
        "sha256": "dc6a970eba2fbe03f0990b48b7b30320d3930fa89c27e6f82cdf63823ad4548b",
        "abs_sum": 93669.25982603536
    },
    "grconvnet": {
        "sha256": "6c9a8ec31a47df4256c2893b99e2342c11f73b2f6babc2eabc80f94bb32fc271",
        "abs_sum": 671.3022031249784
    },
    "multimodal": {
        "sha256": "20392244ec0e4a48688d547c8bb233226423187a3643ee712596ebe4808388c0",
        "abs_sum": 3025.7208206032387
    },
    "hybrid": {
        "sha256": "ff141d06b9e685e9cda043abb5bfc795ebdd0ee285f2c92b253c7878d1dfaa0b",
        "abs_sum": 666.7308104104268
    },
    "multiobject": {
        "sha256": "f5471cbb268faeb8a67a6e41cf85ae1e7030dae6ef7f32a1cb2766f0b485e09a",
        "abs_sum": 1256.1842138459551
    }
}
QUIET = dict(progress=False, log=lambda _: None)


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as recorded
    root = tmp_path_factory.mktemp("fit_equivalence")
    generate_dataset(root / "gnet", 8, seed=5, progress=False)
    generate_demos(root / "demos", 4, 10, progress=False)
    yield root
    torch.set_num_threads(threads)


def check(path, name: str) -> None:
    state = load_tensors(path)["state_dict"]
    tensors = [state[k].detach().cpu().contiguous() for k in sorted(state)]
    if torch.backends.cpu.get_cpu_capability() == RECORDED_ON:
        assert hashlib.sha256(b"".join(t.numpy().tobytes() for t in tensors)).hexdigest() == GOLDEN[name]["sha256"]
    else:
        assert float(sum(t.double().abs().sum() for t in tensors)) == pytest.approx(GOLDEN[name]["abs_sum"], rel=1e-3)


def test_gnet(sets, tmp_path):
    """GNet over two stages, the second of two runs (the first extended), every augmentation and
    dropout: both phases, the stages' weights handed on, the resume of a run extended."""
    tiny = GNetConfig(input="rgbd", segnet=SegNetConfig(in_channels=4, widths=(8, 16, 32), convs_per_stage=(1, 1, 1),
                                                        num_classes=18),
                      classifier=ClassifierConfig(input_size=32, widths=(8, 16, 16, 32, 32), hidden=(32, 32),
                                                  dropout=0.3), resolution=(48, 64))
    train = gnet_train.GNetTrainConfig(batch_size=3, schedule=ScheduleConfig("cosine", warmup=1), val_images=2,
                                       colour_augment=True, table_augment=True, blur_augment=True, max_crops=4)
    counts = gnet_train.EpochCounts
    recipe = gnet_train.GNetRecipe(model=tiny, train=train, stages=(
        gnet_train.Stage("a", (counts(2, 1),)), gnet_train.Stage("b", (counts(1, 0), counts(2, 1)))))
    gnet_train.train(sets / "gnet", tmp_path / "gnet.pt", recipe, **QUIET)
    check(tmp_path / "gnet.pt", "gnet")


def test_frame_encoder_cnet_and_v2c(sets, tmp_path):
    encoder = tmp_path / "encoder.pt"
    cnet_train.train_encoder(sets / "demos", encoder, cnet_train.EncoderRecipe(epochs=2, masker="ground_truth",
                                                                              batch_size=7), **QUIET)
    check(encoder, "frame_encoder")
    for name in ("cnet", "v2c"):
        recipe = cnet_train.CaptionRecipe(encoder=str(encoder), masker="ground_truth", epochs=2, batch_size=2,
                                          optimizer=OptimizerConfig("adam", lr=3e-3, weight_decay=0.01))
        recipe = dataclasses.replace(recipe, model=with_model(recipe.model, name))
        cnet_train.train_caption_model(sets / "demos", tmp_path / f"{name}.pt", recipe, **QUIET)
        check(tmp_path / f"{name}.pt", name)


@pytest.mark.parametrize("name", list(TINY_RECIPES))
def test_detectors(sets, tmp_path, name):
    path = tmp_path / f"{name}.yaml"
    path.write_text(TINY_RECIPES[name].replace("epochs: 1", "epochs: 2"))
    detector_train.train(name, sets / "gnet", tmp_path / f"{name}.pt",
                         load_recipe(path, detector_train.RECIPES[name]), **QUIET)
    check(tmp_path / f"{name}.pt", name)
