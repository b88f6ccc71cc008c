"""The shipped weights of the four competing detectors (models/weights/<detector>.pt): each was
made by its recipe file; as a `!DetectorGrasps {detector}` block on the station's robot camera
(oracle localisation by the label image) it grasps each of the four blocks where the oracle
does (the centre, the fingers' direction, an opening that clears the block); and named by that
tag in a scenario, it carries out `v2c run`."""

import json
import math

import pytest
import torch
from pydrake.systems.framework import DiagramBuilder

from systems.station import make_station, ur5_default_state
from v2c_drake.apps import cli
from v2c_drake.apps.diagrams import add_grasp_detector
from v2c_drake.detectors import DETECTORS, default_weights
from v2c_drake.detectors.train import RECIPES
from v2c_drake.gnet.grasp import angle_difference
from v2c_drake.kit.recipes import load_recipe, recipe_dict, recipe_sha256
from v2c_drake.paths import CONFIGS_DIR
from v2c_drake.scenario import DetectorGrasps, OracleGrasps

torch.set_num_threads(2)


@pytest.fixture(scope="module")
def station_view(four_blocks):
    """A diagram of the station (arm at home) feeding the oracle and each shipped detector, as
    `v2c run` wires them (``add_grasp_detector``); its context."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(four_blocks))
    oracle = add_grasp_detector(builder, station, four_blocks, OracleGrasps())
    detectors = {name: add_grasp_detector(builder, station, four_blocks, DetectorGrasps(name)) for name in DETECTORS}
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    station_context = station.GetMyMutableContextFromRoot(context)
    station.GetInputPort("ur5.desired_state").FixValue(station_context, ur5_default_state(station))
    station.GetInputPort("gripper.opening").FixValue(station_context, [0.0])
    return detectors, oracle, context


@pytest.mark.parametrize("name", DETECTORS)
def test_the_shipped_weights_were_made_by_the_recipe_file(name):
    saved = torch.load(default_weights(name), map_location="cpu", weights_only=True)
    recipe = recipe_dict(load_recipe(CONFIGS_DIR / f"{name}.yaml", RECIPES[name]))
    assert saved["recipe"] == recipe and saved["recipe_sha256"] == recipe_sha256(recipe)


@pytest.mark.parametrize("name", DETECTORS)
def test_grasps_every_block_where_the_oracle_does(station_view, name):
    detectors, oracle, context = station_view
    system = detectors[name]
    grasps = system.GetOutputPort("grasps").Eval(system.GetMyContextFromRoot(context))
    truth = oracle.GetOutputPort("grasps").Eval(oracle.GetMyContextFromRoot(context))
    assert sorted(g.label for g in grasps) == sorted(t.label for t in truth) and len(truth) == 4
    for t in truth:
        (g,) = [g for g in grasps if g.label == t.label]
        assert math.hypot(g.x - t.x, g.y - t.y) < 10.0, (name, t.label)  # pixels, at 360x480
        # the fingers close across either pair of a block's faces; the opening is the block's
        # within 10% (the planner opens 2.5 cm, about 20 px here, wider than the rectangle)
        faces = min(angle_difference(g.closing_angle, t.closing_angle + k * math.pi / 2) for k in (0, 1))
        assert faces <= math.radians(30), (name, t.label, g, t)
        assert g.opening_px >= 0.9 * t.opening_px, (name, t.label, g, t)


@pytest.mark.parametrize("name", DETECTORS)
def test_v2c_run_stacks_the_red_block_with_the_detector_a_scenario_names(name, scenario_yaml, tmp_path):
    scenario = tmp_path / f"stack_blocks_{name}.yaml"
    scenario.write_text(scenario_yaml(grasp_detector=f"!DetectorGrasps {{detector: {name}}}"))
    out = tmp_path / "run.json"
    assert cli.main(["run", str(scenario), "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["success"] is True, report["reason"]
