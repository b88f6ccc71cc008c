"""The pick-and-place diagram: the station, a grasp detector, and the PickPlacePlanner.

``make_pick_place_diagram(scenario, task)`` wires::

    robot_camera --label_image--> OracleGrasps --grasps--> PickPlacePlanner --> station
    robot_camera --color, depth--> GNetSystem  --grasps--^   ^ depth, ur5.state, task

The grasp detector is the scenario's ``grasp_detector`` (``!OracleGrasps {}`` or ``!GNet {...}``)
unless ``grasp_detector`` overrides it. The task comes from a constant source (``task``), or,
with ``task=None``, from an exported input port ``task`` (for the full demonstration pipeline).
Exported outputs: ``planner_status``, the detector's ``grasps``, and the station's
``ur5.state``, ``gripper.state``, ``body_poses``, ``contact_results`` and
``robot_camera.color_image``.
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource

from systems.oracle_grasps import OracleGrasps
from systems.pick_place_planner import PickPlacePlanner
from systems.station import make_control_plant, make_station, object_labels
from v2c_drake.commands import Task
from v2c_drake.planning.grasp_pose import CameraModel
from v2c_drake.planning.plan import PickUp, PlanConfig
from v2c_drake.scenario import GNet, OracleGrasps as OracleGraspsConfig
from v2c_drake.scenario import GraspDetector, Scenario, resolve_placements

ROBOT_CAMERA = "robot_camera"


def add_grasp_detector(builder: DiagramBuilder, station: Diagram, scenario: Scenario,
                       config: GraspDetector) -> LeafSystem:
    """Adds the grasp detector ``config`` asks for, fed by the station's robot camera; its
    output port ``grasps`` gives list[Grasp]."""
    if isinstance(config, OracleGraspsConfig):
        plant = station.GetSubsystemByName("plant")
        detector = builder.AddNamedSystem(
            "oracle_grasps", OracleGrasps(object_labels(plant, resolve_placements(scenario))))
        builder.Connect(station.GetOutputPort(f"{ROBOT_CAMERA}.label_image"),
                        detector.GetInputPort("label_image"))
        return detector
    if isinstance(config, GNet):
        from systems.gnet_system import GNetSystem  # torch is only loaded when GNet is used

        detector = builder.AddNamedSystem("gnet", GNetSystem(config))
        for image in ("color_image", "depth_image"):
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
