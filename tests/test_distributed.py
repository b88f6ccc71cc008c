"""Training under torchrun (DistributedDataParallel, gloo on the CPU): two processes end with the
weights of one process trained on the same global batches (to float rounding: they sum in
another order), only the main process writes and prints, and a checkpoint two processes wrote
resumes in one.

Each torchrun command starts two processes of `python -m v2c_drake` (about 10 s here); the
networks are tiny and the optimiser is plain SGD at a small rate, where a run's weights follow
its gradients' rounding smoothly (Adam's normalised steps can turn a rounding difference in a
near-zero gradient into a whole step)."""

import dataclasses
import os
import subprocess
import sys

import pytest
import torch
import yaml

from v2c_drake.cnet import train as cnet_train
from v2c_drake.gnet import train as gnet_train
from v2c_drake.gnet.classifier import ClassifierConfig
from v2c_drake.gnet.model import GNetConfig
from v2c_drake.gnet.segnet import SegNetConfig
from v2c_drake.kit.optim import OptimizerConfig, ScheduleConfig
from v2c_drake.kit.recipes import recipe_dict
from v2c_drake.apps.demo_data import generate_demos
from v2c_drake.apps.gnet_data import generate_dataset

torch.set_num_threads(1)

SGD = OptimizerConfig("sgd", lr=0.01, weight_decay=0.0, momentum=0.9)


def launch(*target: str, cwd) -> subprocess.CompletedProcess:
    """`torchrun --standalone --nproc_per_node 2 TARGET` (a script, or -m and a module with its
    arguments), run to its end."""
    return subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                           *target], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=300)


def torchrun(*argv: str, cwd) -> str:
    """`torchrun --standalone --nproc_per_node 2 -m v2c_drake ARGV --device cpu`; its stdout."""
    done = launch("-m", "v2c_drake", *argv, "--device", "cpu", cwd=cwd)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def assert_close(a: str, b: str, atol: float) -> None:
    """The weights files ``a`` and ``b`` hold the same weights to ``atol``."""
    sa, sb = (torch.load(path, weights_only=True)["state_dict"] for path in (a, b))
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.allclose(sa[k].double(), sb[k].double(), rtol=0, atol=atol), k


def write_recipe(path, recipe) -> None:
    path.write_text(yaml.safe_dump(recipe_dict(recipe)))


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """Six demo clips (four train, so a batch of 3 splits 2 + 1 and then 1 + 0) and a frame
    encoder."""
    root = tmp_path_factory.mktemp("demos")
    generate_demos(root / "data", 6, 69, progress=False)  # clips 0, 2, 4 and 5 train
    cnet_train.train_encoder(root / "data", root / "encoder.pt",
                             cnet_train.EncoderRecipe(epochs=1, masker="ground_truth"), progress=False)
    return root


LEAVE_AFTER_A_STEP = """
import os, torch
from v2c_drake.kit.distributed import start_process

def gloo_threads():
    return sum(open(f"/proc/self/task/{t}/comm").read().startswith("pt_gloo") for t in os.listdir("/proc/self/task"))

def train_a_step(proc):
    model = proc.prepare(torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.BatchNorm1d(4)))
    optimizer = torch.optim.SGD(model.parameters(), lr=0.1)
    proc.step(proc.parallel(model)(torch.randn(4, 3)).sum(), optimizer, proc.grad_scaler())
    proc.barrier()

train_a_step(start_process("cpu"))
before = gloo_threads()
torch.distributed.destroy_process_group()  # as start_process has it done at exit
print(f"gloo worker threads {before} -> {gloo_threads()}")
"""


def test_leaving_the_process_group_joins_its_worker_threads(tmp_path):
    """After a DistributedDataParallel step through all-reduced batch norm and a barrier,
    destroying the group (at exit) frees it, so no gloo worker thread is left to free a
    collective (some hold Python objects) once Python is shutting down, which would abort the
    process ("terminate called without an active exception") after its work was done."""
    (tmp_path / "leave.py").write_text(LEAVE_AFTER_A_STEP)
    done = launch("leave.py", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.count("gloo worker threads 2 -> 0") == 2, done.stdout


def test_two_processes_train_cnet_as_one_and_one_resumes_them(demos, tmp_path):
    recipe = cnet_train.CaptionRecipe(encoder=str(demos / "encoder.pt"), masker="ground_truth", epochs=2,
                                      batch_size=3, optimizer=dataclasses.replace(SGD, lr=0.1))
    recipe = dataclasses.replace(recipe, model=dataclasses.replace(recipe.model, dropout=0.0))
    write_recipe(tmp_path / "cnet.yaml", recipe)
    cnet_train.train_caption_model(demos / "data", tmp_path / "one.pt", recipe, progress=False)
    out = torchrun("train", "cnet", "--config", str(tmp_path / "cnet.yaml"), "--data", str(demos / "data"),
                   "--out", str(tmp_path / "two.pt"), cwd=tmp_path)
    assert out.count("cnet: 4 training clips, 2 epochs") == 1  # printed by the main process only
    assert_close(tmp_path / "one.pt", tmp_path / "two.pt", atol=1e-6)
    longer = dataclasses.replace(recipe, epochs=3)  # each run resumed, in one process, to a third epoch
    for name in ("one.pt", "two.pt"):
        cnet_train.train_caption_model(demos / "data", tmp_path / name, longer, progress=False)
    assert_close(tmp_path / "one.pt", tmp_path / "two.pt", atol=1e-6)


def test_two_processes_train_gnet_as_one(tmp_path_factory, tmp_path):
    data = tmp_path_factory.mktemp("gnet")
    generate_dataset(data, 4, seed=5, progress=False)
    tiny = GNetConfig(
        input="rgbd",
        segnet=SegNetConfig(in_channels=4, widths=(8, 16, 32), convs_per_stage=(1, 1, 1), num_classes=18),
        classifier=ClassifierConfig(input_size=32, widths=(8, 16, 16, 32, 32), hidden=(32, 32), dropout=0.0),
        resolution=(48, 64))
    # three training images: a step of 2 + 1 images, at most 5 of their crops drawn across both
    config = gnet_train.GNetTrainConfig(batch_size=3, optimizer=SGD, schedule=ScheduleConfig("cosine"), max_crops=5,
                                    val_images=2, classifier=gnet_train.ClassifierStageConfig(
                                        optimizer=SGD, batch_size=5))
    recipe = gnet_train.GNetRecipe(model=tiny, train=config,
                                   stages=(gnet_train.Stage("train", (gnet_train.EpochCounts(2, 1),)),))
    write_recipe(tmp_path / "gnet.yaml", recipe)
    gnet_train.train(data, tmp_path / "one" / "g.pt", recipe, progress=False, log=lambda _: None)
    out = torchrun("train", "gnet", "--config", str(tmp_path / "gnet.yaml"), "--data", str(data),
                   "--out", str(tmp_path / "two" / "g.pt"), cwd=tmp_path)
    assert out.count("Saved GNet-RGBD") == 1
    assert sorted(p.name for p in (tmp_path / "two").iterdir()) == ["g.pt", "g.pt.ckpt"]
    # batch norm over a few images is touchy: one process on 1 or 2 threads differs by 3e-6 here
    assert_close(tmp_path / "one" / "g.pt", tmp_path / "two" / "g.pt", atol=1e-5)


# tiny detectors (test_detectors_integration's sizes), trained by plain SGD
DETECTOR_MODELS = {
    "grconvnet": {"channels": 4, "residual_blocks": 1, "resolution": [45, 60]},
    "multimodal": {"crop_size": 32, "stem": 8, "widths": [8, 8, 8, 8], "blocks": [1, 1, 1, 1], "hidden": [16]},
    "hybrid": {"widths": [8, 8, 8, 8, 8], "head_width": 8, "resolution": [90, 120]},
    "multiobject": {"stem": 8, "widths": [4, 4, 8], "head_width": 8, "rpn_width": 8, "resolution": [90, 120],
                    "proposals_train": 16, "proposals_test": 16, "rois_per_image": 16, "rpn_pre_nms": 100},
}


@pytest.fixture(scope="module")
def detector_data(tmp_path_factory):
    """Seven GNet images: 1-4 train (a batch of 3 splits 2 + 1, then the last image alone
    leaves the second process an empty share), 6 val."""
    data = tmp_path_factory.mktemp("detector_data")
    generate_dataset(data, 7, seed=5, progress=False)
    return data


@pytest.mark.parametrize("detector", list(DETECTOR_MODELS))
def test_two_processes_train_a_detector_as_one(detector, detector_data, tmp_path):
    from v2c_drake.detectors import train as detector_train

    recipe = detector_train.RECIPES[detector]()
    model = dataclasses.replace(recipe.model, **{k: tuple(v) if isinstance(v, list) else v
                                                 for k, v in DETECTOR_MODELS[detector].items()})
    batch = 12 if detector == "multimodal" else 3  # Multi-Modal's examples are crops, several an image
    train = dataclasses.replace(recipe.train, epochs=2, batch_size=batch, optimizer=SGD,
                                schedule=ScheduleConfig("cosine"), val_images=1)
    recipe = dataclasses.replace(recipe, model=model, train=train)
    write_recipe(tmp_path / f"{detector}.yaml", recipe)
    detector_train.train(detector, detector_data, tmp_path / "one.pt", recipe, progress=False, log=lambda _: None)
    out = torchrun("train", "detector", "--detector", detector, "--config", str(tmp_path / f"{detector}.yaml"),
                   "--data", str(detector_data), "--out", str(tmp_path / "two.pt"), cwd=tmp_path)
    assert out.count("Saved") == 1  # printed by the main process only
    assert_close(tmp_path / "one.pt", tmp_path / "two.pt", atol=1e-5)


def test_under_torchrun_a_bad_input_is_said_once(tmp_path):
    done = launch("-m", "v2c_drake", "train", "gnet", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "g.pt"),
                  "--device", "cpu", cwd=tmp_path)
    assert done.returncode != 0
    assert done.stderr.count("v2c train: error:") == 1, done.stderr[-2000:]
