"""The competing detectors wired in: `v2c train detector` (a step or two of each from a recipe on
a 4-image set, resumed bit-exactly), the oracle-localisation protocol on known masks,
`v2c eval detector`'s report, the LeafSystem in a diagram of the test scenario, the arm trials'
perception choice and the shipped recipes."""

import dataclasses
import importlib
import json
import math

import numpy as np
import pytest
import torch
from pydrake.systems.framework import DiagramBuilder

from systems.station import make_station, ur5_default_state
from v2c_drake.apps import cli
from v2c_drake.apps.detector_eval import detector_for, evaluate
from v2c_drake.apps.diagrams import add_grasp_detector
from v2c_drake.apps.gnet_eval import evaluate as gnet_evaluate
from v2c_drake.apps.grasp_trials import grasp_detector_for, run_grasp_trials
from v2c_drake.blocks import DETECTOR_BUILTINS, make_detector_block
from v2c_drake.detectors import DETECTORS, INPUTS, TITLES, load_detector
from v2c_drake.detectors import train as detector_train
from v2c_drake.detectors.localisation import centre_on_mask, instance_objects, localise, localised_grasps
from v2c_drake.detectors.multimodal import Crop, MultiModalConfig, MultiModalGrasp
from v2c_drake.errors import InputError
from v2c_drake.gnet.grasp import Grasp, visible_objects
from v2c_drake.gnet.model import GNet
from v2c_drake.kit.checkpoints import checkpoint_path
from v2c_drake.kit.recipes import load_recipe, recipe_dict, recipe_sha256
from v2c_drake.paths import CONFIGS_DIR, gnet_weights
from v2c_drake.scenario import DetectorGrasps

torch.set_num_threads(2)

QUIET = dict(progress=False, log=lambda _: None)

# Tiny networks (a step is a fraction of a second) for each detector, as recipe files: 2
# training images a step (Multi-Modal: 8 crops), no warm-up, 1 epoch unless a test says more.
TINY_RECIPES = {
    "grconvnet": """
model: {channels: 4, residual_blocks: 1, resolution: [45, 60]}
train: {epochs: 1, batch_size: 2, schedule: {warmup: 0}, val_images: 2}
""",
    "multimodal": """
model: {crop_size: 32, stem: 8, widths: [8, 8, 8, 8], blocks: [1, 1, 1, 1], hidden: [16]}
train: {epochs: 1, batch_size: 8, schedule: {warmup: 0}, val_images: 2}
""",
    "hybrid": """
model: {widths: [8, 8, 8, 8, 8], head_width: 8, resolution: [90, 120], score_threshold: 0.0, max_detections: 20}
train: {epochs: 1, batch_size: 2, schedule: {warmup: 0}, val_images: 2}
""",
    "multiobject": """
model: {stem: 8, widths: [4, 4, 8], head_width: 8, rpn_width: 8, resolution: [90, 120], proposals_train: 16,
        proposals_test: 16, rois_per_image: 16, rpn_pre_nms: 100}
train: {epochs: 1, batch_size: 2, schedule: {warmup: 0}, val_images: 2, clip: 10.0}
""",
}


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """The 4-image set (images 1 and 3 train, 0 and 2 test), made as a user makes one."""
    root = tmp_path_factory.mktemp("detector_data") / "gnet4"
    assert cli.main(f"data gnet --out {root} --images 4 --seed 0 --workers 1".split()) == 0
    return root


@pytest.fixture(scope="module")
def recipes(tmp_path_factory):
    """detector -> its tiny recipe file."""
    folder = tmp_path_factory.mktemp("recipes")
    paths = {}
    for name, text in TINY_RECIPES.items():
        paths[name] = folder / f"{name}.yaml"
        paths[name].write_text(text)
    return paths


def tiny(name, recipes, **train):
    recipe = load_recipe(recipes[name], detector_train.RECIPES[name])
    return dataclasses.replace(recipe, train=dataclasses.replace(recipe.train, **train))


@pytest.fixture(scope="module")
def trained(data, recipes, tmp_path_factory):
    """detector -> (weights file, history) after one epoch of its tiny recipe."""
    out = tmp_path_factory.mktemp("detector_weights")
    return {name: (out / f"{name}.pt", detector_train.train(name, data, out / f"{name}.pt", tiny(name, recipes),
                                                            **QUIET))
            for name in DETECTORS}


def same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


# ---------------------------------------------------------------------------------------------
# training


@pytest.mark.parametrize("name", DETECTORS)
def test_a_step_of_each_detector_writes_weights_that_record_the_recipe(name, trained, recipes, data):
    path, history = trained[name]
    (record,) = history
    crops = len(detector_train.examples(name, data, tiny(name, recipes).model, [1, 3]))
    assert record["epoch"] == 1 and record["steps"] == (math.ceil(crops / 8) if name == "multimodal" else 1)
    assert math.isfinite(record["loss"]) and math.isfinite(record["val_loss"])
    model = load_detector(name, path)
    assert type(model).__name__ == {"grconvnet": "GRConvNet", "multimodal": "MultiModalGrasp",
                                    "hybrid": "HybridGrasp", "multiobject": "MultiObjectGrasp"}[name]
    assert model.config == tiny(name, recipes).model and not model.training
    saved = torch.load(path, weights_only=True)
    assert saved["recipe"] == recipe_dict(tiny(name, recipes))
    assert saved["recipe_sha256"] == recipe_sha256(saved["recipe"])
    assert checkpoint_path(path).is_file()


@pytest.mark.parametrize("name", ["hybrid", "multimodal"])
def test_loader_workers_read_the_same_batches(name, data, recipes, tmp_path):
    """Examples read by two DataLoader workers train the weights one process reading them
    trains (without the cache, which rounds the examples to float16)."""
    recipe = tiny(name, recipes, cache=False)
    for workers in (0, 2):
        detector_train.train(name, data, tmp_path / f"{workers}.pt", recipe, loader_workers=workers, **QUIET)
    assert same_weights(load_detector(name, tmp_path / "0.pt"), load_detector(name, tmp_path / "2.pt"))


@pytest.mark.parametrize("name", DETECTORS)
def test_a_killed_run_resumes_bit_exactly(name, data, recipes, tmp_path, kill_after_checkpoints):
    """Killed after its first epoch and run again, a 2-epoch run ends with the weights and
    history of one never interrupted (the anchor detectors' minibatches come from the run's
    generator, so its state matters)."""
    recipe = tiny(name, recipes, epochs=2)
    history = detector_train.train(name, data, tmp_path / "whole.pt", recipe, **QUIET)
    kill_after_checkpoints(1)
    with pytest.raises(KeyboardInterrupt):
        detector_train.train(name, data, tmp_path / "killed.pt", recipe, **QUIET)
    assert not (tmp_path / "killed.pt").exists()
    messages = []
    resumed = detector_train.train(name, data, tmp_path / "killed.pt", recipe, progress=False, log=messages.append)
    assert any("resuming" in m and "after epoch 1" in m for m in messages)
    assert same_weights(load_detector(name, tmp_path / "whole.pt"), load_detector(name, tmp_path / "killed.pt"))
    drop_time = lambda h: [{k: v for k, v in r.items() if k != "seconds"} for r in h]
    assert drop_time(resumed) == drop_time(history)


def test_a_checkpoint_of_other_settings_is_refused(trained, data, recipes):
    path, _ = trained["hybrid"]
    with pytest.raises(InputError, match=r"hybrid.pt.ckpt: a checkpoint of a run with other settings "
                                         r"\(train.seed: 0 in the checkpoint, 1 now\); delete it"):
        detector_train.train("hybrid", data, path, tiny("hybrid", recipes, seed=1), **QUIET)


def test_train_detector_reads_the_recipe_and_flags_override_it(data, recipes, tmp_path, capsys):
    out = tmp_path / "hybrid.pt"
    assert cli.main(["train", "detector", "--detector", "hybrid", "--config", str(recipes["hybrid"]), "--data",
                     str(data), "--out", str(out), "--epochs", "2", "--seed", "3"]) == 0
    assert "Saved Hybrid Grasp to" in capsys.readouterr().out
    recipe = torch.load(out, weights_only=True)["recipe"]
    assert recipe["train"]["epochs"] == 2 and recipe["train"]["seed"] == 3
    assert recipe["model"]["widths"] == [8, 8, 8, 8, 8]  # the file's


def test_the_shipped_recipes_are_the_defaults_and_say_from_scratch():
    for name, schema in detector_train.RECIPES.items():
        path = CONFIGS_DIR / f"{name}.yaml"
        assert load_recipe(path, schema) == schema(), name
        assert "from scratch" in path.read_text(), name
    assert "from scratch" in detector_train.__doc__
    for name in DETECTORS:
        assert "from scratch" in importlib.import_module(f"v2c_drake.detectors.{name}").__doc__, name


# ---------------------------------------------------------------------------------------------
# the localisation protocol


def square_mask(x0, y0, x1, y1, size=(40, 60)):
    mask = np.zeros(size, bool)
    mask[y0:y1, x0:x1] = True
    return mask


def test_each_object_keeps_the_best_scored_rectangle_centred_on_its_mask():
    kiwi = square_mask(10, 10, 20, 20)
    lemon = square_mask(30, 5, 50, 15)
    grasps = [Grasp(5.0, 5.0, 0.0, 8, 4, score=0.99),       # on neither mask, the best of all
              Grasp(12.0, 14.0, 0.1, 8, 4, score=0.6),      # on the kiwi
              Grasp(19.4, 19.4, 0.2, 8, 4, score=0.8),      # on the kiwi: (19, 19) is its last pixel
              Grasp(20.0, 15.0, 0.3, 8, 4, score=0.95),     # just off the kiwi (column 20)
              Grasp(40.0, 10.0, 0.4, 8, 4, score=0.3)]      # on the lemon
    found = localise(grasps, [("kiwi", kiwi), ("orange", square_mask(0, 30, 5, 35)), ("lemon", lemon)])
    assert [(g.label, g.score, g.theta) for g in found] == [("kiwi", 0.8, 0.2), ("lemon", 0.3, 0.4)]
    assert centre_on_mask(Grasp(19.4, 19.4, 0, 1, 1), kiwi) and not centre_on_mask(Grasp(19.6, 12, 0, 1, 1), kiwi)
    assert not centre_on_mask(Grasp(-3.0, 12.0, 0, 1, 1), kiwi)  # outside the image
    assert localise(grasps, []) == []


class Fixed(torch.nn.Module):
    """A whole-image detector that always finds ``grasps``."""

    def __init__(self, grasps):
        super().__init__()
        self.grasps = grasps

    def detect(self, rgb, depth):
        return list(self.grasps)


def test_whole_image_detectors_are_localised_and_multimodal_crops_the_mask(monkeypatch):
    rgb = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    depth = np.full((120, 160), 0.85, np.float32)
    kiwi, empty = square_mask(40, 30, 70, 50, (120, 160)), np.zeros((120, 160), bool)
    grasps = [Grasp(55.0, 40.0, 0.3, 20, 10, score=0.7), Grasp(100.0, 90.0, 0.0, 20, 10, score=0.9)]
    assert localised_grasps(Fixed(grasps), rgb, depth, [("kiwi", kiwi)]) == [
        dataclasses.replace(grasps[0], label="kiwi")]
    torch.manual_seed(0)
    model = MultiModalGrasp(MultiModalConfig(crop_size=32, stem=8, widths=(8, 8), blocks=(1, 1), hidden=(8,)))
    masks = []
    detect = model.detect
    monkeypatch.setattr(model, "detect", lambda rgb, depth, mask: masks.append(mask) or detect(rgb, depth, mask))
    (grasp,) = localised_grasps(model, rgb, depth, [("kiwi", kiwi), ("lemon", empty)])  # no crop of nothing
    assert len(masks) == 1 and (masks[0] == kiwi).all()  # Multi-Modal's crop is the mask's ...
    assert grasp == dataclasses.replace(detect(rgb, depth, kiwi)[0], label="kiwi")
    crop = Crop.around(kiwi, model.config)
    assert (crop.x, crop.y, crop.side) == (54.5, 39.5, 48.0)  # ... around its box, at least min_side_px


def test_instance_objects_are_the_visible_ones_of_the_categories():
    labels = np.zeros((10, 10), np.int16)
    labels[1:4, 1:4] = 7  # 9 pixels
    labels[6, 6] = 9      # 1 pixel
    labels[8, 8] = 3      # not an object
    objects = instance_objects(labels, {7: "kiwi", 9: "lemon", 11: "plate"})
    assert [c for c, _ in objects] == ["kiwi", "lemon"] and objects[0][1].sum() == 9
    assert [c for c, _ in instance_objects(labels, {7: "kiwi", 9: "lemon"}, min_pixels=2)] == ["kiwi"]


# ---------------------------------------------------------------------------------------------
# evaluation


@pytest.mark.parametrize("name", DETECTORS)
def test_eval_detector_writes_the_report(name, trained, data, tmp_path, capsys):
    path, _ = trained[name]
    out = tmp_path / "eval.json"
    assert cli.main(["eval", "detector", "--detector", name, "--data", str(data), "--weights", str(path),
                     "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert {"rectangle_accuracy", "rectangle_accuracy_strict", "per_category", "ms_per_image"} <= set(report)
    assert report["detector"] == name and report["localisation"] == "oracle instance masks"
    assert report["images"] == 2 and report["objects"] > 0 and report["ms_per_image"] > 0
    assert report["predictions"] <= report["objects"]  # at most one grasp an object
    assert 0 <= report["rectangle_accuracy_strict"] <= report["rectangle_accuracy"] <= 1
    assert sum(c["objects"] for c in report["per_category"].values()) == report["objects"]
    assert "rectangle accuracy" in capsys.readouterr().out


def test_eval_detector_gnet_is_the_metric_of_eval_gnet(data):
    report = evaluate("gnet", detector_for("gnet"), data, "test", progress=False)
    reference = gnet_evaluate(GNet.load(gnet_weights("rgbd")), data, "test", progress=False)
    assert report["localisation"] is None
    for key in ("rectangle_accuracy", "rectangle_accuracy_strict", "objects", "predictions", "false_positives"):
        assert report[key] == reference[key], key
    assert {c: r["found"] for c, r in report["per_category"].items()} == {
        c: r["found"] for c, r in reference["per_category"].items()}


def test_the_ground_truth_as_a_detector_finds_every_object_it_is_centred_on(data):
    """The metric's sanity: a whole-image detector giving the true rectangles, localised, finds
    every object but one of each container and what it holds at its centre (a pear in a blue cup
    and an apple on a blue plate here: the container's rectangle is centred on the fruit)."""
    from v2c_drake.apps.detector_eval import example_objects

    truth = lambda ex: localised_grasps(Fixed([Grasp.from_dict(o["grasp"]) for o in visible_objects(ex)]),
                                        ex.rgb, ex.depth, example_objects(ex))
    report = evaluate("grconvnet", truth, data, "all", progress=False)
    missed = {c: r["objects"] - r["found"] for c, r in report["per_category"].items() if r["objects"] > r["found"]}
    assert sum(missed.values()) == 2 and set(missed) <= {"blue_cup", "pear", "blue_plate", "apple"}
    assert report["rectangle_accuracy"] == report["rectangle_accuracy_strict"] == 1 - 2 / report["objects"]
    assert report["false_positives"] == 0


# ---------------------------------------------------------------------------------------------
# the diagram and the arm trials


def test_the_localised_grasp_system_labels_each_object_in_the_diagram(trained, make_scenario, monkeypatch):
    path, _ = trained["multimodal"]
    scenario = make_scenario(grasp_detector=f"!DetectorGrasps {{detector: multimodal, weights: {path}}}")
    assert scenario.grasp_detector == DetectorGrasps("multimodal", str(path))
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(scenario))
    system = add_grasp_detector(builder, station, scenario, scenario.grasp_detector)
    diagram = builder.Build()
    assert type(system).__name__ == "LocalisedGraspSystem" and system.get_name() == "multimodal"
    assert [system.get_input_port(i).get_name() for i in range(system.num_input_ports())] == [
        "color_image", "depth_image", "label_image"]
    assert [system.get_output_port(i).get_name() for i in range(system.num_output_ports())] == ["grasps"]
    context = diagram.CreateDefaultContext()
    station_context = station.GetMyMutableContextFromRoot(context)
    station.GetInputPort("ur5.desired_state").FixValue(station_context, ur5_default_state(station))
    station.GetInputPort("gripper.opening").FixValue(station_context, [0.0])
    calls = []
    detect = system.block.detect
    monkeypatch.setattr(system.block, "detect", lambda *a: calls.append(1) or detect(*a))
    port = system.GetOutputPort("grasps")
    grasps = port.Eval(system.GetMyContextFromRoot(context))
    assert sorted(g.label for g in grasps) == ["blue_block", "green_block", "red_block", "yellow_block"]
    assert port.Eval(system.GetMyContextFromRoot(context)) == grasps and calls == [1]  # cached


def test_the_detectors_are_builtin_factories():
    assert list(DETECTOR_BUILTINS) == list(DETECTORS)
    with pytest.raises(InputError, match=r"^grasp_detector.detector: 'magic'; allowed: grconvnet, multimodal"):
        make_detector_block("magic")
    with pytest.raises(InputError, match=r"nowhere.pt: no Hybrid Grasp weights there; train one with "
                                         r"`v2c train detector --detector hybrid"):
        make_detector_block("hybrid", "nowhere.pt")
    assert INPUTS["hybrid"] == "rgb" and TITLES["multiobject"] == "Multi-Object Grasp"


def test_a_scenario_naming_an_unknown_detector_is_one_line(scenario_yaml, tmp_path, capsys):
    path = tmp_path / "magic.yaml"
    path.write_text(scenario_yaml(grasp_detector="!DetectorGrasps {detector: magic}"))
    assert cli.main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "grasp_detector.detector: 'magic'; allowed: grconvnet" in err, err


def test_the_arm_trials_take_a_detector_and_refuse_missing_weights(trained, tmp_path):
    path, _ = trained["multimodal"]
    config = grasp_detector_for("multimodal", "rgbd", str(path))
    assert config == DetectorGrasps("multimodal", str(path))
    with pytest.raises(InputError, match=r"--perception grconvnet: no GR-ConvNet weights at .*none.pt \(train"):
        grasp_detector_for("grconvnet", "rgbd", str(tmp_path / "none.pt"))
    with pytest.raises(InputError, match=r"its config is not a Hybrid Grasp's"):
        grasp_detector_for("hybrid", "rgbd", str(path))  # Multi-Modal weights
    # one trial on barely trained weights: a verdict, whatever it is, in the report
    summary, (result,) = run_grasp_trials(1, 3, config, str(tmp_path / "trials.json"), progress=False)
    assert result.category == "pink_block" and result.seed == 3
    assert result.reason in ("", "ik_failed", "collision", "missed", "slipped", "simulator_error")
    assert json.loads((tmp_path / "trials.json").read_text()) == summary and summary["trials"] == 1


def test_an_imitation_task_takes_a_detector_and_refuses_missing_weights(trained, tmp_path, capsys):
    path, _ = trained["hybrid"]
    report = tmp_path / "tasks.json"
    assert cli.main(["eval", "tasks", "--tasks", "1", "--captioner", "oracle", "--perception", "hybrid",
                     "--grasp-weights", str(path), "--workers", "1", "--json", str(report)]) == 0
    summary = json.loads(report.read_text())
    assert summary["tasks"] == 1 and summary["perception"] == "hybrid"
    assert all(f["stage"] != "caption" for f in summary["failures"])  # the oracle captioner is right
    capsys.readouterr()
    assert cli.main(["eval", "tasks", "--tasks", "1", "--perception", "grconvnet",
                     "--grasp-weights", str(tmp_path / "none.pt")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "none.pt" in err and "--grasp-weights" in err
