"""The 17 object models and the table: names, masses, colours, sizes, and resting/holding in sim."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Box, Cylinder, Ellipsoid, Role, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from v2c_drake.labels import CATEGORIES, category

MODELS = Path(__file__).resolve().parent.parent / "models"
TABLE_URL = "package://v2c_drake_models/table/table.sdf"
NAMES = [c.name for c in CATEGORIES]


def _world(with_table: bool = True, approximation: str = "sap"):
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(
        time_step=0.002, discrete_contact_approximation=approximation, contact_model="point"
    )
    plant, scene_graph = AddMultibodyPlant(config, builder)
    parser = Parser(plant)
    parser.SetStrictParsing()  # parser warnings are errors
    parser.package_map().AddPackageXml(str(MODELS / "package.xml"))
    if with_table:
        (table,) = parser.AddModels(url=TABLE_URL)
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table_top", table))
    return builder, plant, scene_graph, parser


def _extent(shape, X_WG: RigidTransform, direction: np.ndarray) -> float:
    """max over the shape of direction . p_W (direction a unit vector in world)."""
    d = X_WG.rotation().matrix().T @ direction
    centre = direction @ X_WG.translation()
    if isinstance(shape, Sphere):
        return centre + shape.radius()
    if isinstance(shape, Ellipsoid):
        return centre + float(np.linalg.norm(d * [shape.a(), shape.b(), shape.c()]))
    if isinstance(shape, Box):
        return centre + 0.5 * float(np.abs(d) @ [shape.width(), shape.depth(), shape.height()])
    if isinstance(shape, Cylinder):
        return centre + abs(d[2]) * shape.length() / 2 + shape.radius() * math.sqrt(max(0.0, 1 - d[2] ** 2))
    raise AssertionError(f"unexpected shape {shape}")


def _geometry(plant, scene_graph, body, role):
    inspector = scene_graph.model_inspector()
    frame_id = plant.GetBodyFrameIdOrThrow(body.index())
    return [(g, inspector.GetShape(g), inspector.GetPoseInFrame(g)) for g in inspector.GetGeometries(frame_id, role)]


def _top(plant, scene_graph, body, X_WB: RigidTransform, role=Role.kProximity) -> float:
    return max(_extent(s, X_WB @ X_BG, np.array([0, 0, 1.0])) for _, s, X_BG in _geometry(plant, scene_graph, body, role))


@pytest.mark.parametrize("name", NAMES)
def test_model_matches_labels(name):
    cat = category(name)
    builder, plant, scene_graph, parser = _world(with_table=False)
    (instance,) = parser.AddModels(url=cat.model_url)
    plant.Finalize()
    assert plant.GetModelInstanceName(instance) == name
    bodies = plant.GetBodyIndices(instance)
    assert len(bodies) == 1
    body = plant.get_body(bodies[0])
    assert body.name() == "body"
    assert plant.GetBodyByName("body", instance).index() == body.index()
    context = plant.CreateDefaultContext()
    assert plant.CalcTotalMass(context, [instance]) == pytest.approx(cat.mass, rel=0.01)
    M = body.CalcSpatialInertiaInBodyFrame(context)
    assert M.IsPhysicallyValid()
    assert np.linalg.eigvalsh(M.CalcRotationalInertia().CopyToFullMatrix3()).min() > 1e-7
    inspector = scene_graph.model_inspector()
    # Visual geometry: the category's colour.
    visuals = _geometry(plant, scene_graph, body, Role.kIllustration)
    assert visuals
    for g, _, _ in visuals:
        diffuse = inspector.GetIllustrationProperties(g).GetProperty("phong", "diffuse")
        # SDFormat keeps colours as 32-bit floats.
        np.testing.assert_allclose(diffuse.rgba, [*cat.colour, 1.0], atol=1e-6)
    # Collision geometry: primitives with friction ~0.8.
    collisions = _geometry(plant, scene_graph, body, Role.kProximity)
    assert collisions
    for g, shape, _ in collisions:
        assert isinstance(shape, (Box, Sphere, Cylinder, Ellipsoid))
        friction = inspector.GetProximityProperties(g).GetProperty("material", "coulomb_friction")
        assert friction.static_friction() == pytest.approx(0.8)
        assert friction.dynamic_friction() == pytest.approx(0.8)
    # Resting pose: origin on the surface, height and footprint as labels.py says.
    X = RigidTransform()
    for role in (Role.kProximity, Role.kIllustration):
        assert _top(plant, scene_graph, body, X, role) == pytest.approx(cat.height, abs=1e-3)
        geometry = _geometry(plant, scene_graph, body, role)
        bottom = -max(_extent(s, X_BG, np.array([0, 0, -1.0])) for _, s, X_BG in geometry)
        assert bottom == pytest.approx(0.0, abs=1e-9)
        for angle in np.linspace(0, 2 * np.pi, 24, endpoint=False):
            u = np.array([np.cos(angle), np.sin(angle), 0.0])
            reach = max(_extent(s, X_BG, u) for _, s, X_BG in geometry)
            assert reach <= cat.footprint_radius + 1e-3
            assert reach >= 0.5 * cat.footprint_radius


@pytest.mark.parametrize("approximation", ["sap", "lagged"])
def test_objects_rest_on_the_table(approximation):
    """Every object placed at z = 0 on the table stays put for 1 s."""
    builder, plant, scene_graph, parser = _world(approximation=approximation)
    instances = [parser.AddModels(url=c.model_url)[0] for c in CATEGORIES]
    plant.Finalize()
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    # A 4 x 5 grid in front of the robot, 0.2 m apart: no two objects touch.
    poses = {}
    for i, (cat, instance) in enumerate(zip(CATEGORIES, instances)):
        x = 0.25 + 0.2 * (i % 4)
        y = -0.4 + 0.2 * (i // 4)
        X = RigidTransform(RotationMatrix.MakeZRotation(0.3 * i), [x, y, 0.0])
        plant.SetFreeBodyPose(context, plant.GetBodyByName("body", instance), X)
        poses[cat.name] = X
    simulator.AdvanceTo(1.0)
    for cat, instance in zip(CATEGORIES, instances):
        body = plant.GetBodyByName("body", instance)
        X = plant.EvalBodyPoseInWorld(context, body)
        moved = np.linalg.norm(X.translation() - poses[cat.name].translation())
        assert moved < 0.002, (cat.name, moved)
        assert _top(plant, scene_graph, body, X) == pytest.approx(cat.height, abs=0.005), cat.name
        assert np.linalg.norm(plant.EvalBodySpatialVelocityInWorld(context, body).translational()) < 0.01


def test_apple_dropped_into_cup_stays_inside():
    cup, apple = category("red_cup"), category("apple")
    builder, plant, _, parser = _world()
    (cup_instance,) = parser.AddModels(url=cup.model_url)
    (apple_instance,) = parser.AddModels(url=apple.model_url)
    plant.Finalize()
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    p_cup = np.array([0.5, 0.1, 0.0])
    plant.SetFreeBodyPose(context, plant.GetBodyByName("body", cup_instance), RigidTransform(p_cup))
    # Bottom of the apple 5 cm above the rim, a little off the cup's axis.
    drop = RigidTransform(p_cup + [0.006, -0.004, cup.height + 0.05])
    plant.SetFreeBodyPose(context, plant.GetBodyByName("body", apple_instance), drop)
    simulator.AdvanceTo(1.0)
    p_apple = plant.CalcCenterOfMassPositionInWorld(context, [apple_instance])
    X_cup = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("body", cup_instance))
    assert np.linalg.norm(X_cup.translation() - p_cup) < 0.005  # the cup did not tip or slide
    assert np.linalg.norm(p_apple[:2] - p_cup[:2]) < cup.footprint_radius - apple.footprint_radius
    assert p_apple[2] < cup.height
    # It rests on the cup's floor (floor 1 cm thick).
    assert p_apple[2] == pytest.approx(0.01 + apple.height / 2, abs=0.004)


def test_blocks_stack():
    builder, plant, _, parser = _world()
    names = ("red_block", "blue_block", "green_block")
    parser.SetAutoRenaming(True)
    instances = [parser.AddModels(url=category(n).model_url)[0] for n in names]
    plant.Finalize()
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    for k, instance in enumerate(instances):
        X = RigidTransform(RotationMatrix.MakeZRotation(0.4 * k), [0.5 + 0.005 * k, 0.0, 0.05 * k])
        plant.SetFreeBodyPose(context, plant.GetBodyByName("body", instance), X)
    simulator.AdvanceTo(1.0)
    top = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("body", instances[-1])).translation()
    np.testing.assert_allclose(top, [0.51, 0.0, 0.10], atol=0.003)


def test_table_model():
    builder, plant, scene_graph, parser = _world()
    plant.Finalize()
    table = plant.GetModelInstanceByName("table")
    body = plant.GetBodyByName("table_top", table)
    X_top = plant.CalcRelativeTransform(
        plant.CreateDefaultContext(), plant.world_frame(), plant.GetFrameByName("top_center", table)
    )
    np.testing.assert_allclose(X_top.translation(), [0.35, 0.0, 0.0])
    geometry = _geometry(plant, scene_graph, body, Role.kProximity)
    X = RigidTransform()
    assert max(_extent(s, X_BG, np.array([0, 0, 1.0])) for _, s, X_BG in geometry) == pytest.approx(0.0)
    assert -max(_extent(s, X_BG, np.array([0, 0, -1.0])) for _, s, X_BG in geometry) == pytest.approx(-0.75)
    assert max(_extent(s, X_BG, np.array([1.0, 0, 0])) for _, s, X_BG in geometry) == pytest.approx(1.05)
    assert -max(_extent(s, X_BG, np.array([-1.0, 0, 0])) for _, s, X_BG in geometry) == pytest.approx(-0.35)
    assert max(_extent(s, X_BG, np.array([0, 1.0, 0])) for _, s, X_BG in geometry) == pytest.approx(0.6)
    assert -max(_extent(s, X_BG, np.array([0, -1.0, 0])) for _, s, X_BG in geometry) == pytest.approx(-0.6)
    del X


def test_generated_files_are_up_to_date():
    result = subprocess.run(
        [sys.executable, str(MODELS / "objects" / "generate.py"), "--check"], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize("scale", [1.0, 1.1])
def test_visual_sdf_keeps_the_visuals_scaled_and_drops_the_collisions(scale):
    """The data generators' render-only copies: same body and visual shapes (times ``scale``),
    renamed, no proximity geometry."""
    from v2c_drake.synth.visual_sdf import TABLE, object_sdf, visual_sdf

    builder, plant, scene_graph, parser = _world(with_table=False)
    (full,) = parser.AddModels(url=category("apple").model_url)
    (visual,) = parser.AddModelsFromString(object_sdf("apple", "apple_copy", scale), "sdf")
    (table,) = parser.AddModelsFromString(visual_sdf(TABLE, "table_copy"), "sdf")
    plant.Finalize()
    assert plant.GetModelInstanceName(visual) == "apple_copy"
    body, copy = plant.GetBodyByName("body", full), plant.GetBodyByName("body", visual)
    assert _geometry(plant, scene_graph, copy, Role.kProximity) == []
    assert _geometry(plant, scene_graph, plant.GetBodyByName("table_top", table), Role.kProximity) == []
    assert len(_geometry(plant, scene_graph, plant.GetBodyByName("table_top", table), Role.kPerception)) == 5
    top = lambda b: _top(plant, scene_graph, b, RigidTransform(), Role.kPerception)
    assert top(copy) == pytest.approx(scale * top(body), rel=1e-6)


def test_coarse_meshes_are_up_to_date():
    result = subprocess.run(
        [sys.executable, str(MODELS / "meshes" / "generate.py"), "--check"], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr


def _render_from_above(sdfs: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(rgb HxWx3, label HxW) of models on the table, seen by the default demo camera; model k
    of ``sdfs`` stands at a fixed spot k (objects do not touch)."""
    from pydrake.geometry import MakeRenderEngineVtk, RenderEngineVtkParams
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph

    from v2c_drake.synth.demos import demo_camera
    from v2c_drake.synth.visual_sdf import TABLE, visual_sdf

    camera = demo_camera()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    scene_graph.AddRenderer(camera.renderer_name, MakeRenderEngineVtk(RenderEngineVtkParams()))
    parser = Parser(plant)
    (table,) = parser.AddModelsFromString(visual_sdf(TABLE, "table"), "sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table_top", table))
    for k, text in enumerate(sdfs):
        (instance,) = parser.AddModelsFromString(text, "sdf")
        X_WB = RigidTransform(RotationMatrix.MakeZRotation(0.4 * k), [0.42 + 0.1 * (k % 3), -0.1 + 0.1 * (k // 3), 0])
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("body", instance), X_WB)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    color_camera, _ = camera.MakeCameras()
    X_WC = camera.X_PB.GetDeterministicValue()
    world = scene_graph.model_inspector().world_frame_id()
    rgb = query.RenderColorImage(color_camera, world, X_WC).data[:, :, :3].copy()
    label = query.RenderLabelImage(color_camera, world, X_WC).data[:, :, 0].copy()
    return rgb, label


def test_coarse_visual_sdf_renders_like_the_primitives():
    """The demonstration renderer's coarse meshes: no round primitive is left, and the render of
    fruit, a cup and a plate matches the primitives' render (same silhouettes up to a thin rim,
    colours within a grey level on average)."""
    from pydrake.geometry import Mesh

    from v2c_drake.synth.visual_sdf import object_sdf

    builder, plant, scene_graph, parser = _world(with_table=False)
    instances = [parser.AddModelsFromString(object_sdf(n, f"{n}_coarse", coarse=True), "sdf")[0] for n in NAMES]
    plant.Finalize()
    shapes = [type(s) for i in instances
              for _, s, _ in _geometry(plant, scene_graph, plant.GetBodyByName("body", i), Role.kPerception)]
    assert Mesh in shapes and not {Ellipsoid, Sphere, Cylinder} & set(shapes)

    names = ["kiwi", "lemon", "pear", "apple", "blue_cup", "red_plate"]
    rgb_fine, label_fine = _render_from_above([object_sdf(n, f"{n}_fine") for n in names])
    rgb_coarse, label_coarse = _render_from_above([object_sdf(n, f"{n}_coarse", coarse=True) for n in names])
    objects = label_fine > 1  # labels are body indices: 1 is the table top
    assert objects.sum() > 2000  # the objects are in view
    assert (label_fine != label_coarse).sum() < 0.02 * objects.sum()
    assert np.abs(rgb_fine.astype(int) - rgb_coarse).mean() < 1.0
