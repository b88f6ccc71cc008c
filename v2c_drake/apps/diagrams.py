"""The diagrams `v2c run` and the trials build, from the LeafSystems and the station.

``make_pick_place_diagram(scenario, task)``: the station, a grasp detector and the planner::

    robot_camera --label_image--> OracleGraspSystem --grasps--> PickPlacePlanner --> station
    robot_camera --color, depth--> GNetSystem       --grasps--^   ^ depth, ur5.state, task

The grasp detector is the scenario's ``grasp_detector`` (``!OracleGrasps {}`` or
``!GNetGrasps {...}``) unless ``grasp_detector`` overrides it. The task comes from a constant
source (``task``), or, with ``task=None``, from an exported input port ``task``. Exported
outputs: ``planner_status``, the detector's ``grasps``, and the station's ``ur5.state``,
``gripper.state``, ``body_poses``, ``contact_results`` and ``robot_camera.color_image``.

``make_imitation_diagram(scenario, frames, fps, command)``: the paper's Fig. 1, watch a
demonstration, say it, do it::

    DemoVideoSource --frame, clip_done--> captioner --sentence--> CommandInterpreter --task--+
                                                                     ^ grasps               |
    pick_place (station + robot camera --> grasp detector --> PickPlacePlanner) <-----------+

The captioner is the scenario's ``captioner``: ``!OracleCaption {}`` (the demonstration's true
``command``), ``!CNetCaption {weights, encoder, masker_weights}`` or ``!V2CCaption {...}`` (a
CNetSystem around a ``VideoCaptioner`` whose GNet-RGB masks are scaled for the scenario's robot
and demo cameras).
Exported outputs: ``sentence``, ``task``, ``planner_status``, ``grasps``, the station's
``ur5.state``, ``gripper.state``, ``body_poses``, ``contact_results``,
``robot_camera.color_image``, and, with a CNetSystem captioner, its ``vdm_views`` (the oracle
makes no VDM).

``imitation_graphviz(scenario, expand)``: the Graphviz drawing of that diagram (`v2c diagram`),
the station one box unless ``expand``.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource

from systems.cnet_system import CNetSystem
from systems.command_interpreter import CommandInterpreter
from systems.demo_video_source import DemoVideoSource
from systems.gnet_system import GNetSystem
from systems.localised_grasps import LocalisedGraspSystem
from systems.oracle_caption import OracleCaptionSystem
from systems.oracle_grasps import OracleGraspSystem
from systems.pick_place_planner import PickPlacePlanner
from systems.python_caption import PythonCaptionSystem
from systems.python_grasps import PythonGraspSystem
from systems.station import make_control_plant, make_station, object_labels
from v2c_drake.blocks import make_caption_block, make_detector_block, make_grasp_block
from v2c_drake.cnet.inference import VideoCaptioner
from v2c_drake.cnet.maskers import demo_to_robot_scale
from v2c_drake.commands import Task
from v2c_drake.errors import InputError
from v2c_drake.gnet.model import GNet
from v2c_drake.kit.devices import resolve_device
from v2c_drake.paths import resolve
from v2c_drake.planning.grasp_pose import CameraModel
from v2c_drake.planning.plan import PickUp, PlanConfig
from v2c_drake.scenario import (ROBOT_CAMERA, CNetCaption, DetectorGrasps, GNetGrasps, GraspDetector,
                                OracleCaption, OracleGrasps, PythonCaption, PythonGrasps, Scenario, V2CCaption,
                                load_scenario, resolve_placements)
from v2c_drake.shifts import scenario_under_its_shifts

STATION_DEPTH = 2  # imitation -> pick_place -> station: the depth at which the station is a box


def read_scenario(path) -> Scenario:
    """The scenario file at ``path`` as it runs: read and checked (``scenario.load_scenario``),
    under the held-out shifts its ``shifts`` field names (``shifts.scenario_under_its_shifts``)."""
    return scenario_under_its_shifts(load_scenario(path), str(path))


def check_perception(scenario: Scenario, source: str) -> None:
    """Reads the weights of the scenario's learned perception (GNet, a competing detector, CNet
    or V2C with its frame encoder and GNet-RGB masker) once and finds the devices they run on,
    so that a file that cannot be read or a GPU this machine lacks is one line (naming the
    scenario ``source``'s field) before the demonstration is rendered; the blocks of your own
    are checked when the diagram is built."""
    grasps, captions = scenario.grasp_detector, scenario.captioner
    for field, config in (("grasp_detector", grasps), ("captioner", captions)):
        if hasattr(config, "device"):
            try:
                resolve_device(config.device)
            except InputError as error:
                raise InputError(f"{source}: {field}.device: {error}") from None
    if isinstance(grasps, GNetGrasps):
        GNet.load(resolve(grasps.weights))
    elif isinstance(grasps, DetectorGrasps):
        try:
            make_detector_block(grasps.detector, grasps.weights)
        except InputError as error:
            raise InputError(f"{source}: {error}") from None
    if isinstance(captions, (CNetCaption, V2CCaption)):
        VideoCaptioner.load(resolve(captions.weights), resolve(captions.encoder),
                            masker_weights=resolve(captions.masker_weights))


def add_grasp_detector(builder: DiagramBuilder, station: Diagram, scenario: Scenario,
                       config: GraspDetector) -> LeafSystem:
    """Adds the grasp detector ``config`` asks for, fed by the station's robot camera; its
    output port ``grasps`` gives list[Grasp]. A ``!PythonGrasps`` factory is called here (an
    InputError naming ``grasp_detector.factory`` if it fails or its result is no grasp block).
    A ``!DetectorGrasps`` detector is loaded here (an InputError naming its weights file) into a
    LocalisedGraspSystem, which also reads the camera's label image: each object's true mask
    (the oracle-localisation protocol)."""
    if isinstance(config, OracleGrasps):
        plant = station.GetSubsystemByName("plant")
        detector = builder.AddNamedSystem(
            "oracle_grasps", OracleGraspSystem(object_labels(plant, resolve_placements(scenario))))
        builder.Connect(station.GetOutputPort(f"{ROBOT_CAMERA}.label_image"),
                        detector.GetInputPort("label_image"))
        return detector
    if isinstance(config, GNetGrasps):
        detector = builder.AddNamedSystem("gnet", GNetSystem(config))
        for image in ("color_image", "depth_image"):
            builder.Connect(station.GetOutputPort(f"{ROBOT_CAMERA}.{image}"),
                            detector.GetInputPort(image))
        return detector
    if isinstance(config, PythonGrasps):
        block = make_grasp_block(config.factory, config.args)
        camera = CameraModel.from_config(scenario.cameras[ROBOT_CAMERA])
        detector = builder.AddNamedSystem("python_grasps",
                                          PythonGraspSystem(block, camera, config.factory))
        for image in ("color_image", "depth_image"):
            builder.Connect(station.GetOutputPort(f"{ROBOT_CAMERA}.{image}"),
                            detector.GetInputPort(image))
        return detector
    if isinstance(config, DetectorGrasps):
        plant = station.GetSubsystemByName("plant")
        block = make_detector_block(config.detector, config.weights, config.device)
        detector = builder.AddNamedSystem(
            config.detector, LocalisedGraspSystem(block, object_labels(plant, resolve_placements(scenario))))
        for image in ("color_image", "depth_image", "label_image"):
            builder.Connect(station.GetOutputPort(f"{ROBOT_CAMERA}.{image}"),
                            detector.GetInputPort(image))
        return detector
    raise TypeError(f"unknown grasp detector {type(config).__name__}")


def make_pick_place_diagram(scenario: Scenario, task: Task | PickUp | None,
                            meshcat: Meshcat | None = None,
                            grasp_detector: GraspDetector | None = None,
                            config: PlanConfig = PlanConfig()) -> Diagram:
    """The station of ``scenario`` carrying out ``task``; see the module docstring."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(scenario, meshcat))
    detector = add_grasp_detector(builder, station, scenario,
                                  grasp_detector or scenario.grasp_detector)
    camera = CameraModel.from_config(scenario.cameras[ROBOT_CAMERA])
    planner = builder.AddNamedSystem(
        "planner", PickPlacePlanner(make_control_plant(scenario), camera, config))
    builder.Connect(detector.GetOutputPort("grasps"), planner.GetInputPort("grasps"))
    builder.Connect(station.GetOutputPort(f"{ROBOT_CAMERA}.depth_image"),
                    planner.GetInputPort("depth_image"))
    builder.Connect(station.GetOutputPort("ur5.state"), planner.GetInputPort("ur5_state"))
    builder.Connect(planner.GetOutputPort("ur5_desired_state"),
                    station.GetInputPort("ur5.desired_state"))
    builder.Connect(planner.GetOutputPort("gripper_opening"), station.GetInputPort("gripper.opening"))
    if task is None:
        builder.ExportInput(planner.GetInputPort("task"), "task")
    else:
        source = builder.AddNamedSystem("task", ConstantValueSource(AbstractValue.Make(task)))
        builder.Connect(source.get_output_port(), planner.GetInputPort("task"))
    builder.ExportOutput(planner.GetOutputPort("status"), "planner_status")
    builder.ExportOutput(detector.GetOutputPort("grasps"), "grasps")
    for port in ("ur5.state", "gripper.state", "body_poses", "contact_results",
                 f"{ROBOT_CAMERA}.color_image"):
        builder.ExportOutput(station.GetOutputPort(port), port)
    diagram = builder.Build()
    diagram.set_name("pick_place")
    return diagram


def add_captioner(builder: DiagramBuilder, scenario: Scenario, source: DemoVideoSource,
                  command: str) -> LeafSystem:
    """Adds the scenario's captioner, fed by ``source``; its output ``sentence`` is empty until
    the clip has ended. ``command`` is the demonstration's true sentence (for OracleCaption).
    A ``!PythonCaption`` factory is called here (an InputError naming ``captioner.factory`` if it
    fails or its result is no caption block).
    A CNetSystem also has the output ``vdm_views``; its GNet-RGB masker scales the clip by
    ``demo_to_robot_scale`` of the scenario's robot and demo cameras."""
    config = scenario.captioner
    if isinstance(config, OracleCaption):
        captioner = builder.AddNamedSystem("captioner", OracleCaptionSystem(command))
    elif isinstance(config, (CNetCaption, V2CCaption)):
        scale = demo_to_robot_scale(scenario.cameras[ROBOT_CAMERA], scenario.demo_camera)
        video_captioner = VideoCaptioner.load(resolve(config.weights), resolve(config.encoder), scale=scale,
                                              masker_weights=resolve(config.masker_weights),
                                              device=resolve_device(config.device))
        captioner = builder.AddNamedSystem(
            "captioner", CNetSystem(video_captioner.caption_clip, fps=source.fps))
        builder.Connect(source.GetOutputPort("frame"), captioner.GetInputPort("frame"))
    elif isinstance(config, PythonCaption):
        block = make_caption_block(config.factory, config.args)
        captioner = builder.AddNamedSystem(
            "captioner", PythonCaptionSystem(block, fps=source.fps, factory=config.factory))
        builder.Connect(source.GetOutputPort("frame"), captioner.GetInputPort("frame"))
    else:
        raise TypeError(f"unknown captioner {type(config).__name__}")
    builder.Connect(source.GetOutputPort("clip_done"), captioner.GetInputPort("clip_done"))
    return captioner


def make_imitation_diagram(scenario: Scenario, frames: np.ndarray, fps: float, command: str,
                           meshcat: Meshcat | None = None, start_time: float = 0.0) -> Diagram:
    """The demonstration clip ``frames`` (uint8 (T, H, W, 3) at ``fps``, starting at
    ``start_time`` s) captioned and carried out by the robot of ``scenario``; see the module
    docstring."""
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("demo_video", DemoVideoSource(frames, fps, start_time))
    captioner = add_captioner(builder, scenario, source, command)
    interpreter = builder.AddNamedSystem("command_interpreter", CommandInterpreter())
    pick_place = builder.AddNamedSystem("pick_place",
                                        make_pick_place_diagram(scenario, task=None, meshcat=meshcat))
    builder.Connect(captioner.GetOutputPort("sentence"), interpreter.GetInputPort("sentence"))
    builder.Connect(pick_place.GetOutputPort("grasps"), interpreter.GetInputPort("grasps"))
    builder.Connect(interpreter.GetOutputPort("task"), pick_place.GetInputPort("task"))
    builder.ExportOutput(captioner.GetOutputPort("sentence"), "sentence")
    builder.ExportOutput(interpreter.GetOutputPort("task"), "task")
    if captioner.HasOutputPort("vdm_views"):
        builder.ExportOutput(captioner.GetOutputPort("vdm_views"), "vdm_views")
    for port in ("planner_status", "grasps", "ur5.state", "gripper.state", "body_poses",
                 "contact_results", "robot_camera.color_image"):
        builder.ExportOutput(pick_place.GetOutputPort(port), port)
    diagram = builder.Build()
    diagram.set_name("imitation")
    return diagram


def imitation_graphviz(scenario: Scenario, expand: bool = False) -> str:
    """The Graphviz (dot) text of ``make_imitation_diagram`` for ``scenario``: the station one
    box, or with ``expand`` every system inside it too. A blank one-frame clip of the demo
    camera's size stands in for the demonstration (the drawing does not depend on it), and the
    oracle captioner's command is the first demonstration's ("righthand wait" without one)."""
    camera = scenario.demo_camera
    frames = np.zeros((1, camera.height, camera.width, 3), np.uint8)
    command = (scenario.demonstrations[0].command if scenario.demonstrations
               else "righthand wait")
    diagram = make_imitation_diagram(scenario, frames, camera.fps, command)
    return diagram.GetGraphvizString(max_depth=None if expand else STATION_DEPTH)
