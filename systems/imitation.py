"""The whole diagram of the paper's Fig. 1: watch a demonstration, say it, do it.

``make_imitation_diagram(scenario, frames, fps, command)`` wires::

    DemoVideoSource --frame, clip_done--> captioner --sentence--> CommandInterpreter --task--+
                                                                     ^ grasps               |
    pick_place (station + robot camera --> grasp detector --> PickPlacePlanner) <-----------+

The captioner is the scenario's ``captioner`` block: ``!OracleCaption {}`` (the demonstration's
true ``command``), ``!CNet {weights}`` or ``!V2C {weights}`` (a CNetSystem around a
``VideoCaptioner``); the grasp detector is the scenario's ``grasp_detector`` (see
systems/pick_place.py). Exported outputs: ``sentence``, ``task``, ``planner_status``, and the
station's ``ur5.state``, ``gripper.state``, ``body_poses``, ``contact_results``.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from systems.command_interpreter import CommandInterpreter
from systems.demo_video_source import DemoVideoSource
from systems.oracle_caption import OracleCaption
from systems.pick_place import make_pick_place_diagram
from v2c_drake.scenario import CNet, OracleCaption as OracleCaptionConfig, Scenario, V2C


def add_captioner(builder: DiagramBuilder, scenario: Scenario, source: DemoVideoSource,
                  command: str) -> LeafSystem:
    """Adds the scenario's captioner, fed by ``source``; its output ``sentence`` is empty until
    the clip has ended. ``command`` is the demonstration's true sentence (for OracleCaption)."""
    config = scenario.captioner
    if isinstance(config, OracleCaptionConfig):
        captioner = builder.AddNamedSystem("captioner", OracleCaption(command))
    elif isinstance(config, (CNet, V2C)):
        from systems.cnet_system import CNetSystem  # torch is loaded only when a net is used
        from v2c_drake.cnet.train import VideoCaptioner

        captioner = builder.AddNamedSystem(
            "captioner", CNetSystem(VideoCaptioner.load(config.weights), fps=source.fps))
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
    for port in ("planner_status", "grasps", "ur5.state", "gripper.state", "body_poses",
                 "contact_results", "robot_camera.color_image"):
        builder.ExportOutput(pick_place.GetOutputPort(port), port)
    diagram = builder.Build()
    diagram.set_name("imitation")
    return diagram
