"""Perception blocks by import path (``!PythonGrasps``, ``!PythonCaption``, v2c_drake.blocks):
a user's module, written here to a temporary folder, drives `v2c run` to the demonstrated task;
the built-in ``gnet`` factory gives GNetSystem's grasps; and every way a block can be wrong is
one line naming the scenario field, exit 2, before the simulation or, for what ``detect`` and
``caption`` return, when it happens."""

import json
import re
import sys

import numpy as np

import pytest
import torch
from pydrake.systems.framework import DiagramBuilder

from systems.station import make_station, ur5_default_state
from v2c_drake import blocks
from v2c_drake.apps import cli
from v2c_drake.apps.diagrams import add_grasp_detector
from v2c_drake.cnet.maskers import dataset_scale, demo_to_robot_scale
from v2c_drake.errors import InputError
from v2c_drake.paths import gnet_weights
from v2c_drake.scenario import GNetGrasps, OracleGrasps

torch.set_num_threads(2)

DEMONSTRATED = "righthand stack red_block on blue_block"  # the test scenario's demonstration

MY_BLOCKS = '''\
import numpy as np

from v2c_drake.gnet.grasp import Grasp

GRASPS = {grasps}
FRAMES_SEEN = []


class FixedGrasps:
    """Always the same grasps; checks what it is given."""

    def __init__(self, grasps, input="rgbd"):
        self.grasps, self.input = grasps, input

    def detect(self, rgb, depth, camera):
        assert rgb.shape == (camera.height, camera.width, 3) and rgb.dtype == np.uint8
        assert depth.shape == (camera.height, camera.width) and depth.dtype == np.float32
        return self.grasps


class Sentence:
    """Always the same sentence; records the frames' count and checks their form."""

    def __init__(self, sentence, size):
        self.sentence, self.size = sentence, size

    def caption(self, frames):
        assert isinstance(frames, list)
        assert all(f.shape == (*self.size, 3) and f.dtype == np.uint8 for f in frames)
        FRAMES_SEEN.append(len(frames))
        return self.sentence


def fixed_grasps():
    return FixedGrasps(GRASPS)


def sentence(sentence, height, width):
    return Sentence(sentence, (height, width))


def raises():
    raise ValueError("no calibration file")


def no_detect():
    return Sentence("", (1, 1))


def no_input():
    block = FixedGrasps(GRASPS)
    del block.input
    return block


def bad_input():
    return FixedGrasps(GRASPS, input="depth")


def no_caption():
    return FixedGrasps(GRASPS)


def detect_dict():
    return FixedGrasps({{"x": 1.0}})


def detect_tuples():
    return FixedGrasps([(240.0, 180.0)])


def caption_int():
    return Sentence(3, (240, 240))


class Raising:
    """A block whose every call fails, as one with a bug would."""

    input = "rgbd"

    def detect(self, rgb, depth, camera):
        raise IndexError("list index out of range")

    def caption(self, frames):
        raise KeyError("lefthand")


def raising():
    return Raising()


def _first_grasp_with(**change):
    import dataclasses

    return FixedGrasps([dataclasses.replace(GRASPS[0], **change)])


def detect_nan():
    return _first_grasp_with(theta=float("nan"))


def detect_inf():
    return _first_grasp_with(width=float("inf"))


def detect_outside():
    return _first_grasp_with(x=5000.0)


def detect_text_score():
    return _first_grasp_with(score="high")


NOT_CALLABLE = 3
'''


def _diagram_with(scenario, *detectors):
    """The station of ``scenario`` and the grasp detectors ``detectors`` (configs) on its robot
    camera, in a context with the arm held at home: the detectors' systems and the context."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(scenario))
    systems = [add_grasp_detector(builder, station, scenario, config) for config in detectors]
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    station_context = station.GetMyMutableContextFromRoot(context)
    station.GetInputPort("ur5.desired_state").FixValue(station_context, ur5_default_state(station))
    station.GetInputPort("gripper.opening").FixValue(station_context, [0.0])
    return systems, context


def _grasps(system, context):
    return system.GetOutputPort("grasps").Eval(system.GetMyContextFromRoot(context))


@pytest.fixture(scope="module")
def oracle_grasps(four_blocks):
    """The oracle's grasps of the test scenario's four blocks, in the robot camera's image."""
    (oracle,), context = _diagram_with(four_blocks, OracleGrasps())
    grasps = _grasps(oracle, context)
    assert len(grasps) == 4
    return grasps


@pytest.fixture
def my_blocks(tmp_path, monkeypatch, oracle_grasps):
    """``my_blocks.py`` in a temporary folder on sys.path (its GRASPS the oracle's); the module
    once imported, or None."""
    (tmp_path / "my_blocks.py").write_text(MY_BLOCKS.format(grasps=repr(list(oracle_grasps))))
    (tmp_path / "my_broken.py").write_text("raise RuntimeError('needs a GPU')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield lambda: sys.modules.get("my_blocks")
    for name in ("my_blocks", "my_broken"):
        sys.modules.pop(name, None)


def _write(tmp_path, scenario_yaml, grasp_detector="!PythonGrasps {factory: 'my_blocks:fixed_grasps'}",
           captioner=f"!PythonCaption {{factory: 'my_blocks:sentence', args: "
                     f"{{sentence: {DEMONSTRATED}, height: 240, width: 240}}}}"):
    path = tmp_path / "my_scenario.yaml"
    path.write_text(scenario_yaml(grasp_detector=grasp_detector, captioner=captioner))
    return path


def test_your_own_blocks_carry_out_the_demonstration(my_blocks, scenario_yaml, tmp_path, capsys):
    scenario = _write(tmp_path, scenario_yaml)
    out, sheet, html = tmp_path / "run.json", tmp_path / "sheet.png", tmp_path / "run.html"
    assert cli.main(["run", str(scenario), "--json", str(out), "--sheet", str(sheet),
                     "--html", str(html)]) == 0, capsys.readouterr().err
    report = json.loads(out.read_text())
    assert report["success"] is True, report["reason"]
    assert report["command"] == DEMONSTRATED
    assert {g["label"] for g in report["steps"][0]["grasps"]} == {
        "red_block", "blue_block", "green_block", "yellow_block"}
    # captioned once, from the clip's frames sampled at its rate (4.5 s at 15 fps, and the first)
    assert my_blocks().FRAMES_SEEN == [68]


def test_the_builtin_gnet_factory_is_gnet_grasps(make_scenario):
    weights = gnet_weights("rgbd")
    tag = GNetGrasps(weights=str(weights), input="rgbd")
    for factory in ("gnet", "v2c_drake.blocks:gnet"):
        scenario = make_scenario(grasp_detector=f"!PythonGrasps {{factory: '{factory}', "
                                                f"args: {{weights: {weights}, input: rgbd}}}}")
        assert scenario.grasp_detector == tag  # one block, on one device
    (gnet,), context = _diagram_with(scenario, scenario.grasp_detector)
    assert type(gnet).__name__ == "GNetSystem" and len(_grasps(gnet, context)) == 4


def test_the_builtin_caption_factories_are_their_tags_at_the_scenario_s_mask_scale(make_scenario, four_blocks):
    from v2c_drake.apps.diagrams import add_captioner
    from v2c_drake.scenario import CNetCaption, V2CCaption
    from systems.demo_video_source import DemoVideoSource

    assert make_scenario(captioner="!PythonCaption {factory: v2c}").captioner == V2CCaption()
    scenario = make_scenario(captioner="!PythonCaption {factory: 'v2c_drake.blocks:cnet', args: {device: cpu}}")
    assert scenario.captioner == CNetCaption()
    builder = DiagramBuilder()
    source = builder.AddSystem(DemoVideoSource(np.zeros((2, 8, 8, 3), np.uint8), fps=15.0))
    captioner = add_captioner(builder, scenario, source, DEMONSTRATED)
    assert type(captioner).__name__ == "CNetSystem"  # with its VDM views, as the tag's
    scale = demo_to_robot_scale(four_blocks.cameras["robot_camera"], four_blocks.demo_camera)
    assert captioner.captioner.__self__.masker.scale == pytest.approx(scale)


def test_a_builtin_factory_takes_its_tag_s_fields_only(make_scenario):
    with pytest.raises(InputError, match=r"captioner\.args\.scale: the built-in 'cnet' is !CNetCaption, "
                                         r"whose fields are weights, encoder, masker_weights, device"):
        make_scenario(captioner="!PythonCaption {factory: cnet, args: {scale: 0.5}}")


def test_builtins_are_named_by_their_short_names_too():
    assert blocks.import_factory("gnet", "f", blocks.GRASP_BUILTINS) is blocks.gnet
    assert blocks.import_factory("v2c_drake.blocks:cnet", "f", blocks.CAPTION_BUILTINS) \
        is blocks.import_factory("cnet", "f", blocks.CAPTION_BUILTINS)
    with pytest.raises(InputError, match=r"^captioner.factory: 'gnet' is not of the form "
                                         r"'module:name' nor a built-in \(cnet, v2c\)$"):
        blocks.make_caption_block("gnet", {})


# (scenario part, its YAML, what the one line says)
BAD_BLOCKS = [
    ("grasp_detector", "!PythonGrasps {factory: my_blocks.fixed_grasps}",
     "grasp_detector.factory: 'my_blocks.fixed_grasps' is not of the form 'module:name' nor a "
     "built-in (gnet)"),
    ("grasp_detector", "!PythonGrasps {factory: 'no_such_pkg.blocks:make'}",
     "grasp_detector.factory: cannot import 'no_such_pkg.blocks': ModuleNotFoundError: No module "
     "named 'no_such_pkg'"),
    ("captioner", "!PythonCaption {factory: 'my_broken:make'}",
     "captioner.factory: cannot import 'my_broken': RuntimeError: needs a GPU"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:missing'}",
     "grasp_detector.factory: module 'my_blocks' has no attribute 'missing'"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:NOT_CALLABLE'}",
     "grasp_detector.factory: 'my_blocks:NOT_CALLABLE' is an int (3), not a callable"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:raises'}",
     "grasp_detector.factory: 'my_blocks:raises' raised ValueError: no calibration file"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:fixed_grasps', args: {colour: red}}",
     "grasp_detector.factory: 'my_blocks:fixed_grasps' raised TypeError: fixed_grasps() got an "
     "unexpected keyword argument 'colour'"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:no_detect'}",
     "grasp_detector.factory: 'my_blocks:no_detect' returned a Sentence without a detect "
     "method; a grasp detector has input ('rgbd' or 'rgb') and detect(rgb, depth, camera) -> "
     "list[Grasp]"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:no_input'}",
     "grasp_detector.factory: 'my_blocks:no_input' returned a FixedGrasps without an input "
     "attribute"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:bad_input'}",
     "grasp_detector.factory: 'my_blocks:bad_input' returned a grasp detector whose input is "
     "'depth'; allowed: rgbd, rgb"),
    ("captioner", "!PythonCaption {factory: 'my_blocks:no_caption'}",
     "captioner.factory: 'my_blocks:no_caption' returned a FixedGrasps without a caption "
     "method; a captioner has caption(frames) -> str"),
    # at run time: what detect and caption return
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:detect_dict'}",
     "grasp_detector.factory: 'my_blocks:detect_dict': detect returned a dict ({'x': 1.0}), not "
     "a list of Grasp"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:detect_tuples'}",
     "grasp_detector.factory: 'my_blocks:detect_tuples': detect returned a list holding a tuple "
     "((240.0, 180.0)) at [0], not a list of Grasp"),
    ("captioner", "!PythonCaption {factory: 'my_blocks:caption_int'}",
     "captioner.factory: 'my_blocks:caption_int': caption returned an int (3), not a str"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:detect_nan'}",
     "grasp_detector.factory: 'my_blocks:detect_nan': detect returned grasp [0] with theta nan; "
     "it must be finite"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:detect_inf'}",
     "grasp_detector.factory: 'my_blocks:detect_inf': detect returned grasp [0] with width inf; "
     "it must be finite"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:detect_outside'}",
     "grasp_detector.factory: 'my_blocks:detect_outside': detect returned grasp [0] centred at "
     "(5000, "),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:detect_text_score'}",
     "grasp_detector.factory: 'my_blocks:detect_text_score': detect returned grasp [0] with score "
     "a str ('high'); it must be a real number"),
    ("grasp_detector", "!PythonGrasps {factory: 'my_blocks:raising'}",
     "grasp_detector.factory: 'my_blocks:raising': detect raised IndexError: list index out of "
     "range"),
    ("captioner", "!PythonCaption {factory: 'my_blocks:raising'}",
     "captioner.factory: 'my_blocks:raising': caption raised KeyError: 'lefthand'"),
    # the standard library's callables are refused before any is called
    ("grasp_detector", "!PythonGrasps {factory: 'os:makedirs', args: {name: made_by_os}}",
     "grasp_detector.factory: 'os:makedirs' is in Python's standard library, not a perception "
     "factory"),
    ("captioner", "!PythonCaption {factory: 'shutil:rmtree', args: {path: my_blocks.py}}",
     "captioner.factory: 'shutil:rmtree' is in Python's standard library"),
]


@pytest.mark.parametrize("part, block, message", BAD_BLOCKS,
                         ids=[re.search(r"factory: '?([^'}]+)", case[1])[1] for case in BAD_BLOCKS])
def test_a_bad_block_is_one_line_exit_2(part, block, message, my_blocks, scenario_yaml, tmp_path,
                                        capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # where os:makedirs would make its folder
    scenario = _write(tmp_path, scenario_yaml, **{part: block})
    out = tmp_path / "run.json"
    assert cli.main(["run", str(scenario), "--json", str(out), "--sheet", str(tmp_path / "s.png"),
                     "--html", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("v2c run: error: ") and err.count("\n") == 1, err
    assert message in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["my_blocks.py", "my_broken.py",
                                                          "my_scenario.yaml"]


def test_a_factory_is_imported_and_called_when_the_diagram_is_built(make_scenario, my_blocks):
    scenario = make_scenario(grasp_detector="!PythonGrasps {factory: 'my_blocks:fixed_grasps'}")
    assert my_blocks() is None  # the scenario only names it
    (python,), context = _diagram_with(scenario, scenario.grasp_detector)
    assert my_blocks() is not None and _grasps(python, context) == my_blocks().GRASPS


def test_factory_args_are_any_yaml_mapping_as_plain_python(make_scenario, my_blocks):
    scenario = make_scenario(grasp_detector="!PythonGrasps {factory: 'my_blocks:fixed_grasps', "
                                            "args: {n: 3, x: 0.5, flag: true, name: red, none: null, "
                                            "box: [[1, 2], [3, 4]], options: {a: 1, b: [x, y]}, "
                                            "layers: [{width: 8}, {width: 16}]}}")
    assert scenario.grasp_detector.args == {
        "n": 3, "x": 0.5, "flag": True, "name": "red", "none": None, "box": [[1, 2], [3, 4]],
        "options": {"a": 1, "b": ["x", "y"]}, "layers": [{"width": 8}, {"width": 16}]}
    assert scenario.demonstrations[0].command == DEMONSTRATED  # the rest of the scenario as it was
    for bad, message in (("[1, 2]", "grasp_detector.args: expected a mapping of argument names"),
                         ("{pose: !Rpy {deg: [0, 0, 0]}}", "grasp_detector.args: holds a YAML tag")):
        with pytest.raises(InputError, match=message):
            make_scenario(grasp_detector=f"!PythonGrasps {{factory: 'my_blocks:fixed_grasps', args: {bad}}}")


def test_the_builtin_captioners_are_cnet_and_v2c_at_the_scale_asked(four_blocks):
    scale = demo_to_robot_scale(four_blocks.cameras["robot_camera"], four_blocks.demo_camera)
    cnet = blocks.make_caption_block("cnet", {"scale": scale})
    v2c = blocks.make_caption_block("v2c_drake.blocks:v2c", {})
    assert cnet.captioner.net.config.use_vdm and not v2c.captioner.net.config.use_vdm
    assert cnet.captioner.masker.scale == pytest.approx(scale)
    assert v2c.captioner.masker.scale == pytest.approx(dataset_scale())


def test_the_scenario_s_builtin_tags_are_the_blocks_builtins():
    from v2c_drake.scenario import BUILTIN_TAGS, GNetGrasps

    assert {n for n, tag in BUILTIN_TAGS.items() if tag is GNetGrasps} == set(blocks.GRASP_BUILTINS)
    assert {n for n, tag in BUILTIN_TAGS.items() if tag is not GNetGrasps} == set(blocks.CAPTION_BUILTINS)
