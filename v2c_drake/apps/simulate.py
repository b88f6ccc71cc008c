"""Simulating a scenario's station: `v2c simulate`, and the measurements the benchmark reuses."""

from __future__ import annotations

import dataclasses
import pathlib
import time

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from systems.camera_recorder import CameraRecorder
from systems.station import make_station, ur5_default_state
from v2c_drake.io import write_text_atomic
from v2c_drake.scenario import ROBOT_CAMERA, Scenario, resolve_placements
from v2c_drake.video import write_video


@dataclasses.dataclass
class SimulationResult:
    """What one simulation did: durations (s), how far the arm's flange (tool0) and each object
    moved from their start (m), and the files written."""

    simulated_s: float
    wall_s: float
    tool0_drift: float
    displacements: dict[str, float]
    html: str | None = None
    frames: int = 0

    @property
    def real_time_factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else float("inf")


def build_holding_diagram(scenario: Scenario, meshcat: Meshcat | None = None) -> Diagram:
    """The station with the arm commanded to hold its default pose and the gripper open.

    When the scenario has a robot camera, a CameraRecorder reads its images at the camera's rate.
    """
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(scenario, meshcat))
    hold = builder.AddNamedSystem("ur5_hold", ConstantVectorSource(ur5_default_state(station)))
    builder.Connect(hold.get_output_port(), station.GetInputPort("ur5.desired_state"))
    opening = builder.AddNamedSystem("gripper_open", ConstantVectorSource([0.1]))
    builder.Connect(opening.get_output_port(), station.GetInputPort("gripper.opening"))
    if ROBOT_CAMERA in scenario.cameras:
        camera = scenario.cameras[ROBOT_CAMERA]
        recorder = builder.AddNamedSystem("robot_camera_recorder",
                                          CameraRecorder(period=1.0 / camera.fps))
        for image in ("color_image", "depth_image", "label_image"):
            port = f"{ROBOT_CAMERA}.{image}"
            if station.HasOutputPort(port):
                builder.Connect(station.GetOutputPort(port), recorder.GetInputPort(image))
    return builder.Build()


def tool0_position(diagram: Diagram, context) -> np.ndarray:
    """The UR5 flange's origin in the world frame (m)."""
    plant = diagram.GetSubsystemByName("station").GetSubsystemByName("plant")
    tool0 = plant.GetFrameByName("tool0")
    return tool0.CalcPoseInWorld(plant.GetMyContextFromRoot(context)).translation().copy()


def object_positions(diagram: Diagram, context, scenario: Scenario) -> dict[str, np.ndarray]:
    """Each object's body origin in the world frame (m)."""
    plant = diagram.GetSubsystemByName("station").GetSubsystemByName("plant")
    plant_context = plant.GetMyContextFromRoot(context)
    positions = {}
    for placement in resolve_placements(scenario):
        body = plant.GetBodyByName("body", plant.GetModelInstanceByName(placement.name))
        positions[placement.name] = plant.EvalBodyPoseInWorld(plant_context, body).translation()
    return positions


def simulate(scenario: Scenario, duration: float | None = None, html: str | None = None,
             meshcat: Meshcat | None = None, video: str | None = None,
             realtime: bool = False) -> SimulationResult:
    """Simulates the station holding still for ``duration`` seconds (default: the scenario's).

    With ``html`` it records the run in Meshcat and writes a self-contained replay page there;
    with ``video`` it writes the robot camera's colour frames as an mp4; ``realtime`` paces the
    simulation at wall-clock speed (for watching live Meshcat).
    """
    duration = scenario.simulation_duration if duration is None else duration
    if meshcat is None and html is not None:
        meshcat = Meshcat()
    diagram = build_holding_diagram(scenario, meshcat)
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(1.0 if realtime else 0.0)
    context = simulator.get_mutable_context()
    start_positions = object_positions(diagram, context, scenario)
    p_start_tool0 = tool0_position(diagram, context)
    simulator.Initialize()
    if meshcat is not None:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    wall_start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall_s = time.perf_counter() - wall_start
    end_positions = object_positions(diagram, context, scenario)
    displacements = {name: float(np.linalg.norm(end_positions[name] - start_positions[name]))
                     for name in start_positions}
    tool0_drift = float(np.linalg.norm(tool0_position(diagram, context) - p_start_tool0))
    result = SimulationResult(simulated_s=duration, wall_s=wall_s, tool0_drift=tool0_drift,
                              displacements=displacements)
    if meshcat is not None and html is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        write_text_atomic(html, meshcat.StaticHtml())
        result.html = str(pathlib.Path(html))
    if diagram.HasSubsystemNamed("robot_camera_recorder"):
        recorder = diagram.GetSubsystemByName("robot_camera_recorder")
        frames = recorder.frames(recorder.GetMyContextFromRoot(context))
        result.frames = len(frames)
        if video is not None:
            write_video(video, np.stack([frame.rgb for frame in frames]), fps=1.0 / recorder.period)
    return result
