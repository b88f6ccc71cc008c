"""Training (v2c_drake.gnet.train) and evaluation (v2c_drake.apps.gnet_eval) of GNet on a
tiny synthetic set: the loss falls, a run resumes from its checkpoint (bit-exactly after a kill),
DataLoader workers read the same batches, the paper's SegNet trains, recipes run their stages
and `v2c train gnet --config` reads them (the shipped one runs on a tiny set), eval writes its
keys."""

import dataclasses
import json
import math

import pytest
import torch

from v2c_drake.apps.cli import main
from v2c_drake.apps.gnet_eval import evaluate
from v2c_drake.errors import InputError
from v2c_drake.gnet import augment
from v2c_drake.gnet import train as gnet_train
from v2c_drake.gnet.classifier import ClassifierConfig
from v2c_drake.gnet.grasp import visible_objects
from v2c_drake.gnet.model import GNet, GNetConfig
from v2c_drake.gnet.segnet import SEGNET_PAPER, SegNetConfig
from v2c_drake.gnet.train import (EpochCounts, GNetRecipe, GNetTrainConfig, Stage, kept_crops, override, stage_weights,
                                  train)
from v2c_drake.kit import fit
from v2c_drake.kit.checkpoints import checkpoint_path
from v2c_drake.kit.distributed import Process
from v2c_drake.kit.optim import ScheduleConfig
from v2c_drake.kit.recipes import load_recipe, recipe_dict, recipe_sha256
from v2c_drake.paths import CONFIGS_DIR
from v2c_drake.apps.gnet_data import generate_dataset

torch.set_num_threads(1)

TINY = GNetConfig(
    input="rgbd",
    segnet=SegNetConfig(in_channels=4, widths=(8, 16, 32), convs_per_stage=(1, 1, 1), num_classes=18),
    classifier=ClassifierConfig(input_size=32, widths=(8, 16, 16, 32, 32), hidden=(32, 32), dropout=0.0),
    resolution=(48, 64),
)
QUIET = dict(progress=False, log=lambda _: None)


def recipe(*runs: EpochCounts, init=None, **train) -> GNetRecipe:
    """A one-stage recipe of the tiny networks, a step every two images."""
    config = GNetTrainConfig(**{"batch_size": 2, "schedule": ScheduleConfig("cosine", warmup=1), "val_images": 2,
                                **train})
    return GNetRecipe(model=TINY, train=config, init=init, stages=(Stage("train", runs),))


def same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("gnet_train")
    generate_dataset(root, 4, seed=5, progress=False)
    return root


@pytest.fixture(scope="module")
def runs(data, tmp_path_factory):
    """A 4-epoch run, and the same run stopped after 2 epochs and then extended to 4."""
    out = tmp_path_factory.mktemp("weights")
    full = train(data, out / "full.pt", recipe(EpochCounts(4)), **QUIET)
    first = train(data, out / "part.pt", recipe(EpochCounts(2)), **QUIET)
    messages = []
    resumed = train(data, out / "part.pt", recipe(EpochCounts(4)), progress=False, log=messages.append)
    return out, full, first, resumed, messages


def test_training_lowers_the_loss(runs):
    _, full, *_ = runs
    assert [h["epoch"] for h in full] == [1, 2, 3, 4]
    assert full[-1]["loss"] < full[0]["loss"]
    assert full[-1]["loss_seg"] < full[0]["loss_seg"]
    assert 0.0 <= full[-1]["val_foreground_iou"] <= 1.0


def test_resume_continues_from_the_checkpoint(runs):
    out, _, first, resumed, messages = runs
    assert checkpoint_path(out / "part.pt").is_file()
    assert any("resuming" in m and "in phase joint after epoch 2" in m for m in messages)
    assert [h["epoch"] for h in resumed] == [1, 2, 3, 4]
    assert resumed[:2] == first  # the first two epochs were not run again
    assert GNet.load(out / "part.pt").config == TINY


@pytest.mark.parametrize("augment", [False, True])
def test_a_killed_run_resumes_bit_exactly(data, tmp_path, kill_after_checkpoints, augment):
    """Killed after the first joint epoch and again after the first classifier epoch, a run of
    2 + 2 epochs ends with the weights of one never interrupted, bit for bit."""
    dropout = dataclasses.replace(recipe(EpochCounts(2, 2), colour_augment=augment, table_augment=augment,
                                         blur_augment=augment), model=dataclasses.replace(
        TINY, classifier=dataclasses.replace(TINY.classifier, dropout=0.3)))  # the global RNG matters
    history = train(data, tmp_path / "whole.pt", dropout, **QUIET)
    saves = kill_after_checkpoints(1, 3)
    for _ in range(2):
        with pytest.raises(KeyboardInterrupt):
            train(data, tmp_path / "killed.pt", dropout, **QUIET)
    assert not (tmp_path / "killed.pt").exists()
    resumed = train(data, tmp_path / "killed.pt", dropout, **QUIET)
    assert saves == ["joint", "joint", "classifier", "classifier"]
    assert same_weights(GNet.load(tmp_path / "whole.pt"), GNet.load(tmp_path / "killed.pt"))
    drop_time = lambda h: [{k: v for k, v in r.items() if k != "seconds"} for r in h]
    assert drop_time(resumed) == drop_time(history)


def test_relight_scales_the_colour_channels_and_keeps_the_height_map():
    images = torch.full((2, 4, 3, 5), 0.5)
    gains = torch.tensor([[0.8, 1.0, 1.2], [2.5, 0.5, 1.0]])
    out = augment.relight(images, gains)
    assert torch.allclose(out[0, :3, 0, 0], torch.tensor([0.4, 0.5, 0.6]))
    assert torch.allclose(out[1, :3, 0, 0], torch.tensor([1.0, 0.25, 0.5]))  # clipped to 1
    assert torch.equal(out[:, 3], images[:, 3]) and torch.equal(images, torch.full((2, 4, 3, 5), 0.5))


def test_repaint_paints_the_background_only_and_keeps_its_shading():
    images = torch.rand(3, 4, 12, 16, generator=torch.Generator().manual_seed(1))
    seg_target = torch.zeros(3, 12, 16, dtype=torch.long)
    seg_target[:, 4:8, 5:11] = 3  # an object
    draws = augment.repaint_draws(3, torch.Generator().manual_seed(2))
    draws = dataclasses.replace(draws, used=torch.tensor([True, True, False]), stripes=torch.tensor([True, False, True]))
    out = augment.repaint(images, seg_target, draws)
    obj = seg_target == 3
    assert torch.equal(out[:, :, 4:8, 5:11], images[:, :, 4:8, 5:11]) and torch.equal(out[:, 3], images[:, 3])
    assert torch.equal(out[2], images[2])  # not drawn for repainting
    for i in (0, 1):
        assert not torch.allclose(out[i, :3][:, ~obj[i]], images[i, :3][:, ~obj[i]])
    # a shadow stays a shadow: background at half the (median) brightness is painted at half
    shadowed = torch.full((1, 3, 12, 16), 0.6)
    shadowed[:, :, :, :4] = 0.3
    first = draws.share(lambda t: t[:1])
    background = torch.zeros(1, 12, 16, dtype=torch.long)
    painted = augment.repaint(shadowed, background, first)
    plain = augment.repaint(torch.full((1, 3, 12, 16), 0.6), background, first)
    assert torch.allclose(painted[..., :4], 0.5 * plain[..., :4]) and torch.equal(painted[..., 4:], plain[..., 4:])


def test_blur_smears_the_colour_of_the_drawn_images_only():
    images = torch.zeros(3, 4, 15, 21)
    images[:, :3, 7, 10] = 1.0  # a bright dot
    images[:, 3] = torch.rand(3, 15, 21, generator=torch.Generator().manual_seed(0))
    draws = augment.BlurDraws(used=torch.tensor([True, True, False]), length=torch.tensor([4.0, 4.0, 4.0]),
                              angle=torch.tensor([0.0, torch.pi / 2, 0.0]))
    out = augment.blur(images, draws)
    assert torch.equal(out[2], images[2]) and torch.equal(out[:, 3], images[:, 3])
    assert torch.allclose(out[:2, :3].sum((2, 3)), torch.ones(2, 3))  # nothing lost or added
    along_rows = (out[0, 0] > 1e-6).nonzero()  # a horizontal smear over 4 pixels: one row, five columns
    assert set(along_rows[:, 0].tolist()) == {7} and set(along_rows[:, 1].tolist()) == set(range(8, 13))
    along_columns = (out[1, 0] > 1e-6).nonzero()  # cos(pi / 2) is not quite 0
    assert set(along_columns[:, 1].tolist()) == {10} and set(along_columns[:, 0].tolist()) == set(range(5, 10))
    flat = torch.full((1, 3, 6, 6), 0.4)  # an even image stays even, to its borders
    assert torch.allclose(augment.blur(flat, draws.share(lambda t: t[:1])), flat)


@pytest.mark.parametrize("augmentation", ["colour_augment", "table_augment", "blur_augment"])
def test_augmented_training_differs_and_is_reproducible(data, tmp_path, runs, augmentation):
    _, full, *_ = runs
    augmented = recipe(EpochCounts(4, 1), **{augmentation: True})
    first = train(data, tmp_path / "a.pt", augmented, **QUIET)
    train(data, tmp_path / "b.pt", augmented, **QUIET)
    assert same_weights(GNet.load(tmp_path / "a.pt"), GNet.load(tmp_path / "b.pt"))
    assert first[3]["loss"] != full[3]["loss"]  # the same run without it: other images


def test_loader_workers_read_the_same_batches(data, tmp_path):
    few_crops = recipe(EpochCounts(2), max_crops=3)  # the crops kept are drawn too
    train(data, tmp_path / "here.pt", few_crops, **QUIET)
    train(data, tmp_path / "workers.pt", few_crops, loader_workers=2, **QUIET)
    assert same_weights(GNet.load(tmp_path / "here.pt"), GNet.load(tmp_path / "workers.pt"))


def test_processes_keep_the_crops_one_process_keeps():
    """Each of two processes holds every other image's crops; together they keep the crops one
    process keeps, each once."""
    counts = torch.tensor([2, 0, 3, 1, 4])
    first = (counts.cumsum(0) - counts).tolist()
    draw = lambda proc: kept_crops(counts, proc, 5, torch.Generator().manual_seed(3))
    single, total = draw(Process())
    kept = []
    for rank in range(2):
        local, n = draw(Process(rank=rank, world_size=2))
        assert n == total == 5
        held = [first[i] + c for i in range(rank, len(counts), 2) for c in range(counts[i])]  # global positions
        kept += [held[j] for j in local.tolist()]
    assert sorted(kept) == sorted(single.tolist()) and len(set(kept)) == 5
    assert draw(Process())[0] is not None and kept_crops(counts, Process(), 10, torch.Generator()) == (None, 10)


def test_the_paper_segnet_trains_a_step(data, tmp_path):
    paper = override(recipe(EpochCounts(1)), arch="paper")
    assert (paper.model.segnet.widths, paper.model.segnet.convs_per_stage) == (SEGNET_PAPER.widths,
                                                                               SEGNET_PAPER.convs_per_stage)
    network = dataclasses.replace(paper.model, resolution=(32, 32))  # 2**5 pixels a side: five poolings
    images = gnet_train.GNetDataset(data, network, "train")
    run = fit.start_run(tmp_path / "paper.ckpt", {}, {}, 0, lambda: GNet(network), Process(), log=lambda _: None)
    assert sum(p.numel() for p in run.model.segnet.parameters()) > 20e6
    before = [p.detach().clone() for p in run.model.segnet.parameters()]
    config = dataclasses.replace(paper.train, batch_size=len(images))
    one_step = fit.Phase("joint", 1, config.batch_size, config.optimizer, config.schedule)
    history = fit.fit(run, one_step, images, gnet_train.joint_step(run, len(images), config),
                      collate=gnet_train.collate, progress=False)
    assert history[0]["steps"] == 1 and math.isfinite(history[0]["loss"])
    assert not all(torch.equal(a, b) for a, b in zip(before, run.model.segnet.parameters()))


def test_a_checkpoint_of_other_settings_is_refused(runs, data):
    out = runs[0]
    with pytest.raises(InputError, match=r"full.pt.ckpt: a checkpoint of a run with other settings "
                                         r"\(train.seed: 0 in the checkpoint, 1 now\); delete it"):
        train(data, out / "full.pt", recipe(EpochCounts(4), seed=1), **QUIET)


def test_weights_and_checkpoints_record_the_recipe(runs):
    out = runs[0]
    expected = recipe_dict(recipe(EpochCounts(4)))
    for path in (out / "full.pt", checkpoint_path(out / "full.pt")):
        saved = torch.load(path, weights_only=True)
        assert saved["recipe"] == expected and saved["recipe_sha256"] == recipe_sha256(expected)


def test_eval_writes_the_metrics(runs, data, tmp_path, capsys):
    out = runs[0]
    metrics = tmp_path / "m.json"
    assert main(["eval", "gnet", "--data", str(data), "--weights", str(out / "full.pt"),
                 "--split", "all", "--json", str(metrics), "--device", "cpu"]) == 0
    result = json.loads(metrics.read_text())
    assert {"foreground_iou", "class_accuracy", "rectangle_accuracy", "per_category"} <= set(result)
    assert 0.0 <= result["foreground_iou"] <= 1.0 and result["images"] == 4
    assert "foreground IoU" in capsys.readouterr().out
    assert result == evaluate(GNet.load(out / "full.pt"), data, "all", progress=False)
    for name, c in result["per_category"].items():  # every misread found object, by the label it got
        assert name not in c["read_as"] and all(n > 0 for n in c["read_as"].values())
        correct = round(c["class_accuracy"] * c["found"]) if c["found"] else 0
        assert sum(c["read_as"].values()) == c["found"] - correct


def test_symmetric_objects_accept_equivalent_closing_directions():
    from v2c_drake.apps.gnet_eval import truth_matches
    from v2c_drake.gnet.grasp import Grasp

    block = Grasp(100, 100, 0.2, 30, 29)  # square, fills its rectangle
    disk = Grasp(100, 100, 0.2, 40, 40)  # round: fills ~79%
    stick = Grasp(100, 100, 0.2, 40, 20)
    turned = lambda g, a, **kw: Grasp(g.x, g.y, g.theta + a, kw.get("w", g.width), kw.get("h", g.height))
    assert truth_matches(turned(block, math.pi / 2), block, pixels=870)
    assert not truth_matches(turned(block, math.pi / 2), block, pixels=870, symmetric=False)
    assert not truth_matches(turned(block, math.pi / 4), block, pixels=870)
    assert truth_matches(turned(disk, math.pi / 4), disk, pixels=1257)
    assert not truth_matches(turned(stick, math.pi / 2), stick, pixels=800)
    assert not truth_matches(Grasp(160, 100, 0.2, 30, 29), block, pixels=870)  # elsewhere


def test_classifier_stage_tunes_only_the_classifier_and_resumes(runs, data, tmp_path):
    out = runs[0]
    for suffix in ("", ".ckpt"):  # a copy of the finished 4-epoch run
        (tmp_path / f"stage.pt{suffix}").write_bytes((out / f"full.pt{suffix}").read_bytes())
    before = GNet.load(tmp_path / "stage.pt")
    history = train(data, tmp_path / "stage.pt", recipe(EpochCounts(4, 2)), **QUIET)
    assert [(h["phase"], h["epoch"]) for h in history] == [("joint", 1), ("joint", 2), ("joint", 3), ("joint", 4),
                                                          ("classifier", 1), ("classifier", 2)]
    assert all(0.0 <= h["crop_accuracy"] <= 1.0 for h in history[4:])
    after = GNet.load(tmp_path / "stage.pt")
    assert same_weights(before.segnet, after.segnet) and not same_weights(before.classifier, after.classifier)
    messages = []
    again = train(data, tmp_path / "stage.pt", recipe(EpochCounts(4, 2)), progress=False, log=messages.append)
    assert again == history and any("in phase classifier after epoch 2" in m for m in messages)
    with pytest.raises(InputError, match="its classifier phase has begun, so its 4 joint epochs cannot grow to 5"):
        train(data, tmp_path / "stage.pt", recipe(EpochCounts(5, 2)), **QUIET)


def test_cluster_crops_hold_every_visible_object(runs, data):
    from v2c_drake.data.gnet_dataset import Example, dataset_indices
    from v2c_drake.gnet.train import cluster_crops
    from v2c_drake.labels import CATEGORY_NAMES

    model = GNet.load(runs[0] / "full.pt")
    crops, labels = cluster_crops(model, data, "all", progress=False)
    truth = [o["category"] for i in dataset_indices(data, "all") for o in visible_objects(Example(data, i))]
    assert crops.dtype == torch.uint8 and crops.shape[1:] == (3, 32, 32) and len(crops) == len(labels)
    assert len(labels) >= len(truth)  # the ground-truth crops, and the clusters that match one
    names = [CATEGORY_NAMES[k] for k in labels.tolist()]
    assert all(names.count(c) >= truth.count(c) for c in set(truth))


def test_init_fine_tunes_from_given_weights(runs, data, tmp_path):
    out, full = runs[0], runs[1]
    messages = []
    history = train(data, tmp_path / "tuned.pt", recipe(EpochCounts(1), init=str(out / "full.pt")), progress=False,
                    log=messages.append)
    assert any("starting from the weights of" in m for m in messages)
    assert history[0]["loss"] < full[0]["loss"]  # below a random start's first epoch
    other = dataclasses.replace(recipe(EpochCounts(1), init=str(out / "full.pt")), model=GNetConfig(
        input="rgbd", segnet=dataclasses.replace(TINY.segnet, widths=(8, 16, 16)), classifier=TINY.classifier,
        resolution=TINY.resolution))
    with pytest.raises(InputError, match="differs"):
        train(data, tmp_path / "other.pt", other, **QUIET)


def test_stages_start_from_the_stage_before(data, tmp_path):
    two = dataclasses.replace(recipe(EpochCounts(1)), stages=(Stage("first", (EpochCounts(1),), images=3),
                                                            Stage("second", (EpochCounts(1, 1),))))
    messages = []
    train(data, tmp_path / "g.pt", two, progress=False, log=messages.append)
    first = stage_weights(tmp_path / "g.pt", "first")
    assert first == tmp_path / "g.first.pt" and first.is_file() and (tmp_path / "g.pt").is_file()
    assert any(f"starting from the weights of {first}" in m for m in messages)
    assert torch.load(checkpoint_path(first), weights_only=True)["settings"]["images"] < 4
    messages.clear()
    train(data, tmp_path / "g.pt", two, progress=False, log=messages.append)  # all done: nothing to train
    assert not any(m.startswith(("epoch", "classifier epoch")) for m in messages)


@pytest.mark.parametrize("content", [b"PK\x03\x04 truncated", b"cos\nsystem\n(S'touch pwned'\ntR."],
                         ids=["truncated", "code-carrying pickle"])
def test_a_later_stage_s_bad_checkpoint_is_refused_before_any_stage_trains(data, tmp_path, content, capsys):
    two = dataclasses.replace(recipe(EpochCounts(1)), stages=(Stage("first", (EpochCounts(1),)),
                                                            Stage("second", (EpochCounts(1, 1),))))
    out = tmp_path / "g.pt"
    checkpoint_path(out).write_bytes(content)
    with pytest.raises(InputError, match=r"g\.pt\.ckpt: unreadable training checkpoint"):
        train(data, out, two, **QUIET)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.pt.ckpt"]  # the first stage never ran
    assert not (tmp_path / "pwned").exists()


def _write_tiny_recipe(path, **changes) -> None:
    """configs/gnet_rgbd.yaml with the tiny networks, one short stage, and ``changes`` (dotted
    keys)."""
    import yaml

    text = yaml.safe_load((CONFIGS_DIR / "gnet_rgbd.yaml").read_text())
    text["model"] = recipe_dict(recipe(EpochCounts(1)))["model"]
    text["train"].update(batch_size=2, val_images=2)
    text["stages"] = [{"name": "train", "runs": [{"epochs": 3, "classifier_epochs": 0}]}]
    for key, value in changes.items():
        *parents, last = key.split(".")
        node = text
        for p in parents:
            node = node[p]
        node[last] = value
    path.write_text(yaml.safe_dump(text))


def test_train_gnet_reads_the_recipe_and_flags_override_it(data, tmp_path, capsys):
    config, out = tmp_path / "tiny.yaml", tmp_path / "cli.pt"
    _write_tiny_recipe(config)
    assert main(["train", "gnet", "--config", str(config), "--data", str(data), "--out", str(out),
                 "--epochs", "1", "--seed", "3", "--optimizer", "sgd"]) == 0
    assert f"Saved GNet-RGBD to {out} after 1 epochs" in capsys.readouterr().out
    saved = torch.load(out, weights_only=True)
    assert saved["recipe"]["stages"][0]["runs"] == [{"epochs": 1, "classifier_epochs": 0}]
    assert saved["recipe"]["train"]["seed"] == 3 and saved["recipe"]["train"]["batch_size"] == 2
    assert saved["recipe"]["train"]["optimizer"] == {"name": "sgd", "lr": 0.05, "weight_decay": 5e-4, "momentum": 0.9}
    assert saved["recipe_sha256"] == recipe_sha256(saved["recipe"])
    assert GNet.load(out).config == TINY


def test_train_gnet_runs_the_shipped_recipe(data, tmp_path, capsys):
    out = tmp_path / "w.pt"
    assert main(["train", "gnet", "--config", "configs/gnet_rgbd.yaml", "--data", str(data), "--out", str(out),
                 "--epochs", "1"]) == 0
    printed = capsys.readouterr().out
    assert "stage 2/2 (fine_tune)" in printed and f"Saved GNet-RGBD to {out} after 1 epochs + 4 classifier" in printed
    shipped = override(load_recipe(CONFIGS_DIR / "gnet_rgbd.yaml", GNetRecipe), epochs=1)
    saved = torch.load(out, weights_only=True)
    assert saved["recipe"] == recipe_dict(shipped) and saved["recipe_sha256"] == recipe_sha256(recipe_dict(shipped))
    assert saved["recipe"]["train"]["colour_augment"]
    for stage, weights in (("train", stage_weights(out, "train")), ("fine_tune", out)):
        assert torch.load(checkpoint_path(weights), weights_only=True)["settings"]["stage"] == stage
        assert GNet.load(weights).config == shipped.model


@pytest.mark.parametrize("change, message", [
    ({"train.epochs": 3}, "bad.yaml: train.epochs: unknown field"),
    ({"train.optimizer.lr": "fast"}, "bad.yaml: train.optimizer.lr: expected a number, got 'fast'"),
    ({"model.input": "depth"}, "bad.yaml: model: input 'depth' must be one of"),
])
def test_a_bad_recipe_is_one_line_and_exit_2(data, tmp_path, capsys, change, message):
    config = tmp_path / "bad.yaml"
    _write_tiny_recipe(config, **change)
    assert main(["train", "gnet", "--config", str(config), "--data", str(data), "--out", str(tmp_path / "o.pt")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not (tmp_path / "o.pt").exists()


def test_the_command_line_offers_the_trainer_s_choices():
    from v2c_drake.apps.gnet_commands import GNET_ARCHS, GNET_INPUTS, GNET_OPTIMIZERS
    from v2c_drake.gnet.train import ARCHS, INPUT_CHANNELS, OPTIMIZER_DEFAULTS

    assert (GNET_INPUTS, GNET_ARCHS, GNET_OPTIMIZERS) == (tuple(INPUT_CHANNELS), tuple(ARCHS),
                                                          tuple(OPTIMIZER_DEFAULTS))
