"""The torch kit (v2c_drake.kit): recipe files, the learning-rate schedule, random
states, checkpoints and weights files; and the shipped recipes in configs/."""

import dataclasses
import math
import random

import numpy as np
import pytest
import torch

from v2c_drake.cnet.backbones import weights_digest
from v2c_drake.cnet.model import CaptionConfig, CNet, model_config
from v2c_drake.cnet.train import DEMOS, CaptionRecipe, EncoderRecipe
from v2c_drake.errors import InputError
from v2c_drake.gnet.model import GNet
from v2c_drake.gnet.train import GNetRecipe, EpochCounts, Stage, override
from v2c_drake.kit import checkpoints, devices, distributed, fit, optim, weights
from v2c_drake.kit.optim import OptimizerConfig, Schedule, ScheduleConfig
from v2c_drake.kit.recipes import load_recipe, recipe_dict, recipe_sha256, with_flags
from v2c_drake.paths import CONFIGS_DIR, SHIPPED_WEIGHTS, resolve

# ---------------------------------------------------------------------------------------------
# recipes


@pytest.mark.parametrize("name, schema, default", [
    ("gnet_rgbd", GNetRecipe, GNetRecipe()),
    ("frame_encoder", EncoderRecipe, EncoderRecipe()),
    ("cnet", CaptionRecipe, CaptionRecipe()),
    ("v2c", CaptionRecipe, CaptionRecipe(model=model_config("v2c"))),
    ("cnet_map", CaptionRecipe, CaptionRecipe(model=model_config("cnet_map"), data=DEMOS)),
])
def test_the_defaults_are_the_shipped_recipes(name, schema, default):
    assert load_recipe(CONFIGS_DIR / f"{name}.yaml", schema) == default


def test_gnet_rgb_recipe_is_the_rgbd_one_on_rgb_widened_for_the_demonstrations():
    rgb, rgbd = load_recipe(CONFIGS_DIR / "gnet_rgb.yaml", GNetRecipe), GNetRecipe()
    assert rgb.model == override(rgbd, input="rgb").model
    assert rgb.data == rgbd.data and rgb.init is None
    # GNet-RGB masks the demonstrations for CNet: it is also shown other table tops and smears
    assert rgb.train == dataclasses.replace(rgbd.train, table_augment=True, blur_augment=True)
    assert [(s.name, s.images, s.runs) for s in rgb.stages] == [("train", None, (EpochCounts(5, 4),))]
    assert [(s.name, s.images, s.runs) for s in rgbd.stages] == [("train", None, (EpochCounts(10, 4),)),
                                                                 ("fine_tune", None, (EpochCounts(8, 4),))]


@pytest.mark.parametrize("name, schema", [("gnet_rgbd", GNetRecipe), ("gnet_rgb", GNetRecipe)])
def test_shipped_gnet_weights_are_the_recipes_networks(name, schema):
    assert GNet.load(SHIPPED_WEIGHTS[name]).config == load_recipe(CONFIGS_DIR / f"{name}.yaml", schema).model


def test_shipped_gnet_rgb_was_made_by_its_recipe():
    saved = torch.load(SHIPPED_WEIGHTS["gnet_rgb"], weights_only=True)
    assert saved["recipe"] == recipe_dict(load_recipe(CONFIGS_DIR / "gnet_rgb.yaml", GNetRecipe))


@pytest.mark.parametrize("name", ["cnet", "v2c"])
def test_shipped_caption_weights_are_the_recipes_networks(name):
    recipe = load_recipe(CONFIGS_DIR / f"{name}.yaml", CaptionRecipe)
    # training records the sha256 of the frame encoder the model read: the recipe's, the shipped one
    assert resolve(recipe.encoder).resolve() == SHIPPED_WEIGHTS["frame_encoder"].resolve()
    expected = dataclasses.replace(recipe.model, backbone_sha256=weights_digest(SHIPPED_WEIGHTS["frame_encoder"]))
    assert CNet.load(SHIPPED_WEIGHTS[name]).config == expected


def test_shipped_encoder_is_the_recipes_network():
    from v2c_drake.cnet.encoder import FrameEncoder

    assert FrameEncoder.load(SHIPPED_WEIGHTS["frame_encoder"]).config == EncoderRecipe().model


@pytest.mark.parametrize("text, message", [
    ("train: {epochz: 3}", r"bad.yaml: train.epochz: unknown field; allowed: batch_size, optimizer"),
    ("train: {batch_size: ten}", r"bad.yaml: train.batch_size: expected an integer, got 'ten'"),
    ("train: {optimizer: {lr: 1e-3}}", r"train.optimizer.lr: expected a number \(YAML reads 1e-3 as text"),
    ("train: {optimizer: {name: adagrad}}", r"train.optimizer: name 'adagrad': allowed adam, sgd"),
    ("model: {resolution: [180]}", r"model.resolution: expected a list of 2, got \[180\]"),
    ("model: {split_by_category: 1}", r"model.split_by_category: expected true or false"),
    ("stages: [{name: a, runs: [{epochs: 0}]}]", r"stages\[0\].runs\[0\]: need epochs >= 1"),
    ("stages: 3", r"stages: expected a list, got 3"),
    ("- 1", r"bad.yaml: the file: expected a mapping of GNetRecipe's fields"),
    ("train: [unclosed", r"bad.yaml: not a YAML file"),
])
def test_bad_recipe_files_name_the_file_and_the_field(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as e:
        load_recipe(path, GNetRecipe)
    assert "\n" not in str(e.value)


def test_missing_recipe_file(tmp_path):
    with pytest.raises(InputError, match="nothing.yaml: no such recipe file"):
        load_recipe(tmp_path / "nothing.yaml", GNetRecipe)


def test_a_partial_recipe_keeps_the_defaults(tmp_path):
    path = tmp_path / "r.yaml"
    path.write_text("masker: ground_truth\nepochs: 2\nschedule: {shape: cosine, warmup: 3}\n")
    recipe = load_recipe(path, EncoderRecipe)
    assert recipe == dataclasses.replace(EncoderRecipe(), masker="ground_truth", epochs=2,
                                         schedule=ScheduleConfig("cosine", warmup=3))


def test_recipe_dict_and_sha256():
    d = recipe_dict(GNetRecipe())
    assert d["model"]["resolution"] == [180, 240] and d["train"]["optimizer"]["name"] == "adam"
    assert recipe_sha256(d) == recipe_sha256(recipe_dict(GNetRecipe())) != recipe_sha256(recipe_dict(
        override(GNetRecipe(), seed=1)))
    assert len(recipe_sha256(d)) == 64 and recipe_sha256(None) is None


def test_with_flags_replaces_only_the_flags_given():
    recipe = with_flags(CaptionRecipe(), epochs=3, seed=None, masker="ground_truth")
    assert (recipe.epochs, recipe.seed, recipe.masker) == (3, 0, "ground_truth")


def test_gnet_override():
    recipe = override(GNetRecipe(), input="rgb", epochs=1, optimizer="sgd", split_by_category=False)
    assert recipe.model.input == "rgb" and recipe.model.segnet.in_channels == 3
    assert not recipe.model.split_by_category
    assert recipe.train.optimizer == OptimizerConfig("sgd", lr=0.05, weight_decay=5e-4, momentum=0.9)
    # every stage's runs get the epoch count; runs then equal to the one before are dropped
    staged = dataclasses.replace(GNetRecipe(), stages=(Stage("a", (EpochCounts(5), EpochCounts(15))),
                                                       Stage("b", (EpochCounts(5, 4),)),
                                                       Stage("c", (EpochCounts(6, 3), EpochCounts(6, 5)))))
    assert [[(r.epochs, r.classifier_epochs) for r in s.runs] for s in override(staged, epochs=1).stages] == \
        [[(1, 0)], [(1, 4)], [(1, 3), (1, 5)]]
    assert [[(r.epochs, r.classifier_epochs) for r in s.runs] for s in recipe.stages] == [[(1, 4)], [(1, 4)]]
    assert override(GNetRecipe(), optimizer="adam") == GNetRecipe()  # the recipe's own Adam kept
    paper = override(GNetRecipe(), arch="paper").model.segnet
    assert (paper.widths, paper.convs_per_stage) == ((64, 128, 256, 512, 512), (2, 2, 3, 3, 3))
    assert (paper.in_channels, paper.num_classes) == (4, 18)
    assert override(GNetRecipe(), arch="slim") == GNetRecipe()  # the shipped widths
    # the flags' values are the command line's to check (tests/test_bad_inputs.py)


# ---------------------------------------------------------------------------------------------
# seeding and the device


def test_resolve_device():
    assert devices.resolve_device("cpu") == torch.device("cpu")
    assert devices.resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(InputError, match="allowed auto, cpu, cuda, cuda:N"):
        devices.resolve_device("gpu")
    with pytest.raises(InputError, match="CUDA GPU" if torch.cuda.is_available() else "no CUDA device here"):
        devices.resolve_device(f"cuda:{torch.cuda.device_count()}")


def test_a_single_process_takes_whole_batches_without_mixed_precision_on_the_cpu(monkeypatch):
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    proc = distributed.start_process("cpu")
    assert (proc.rank, proc.world_size, proc.main, proc.amp) == (0, 1, True, False)
    assert torch.equal(proc.share(torch.arange(5)), torch.arange(5))
    assert not proc.grad_scaler().is_enabled() and not torch.distributed.is_initialized()
    module = torch.nn.Linear(2, 2)
    assert proc.prepare(module) is module and proc.parallel(module) is module
    assert torch.equal(distributed.Process(rank=1, world_size=2).share(torch.arange(5)), torch.tensor([1, 3]))


def test_all_reduced_batch_norm_is_batch_norm_outside_training():
    from v2c_drake.gnet.model import GNetConfig

    net = GNet(GNetConfig(input="rgb")).eval()
    before = {k: v.clone() for k, v in net.state_dict().items()}
    x = torch.rand(1, 3, 180, 240)
    expected = net.segnet(x)
    synced = distributed.AllReducedBatchNorm.convert(net)
    assert isinstance(synced.segnet.encoder[0][0][1], distributed.AllReducedBatchNorm) and not synced.training
    after = synced.state_dict()
    assert after.keys() == before.keys() and all(torch.equal(before[k], after[k]) for k in before)
    assert torch.equal(synced.segnet(x), expected)


def test_random_states_round_trip_through_a_checkpoint_file(tmp_path):
    generator = devices.seed_everything(7)
    torch.rand(3), np.random.rand(), random.random(), torch.rand(2, generator=generator)
    state = checkpoints.rng_state(generator)
    torch.save(state, tmp_path / "rng.pt")
    draws = lambda: (torch.rand(4), np.random.rand(4), [random.random() for _ in range(4)],
                     torch.randperm(10, generator=generator))
    first = draws()
    devices.seed_everything(99)  # anything in between
    checkpoints.set_rng_state(torch.load(tmp_path / "rng.pt", weights_only=True), generator)
    again = draws()
    assert torch.equal(first[0], again[0]) and np.array_equal(first[1], again[1])
    assert first[2] == again[2] and torch.equal(first[3], again[3])


# ---------------------------------------------------------------------------------------------
# schedule


def test_cosine_schedule_warms_up_then_falls_to_zero():
    schedule = Schedule(ScheduleConfig("cosine", warmup=4), lr=0.1, steps_per_epoch=5, epochs=4)  # 20 steps
    rates = [schedule.at(e, s)[0] for e in range(4) for s in range(5)]
    assert rates[:4] == pytest.approx([0.025, 0.05, 0.075, 0.1])
    assert rates[4] == 0.1 and rates[-1] == pytest.approx(0.1 * 0.5 * (1 + math.cos(math.pi * 15 / 16)))
    assert all(a >= b for a, b in zip(rates[3:], rates[4:]))
    assert schedule.at(0, 0)[1] is None


def test_cosine_per_epoch_changes_once_an_epoch():
    schedule = Schedule(ScheduleConfig("cosine", per="epoch"), lr=2e-3, steps_per_epoch=7, epochs=20)
    assert schedule.at(0, 0) == schedule.at(0, 6) == (2e-3, None)
    assert schedule.at(10, 3)[0] == pytest.approx(1e-3)


@pytest.mark.parametrize("optimizer_name", ["adam", "sgd"])
def test_one_cycle_is_torchs_one_cycle_lr_step_for_step(optimizer_name):
    params = [torch.nn.Parameter(torch.zeros(2))]
    theirs = optim.make_optimizer(params, OptimizerConfig(optimizer_name, lr=3e-3))
    reference = torch.optim.lr_scheduler.OneCycleLR(theirs, 3e-3, total_steps=7 * 9)
    ours = optim.make_optimizer([torch.nn.Parameter(torch.zeros(2))], OptimizerConfig(optimizer_name, lr=3e-3))
    schedule = Schedule(ScheduleConfig("one_cycle"), lr=3e-3, steps_per_epoch=9, epochs=7)
    key = "betas" if optimizer_name == "adam" else "momentum"
    for epoch in range(7):
        for step in range(9):
            schedule.apply(ours, epoch, step)
            assert ours.param_groups[0]["lr"] == theirs.param_groups[0]["lr"]
            assert ours.param_groups[0][key] == theirs.param_groups[0][key]
            theirs.step()
            reference.step()


# ---------------------------------------------------------------------------------------------
# checkpoints and weights files


def _tiny_run():
    generator = devices.seed_everything(0)
    model = torch.nn.Linear(3, 2)
    return model, optim.make_optimizer(model.parameters(), OptimizerConfig()), generator


def test_checkpoint_round_trip_and_settings_check(tmp_path):
    model, optimizer, generator = _tiny_run()
    path = checkpoints.checkpoint_path(tmp_path / "w.pt")
    assert path.name == "w.pt.ckpt" and checkpoints.load_checkpoint(path, {}) is None
    settings = {"train": {"lr": 1e-3, "widths": (8, 16)}, "images": 4}
    recipe = {"epochs": 2}
    checkpoints.save_checkpoint(path, model=model, optimizer=optimizer, stage="joint", epoch=1, history=[{"epoch": 1}],
                             settings=settings, recipe=recipe, generator=generator)
    assert [p.name for p in tmp_path.iterdir()] == ["w.pt.ckpt"]  # atomic: no temp file left
    ckpt = checkpoints.load_checkpoint(path, settings)
    assert set(ckpt) == set(checkpoints.CHECKPOINT_KEYS) and ckpt["recipe_sha256"] == recipe_sha256(recipe)
    assert ckpt["scaler"] == {}  # no loss scaler on the CPU
    other, other_optimizer, other_generator = _tiny_run()
    checkpoints.restore(ckpt, other, other_optimizer, other_generator)
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), other.state_dict().values()))
    with pytest.raises(InputError, match=r"w.pt.ckpt: a checkpoint of a run with other settings "
                                         r"\(train.lr: 0.001 in the checkpoint, 0.002 now\); delete it"):
        checkpoints.load_checkpoint(path, {**settings, "train": {"lr": 2e-3, "widths": (8, 16)}})
    path.write_bytes(b"garbage")
    with pytest.raises(InputError, match="w.pt.ckpt: unreadable training checkpoint .*delete it"):
        checkpoints.load_checkpoint(path, settings)
    torch.save({"model": {}, "optimiser": {}}, path)  # an older trainer's keys
    with pytest.raises(InputError, match="not a training checkpoint of this version .*delete it"):
        checkpoints.load_checkpoint(path, settings)


def test_weights_file_round_trip_and_errors(tmp_path):
    net = CNet(model_config("v2c", hidden=16, word_embed=8))
    recipe = recipe_dict(CaptionRecipe(model=net.config))
    net.save(tmp_path / "sub" / "v2c.pt", recipe=recipe)
    saved = torch.load(tmp_path / "sub" / "v2c.pt", weights_only=True)
    assert sorted(saved) == ["config", "recipe", "recipe_sha256", "state_dict"]
    assert saved["recipe"] == recipe and saved["recipe_sha256"] == recipe_sha256(recipe)
    loaded = CNet.load(tmp_path / "sub" / "v2c.pt")
    assert loaded.config == net.config and not loaded.training
    build = lambda config: CNet(CaptionConfig(**config))
    torch.save({"config": dataclasses.asdict(net.config), "state_dict": net.state_dict()}, tmp_path / "old.pt")
    assert weights.load_weights(tmp_path / "old.pt", build, "caption-model", "HINT").config == net.config
    torch.save({"config": {**dataclasses.asdict(net.config), "hidden": 32}, "state_dict": net.state_dict()},
               tmp_path / "misfit.pt")
    torch.save({"config": {"colour": 1}, "state_dict": {}}, tmp_path / "alien.pt")
    torch.save([1, 2], tmp_path / "list.pt")
    (tmp_path / "garbage.pt").write_bytes(b"not a torch file")
    for name, message in [("none.pt", "no caption-model weights there"),
                          ("garbage.pt", "not a readable caption-model weights file"),
                          ("list.pt", "not a caption-model weights file .expected a dict"),
                          ("alien.pt", "its config is not a caption-model's"),
                          ("misfit.pt", "its weights do not fit its config")]:
        with pytest.raises(InputError, match=f"{name}: {message}.*; HINT$") as e:
            weights.load_weights(tmp_path / name, build, "caption-model", "HINT")
        assert "\n" not in str(e.value)


# ---------------------------------------------------------------------------------------------
# the loop


def toy_run(path, log=lambda _: None) -> fit.TrainingRun:
    return fit.start_run(path, {"toy": 1}, {"recipe": "toy"}, 0, lambda: torch.nn.Sequential(
        torch.nn.Linear(3, 8), torch.nn.Dropout(0.3), torch.nn.Linear(8, 1)), distributed.Process(), log)


def toy_fit(run: fit.TrainingRun, epochs=(2, 2)) -> list[dict]:
    """Phase "whole" trains the network, then phase "head" its last layer only; 10 items in
    batches of 4 (the last one of 2)."""
    x, y = torch.linspace(-1, 1, 30).reshape(10, 3), torch.arange(10.0).reshape(10, 1) / 10
    data = torch.utils.data.TensorDataset(x, y)

    def step(batch: fit.Batch) -> dict:
        inputs, targets = batch.data
        error = torch.nn.functional.mse_loss(run.model(inputs), targets, reduction="sum") / len(batch.indices)
        return {"loss": error, "half": error / 2}

    adam = OptimizerConfig("adam", lr=1e-2)
    fit.fit(run, fit.Phase("whole", epochs[0], 4, adam, ScheduleConfig("cosine")), data, step,
            lambda: {"val_score": 0.5}, progress=False)
    return fit.fit(run, fit.Phase("head", epochs[1], 4, adam, ScheduleConfig("cosine")), data, step,
                   trains=run.model[2], progress=False)


def test_fit_trains_its_phases_in_order_and_records_each_epoch(tmp_path):
    run = toy_run(tmp_path / "toy.ckpt")
    first = [p.detach().clone() for p in run.model[0].parameters()]
    history = toy_fit(run)
    assert [(h["phase"], h["epoch"], h["steps"]) for h in history] == [("whole", 1, 3), ("whole", 2, 3),
                                                                       ("head", 1, 3), ("head", 2, 3)]
    assert all(h["loss_half"] == pytest.approx(h["loss"] / 2) for h in history)
    assert [h.get("val_score") for h in history] == [0.5, 0.5, None, None]
    assert checkpoints.load_checkpoint(tmp_path / "toy.ckpt", {"toy": 1})["stage"] == "head"
    assert not torch.equal(first[0], run.model[0].weight)
    assert fit.describe(history[0], 2).startswith("whole epoch 1/2: loss ") and "(half " in fit.describe(history[0], 2)


def test_a_run_killed_in_either_phase_resumes_bit_exactly(tmp_path, kill_after_checkpoints):
    toy_fit(toy_run(tmp_path / "whole.ckpt"))
    saves = kill_after_checkpoints(1, 3)
    for _ in range(2):
        with pytest.raises(KeyboardInterrupt):
            toy_fit(toy_run(tmp_path / "killed.ckpt"))
    messages = []
    resumed = toy_run(tmp_path / "killed.ckpt", messages.append)
    toy_fit(resumed)
    assert saves == ["whole", "whole", "head", "head"]
    assert messages[0] == f"resuming {tmp_path / 'killed.ckpt'} in phase head after epoch 1"
    assert len(messages) == 2 and messages[1].startswith("head epoch 2/2: loss ")  # and its one epoch
    whole = toy_run(tmp_path / "whole.ckpt")
    toy_fit(whole)  # nothing left to train: the weights of the uninterrupted run's checkpoint
    assert all(torch.equal(a, b) for a, b in zip(whole.model.state_dict().values(),
                                                 resumed.model.state_dict().values()))
    with pytest.raises(InputError, match="its head phase has begun, so its 2 whole epochs cannot grow to 3"):
        toy_fit(toy_run(tmp_path / "whole.ckpt"), epochs=(3, 2))
