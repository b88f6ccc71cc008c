"""`v2c run`: a scenario's demonstrations watched, captioned and carried out by the UR5.

For each demonstration in order: its clip (the scenario's video file, or rendered by the demo
synthesizer from the scenario's table and the demonstrated command) plays into the captioner;
when it ends, the sentence goes through the interpreter to the planner, which finds the grasps in
the robot camera's image and carries the task out. Each step's diagram starts from the world as
the step before left it. Success is judged from the final simulated state: the demonstrated
object rests on or in the demonstrated target (``v2c_drake.placement``), whatever the robot
understood.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from systems.pick_place_planner import DONE, FAILED
from systems.station import make_control_plant
from v2c_drake import labels
from v2c_drake.apps.contact_sheet import sheet_row, write_sheet
from v2c_drake.apps.demo_data import render_demo
from v2c_drake.apps.diagrams import make_imitation_diagram
from v2c_drake.commands import CommandError, Idle, PickPlace, parse, task_for
from v2c_drake.io import write_text_atomic
from v2c_drake.paths import resolve
from v2c_drake.placement import judge_placement
from v2c_drake.planning.grasp_pose import CameraModel, grasp_height, top_down_rotation, world_to_pixel
from v2c_drake.planning.ik import ArmIk
from v2c_drake.scenario import ROBOT_CAMERA, Scenario, resolve_placements
from v2c_drake.shifts import SHIFTS, TRAINING
from v2c_drake.synth import demos
from v2c_drake.video import read_video

SETTLE_S = 1.0  # simulated time after the plan ends, before the outcome is judged
EXECUTION_LIMIT_S = 40.0  # a plan that has not ended this long after the clip is a failure


@dataclasses.dataclass
class StepReport:
    """One demonstration and what the robot made of it.

    ``stage`` names where a failure happened: caption (the sentence differs from the one
    demonstrated), interpreter (the sentence gave no task), grasp (the planner failed, or the
    object was not carried), place (the object did not end on/in its target); None on success.
    """

    demonstrated: str
    command: str = ""
    task: str = ""
    grasps: list[dict] = dataclasses.field(default_factory=list)
    events: list[str] = dataclasses.field(default_factory=list)
    success: bool = False
    stage: str | None = None
    reason: str = ""
    sheet_row: np.ndarray | None = dataclasses.field(default=None, repr=False)  # not in the JSON


@dataclasses.dataclass
class RunReport:
    scenario: str
    steps: list[StepReport]
    wall_s: float
    simulated_s: float
    html: str | None = None
    sheet: str | None = None

    @property
    def success(self) -> bool:
        return all(step.success for step in self.steps)

    @property
    def reason(self) -> str:
        failed = [step for step in self.steps if not step.success]
        return failed[0].reason if failed else "every demonstrated task was carried out"

    def to_json(self) -> dict:
        return {"command": " ; ".join(step.command for step in self.steps),
                "success": self.success, "reason": self.reason, "wall_s": self.wall_s,
                "simulated_s": self.simulated_s, "scenario": self.scenario, "html": self.html,
                "contact_sheet": self.sheet,
                "steps": [{k: v for k, v in dataclasses.asdict(s).items() if k != "sheet_row"}
                          for s in self.steps]}


def demo_spec_for(scenario: Scenario, index: int) -> demos.DemoSpec:
    """The clip of the scenario's demonstration ``index``: its table, its command, the scenario's
    demo camera, a hand and lighting drawn from ``random_seed``, and its ``shifts`` that reach
    the demonstration. The object and target are the first objects of the command's categories
    (``missing_from_table`` is empty)."""
    command = parse(scenario.demonstrations[index].command)
    placements = tuple(resolve_placements(scenario))
    by_category = {}
    for placement in placements:
        by_category.setdefault(placement.category, placement.name)
    rng = demos.clip_rng(scenario.random_seed, index)
    moved = target = None
    if command.verb != "wait":
        moved, target = by_category[command.obj], by_category[command.target]
    spec = demos.DemoSpec(
        clip_id=f"demonstration_{index}", seed=scenario.random_seed, index=index,
        command=str(command), placements=placements, moved=moved, target=target,
        num_frames=int(TRAINING.demo_scenario_duration_s * demos.FPS) + 1, skin_rgba=tuple(demos.skin_tone(rng)),
        X_WC=scenario.demo_camera.X_PB.GetDeterministicValue(),
        lights=(((0.2, 0.1, -1.0 / math.sqrt(1.05)), 1.0, (1.0, 1.0, 1.0)),),
        place_offset=(0.0, 0.0), place_yaw=0.0, hover=(0.5, 0.0))
    demo_shifts = tuple(name for name in scenario.shifts if "caption" in SHIFTS[name].figures)
    return demos.shifted_spec(spec, demo_shifts, TRAINING.demo_scenario_duration_s,
                              scenario.demo_camera.X_PB.GetDeterministicValue())


def missing_from_table(scenario: Scenario, command: str) -> list[str]:
    """The categories ``command`` names that the scenario does not place on the table."""
    parsed = parse(command)
    on_table = {p.category for p in resolve_placements(scenario)}
    return [name for name in (parsed.obj, parsed.target) if name and name not in on_table]


def why_not_seen(scenario: Scenario, category: str) -> str:
    """Why the robot camera found no ``category`` although the scenario places one on the table:
    beyond the arm's reach (no inverse kinematics solution for a top-down grasp above it, at
    either of two jaw directions), outside the robot camera's view, or missed by the detector."""
    placement = next(p for p in resolve_placements(scenario) if p.category == category)
    height = labels.category(category).height
    where = f"the {category} at ({placement.x:.2f}, {placement.y:.2f}) m"
    ik = ArmIk(make_control_plant(scenario))
    q_home = ik.plant.GetDefaultPositions()[:6]
    p_WG = [placement.x, placement.y, grasp_height(height)]
    if not any(ik.solve(RigidTransform(top_down_rotation(np.array([math.cos(a), math.sin(a), 0.0])),
                                       p_WG), q_home).success for a in (0.0, math.pi / 2)):
        return f"{where} is beyond the arm's reach"
    camera = CameraModel.from_config(scenario.cameras[ROBOT_CAMERA])
    u, v, depth = world_to_pixel(np.array([placement.x, placement.y, height / 2]), camera)
    if not (depth > 0 and 0 <= u < camera.width and 0 <= v < camera.height):
        return f"{where} is outside the robot camera's view"
    return f"the grasp detector did not find {where}"


def demonstration_clip(scenario: Scenario, index: int) -> tuple[np.ndarray, float]:
    """The clip of demonstration ``index``: (T, H, W, 3) uint8 RGB frames and their rate (fps)."""
    video = scenario.demonstrations[index].video
    if video:
        return read_video(resolve(video))
    clip = render_demo(demo_spec_for(scenario, index), scenario.demo_camera)
    return clip.frames, float(demos.FPS)


def _categories_by_instance(scenario: Scenario) -> dict[str, str]:
    return {p.name: p.category for p in resolve_placements(scenario)}


def _plant(diagram):
    """The station's MultibodyPlant inside an imitation diagram (``make_imitation_diagram``)."""
    return diagram.GetSubsystemByName("pick_place").GetSubsystemByName("station").GetSubsystemByName("plant")


def _object_poses(diagram, context, scenario: Scenario) -> dict:
    plant = _plant(diagram)
    plant_context = plant.GetMyContextFromRoot(context)
    return {name: plant.EvalBodyPoseInWorld(
        plant_context, plant.GetBodyByName("body", plant.GetModelInstanceByName(name)))
        for name in _categories_by_instance(scenario)}


def _judge(demonstrated: str, caption_wrong: bool, scenario: Scenario, start: dict,
           end: dict) -> tuple[bool, str | None, str]:
    """(success, stage, reason) of a step whose plan ran, from the objects' poses (``start``,
    ``end``: object instance name -> X_WO).

    The demonstrated task is judged, not the one the robot understood: a wrong caption that
    the robot carried out faithfully moved the wrong object, and fails at the caption stage
    (as every failure after a wrong caption does). A demonstrated object or target that is not
    on the table fails at the interpreter stage, which grounds the command in the detections.
    """
    task = task_for(parse(demonstrated))
    if isinstance(task, Idle):
        return False, "caption", "a wait was demonstrated, but the robot carried out a task"
    success, stage, reason = _judge_placement(task, scenario, start, end)
    return success, ("caption" if caption_wrong and not success else stage), reason


def _judge_placement(task: PickPlace, scenario: Scenario, start: dict,
                     end: dict) -> tuple[bool, str | None, str]:
    """(success, stage, reason) of ``task`` from the objects' poses (see ``_judge``)."""
    categories = _categories_by_instance(scenario)
    objects = [n for n, c in categories.items() if c == task.obj]
    targets = [n for n, c in categories.items() if c == task.target]
    for category, present in ((task.obj, objects), (task.target, targets)):
        if not present:
            return False, "interpreter", f"there is no {category} on the table"
    verdicts = [judge_placement(task.obj, end[o], task.target, end[t])
                for o in objects for t in targets if o != t]
    for verdict in verdicts:
        if verdict.success:
            return True, None, verdict.reason
    moved = max(np.linalg.norm(end[o].translation() - start[o].translation()) for o in objects)
    if moved < 0.02:
        return False, "grasp", f"the {task.obj} was not picked up (moved {moved * 100:.1f} cm)"
    return False, "place", verdicts[0].reason if verdicts else f"no other {task.target} to place on"


def _named_categories(sentence: str) -> list[str]:
    """The object and target a sentence names (none when it does not parse or is a wait)."""
    try:
        command = parse(sentence)
    except CommandError:
        return []
    return [name for name in (command.obj, command.target) if name]


def run_step(scenario: Scenario, index: int, positions: np.ndarray | None,
             meshcat: Meshcat | None, log=print, start_time: float = 0.0
             ) -> tuple[StepReport, np.ndarray, float]:
    """Runs demonstration ``index`` from plant ``positions`` (None: the scenario's start) and
    simulated time ``start_time`` (s; so that one Meshcat recording holds every step).
    Returns the report, the plant's final positions and the simulated time it ended at."""
    demonstrated = scenario.demonstrations[index].command
    report = StepReport(demonstrated=demonstrated)
    missing = missing_from_table(scenario, demonstrated)
    if missing and not scenario.demonstrations[index].video:
        report.stage = "interpreter"
        report.reason = (f"the robot stays idle: the demonstrated {missing[0]} is not on the "
                         f"table, so there is no demonstration to render")
        log(f"[{index + 1}] {report.reason}")
        return report, positions, start_time
    frames, fps = demonstration_clip(scenario, index)
    log(f"[{index + 1}] demonstration: {len(frames)} frames at {fps:g} fps "
        f"({'from ' + scenario.demonstrations[index].video if scenario.demonstrations[index].video else 'rendered'})")
    diagram = make_imitation_diagram(scenario, frames, fps, demonstrated, meshcat=meshcat,
                                     start_time=start_time)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    context.SetTime(start_time)
    plant = _plant(diagram)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    if positions is not None:
        plant.SetPositions(plant_context, positions)
    start = _object_poses(diagram, context, scenario)
    simulator.Initialize()
    clip_end = start_time + (len(frames) - 1) / fps
    simulator.AdvanceTo(clip_end + 0.1)  # the clip plays; the captioner speaks at its end
    report.command = diagram.GetOutputPort("sentence").Eval(context)
    task = diagram.GetOutputPort("task").Eval(context)
    report.task = str(task)
    grasps = diagram.GetOutputPort("grasps").Eval(context)
    report.grasps = [g.to_dict() for g in grasps]
    robot_rgb = diagram.GetOutputPort("robot_camera.color_image").Eval(context).data[:, :, :3]
    # the captioner's VDM and views (the oracle captioner makes none: the row shows no VDM)
    vdm_views = (diagram.GetOutputPort("vdm_views").Eval(context)
                 if diagram.HasOutputPort("vdm_views") else None)
    report.sheet_row = sheet_row(frames, vdm_views, robot_rgb, grasps,
                                 f"[{index + 1}] demonstrated: {demonstrated} | understood: "
                                 f"{report.command or '(nothing)'}")
    log(f"[{index + 1}] understood: {report.command!r} (demonstrated: {demonstrated!r})")
    log(f"[{index + 1}] grasps: " + ", ".join(
        f"{g['label']} at ({g['x']:.0f}, {g['y']:.0f}) px" for g in report.grasps))
    caption_wrong = report.command != str(parse(demonstrated))
    if isinstance(task, Idle):
        report.stage = "caption" if caption_wrong else "interpreter"
        report.reason = f"the robot stays idle: {task.reason}"
        unseen = [name for name in _named_categories(report.command)
                  if name not in {g.label for g in grasps}
                  and name not in missing_from_table(scenario, report.command)]
        if unseen:
            report.reason += f" ({why_not_seen(scenario, unseen[0])})"
        report.success = parse(demonstrated).verb == "wait" and not caption_wrong
        if report.success:
            report.stage, report.reason = None, "a wait was demonstrated and the robot waited"
        log(f"[{index + 1}] {report.reason}")
        return report, plant.GetPositions(plant_context), context.get_time()
    log(f"[{index + 1}] task: pick the {task.obj}, put it {task.relation} the {task.target}")
    status = diagram.GetOutputPort("planner_status").Eval(context)
    while status.mode not in (DONE, FAILED) and context.get_time() < clip_end + EXECUTION_LIMIT_S:
        simulator.AdvanceTo(context.get_time() + 0.5)
        status = diagram.GetOutputPort("planner_status").Eval(context)
    if status.plan is not None:
        for name, t in status.plan.keyframe_times.items():
            report.events.append(f"{name} at t = {status.start_time + t:.1f} s")
            log(f"[{index + 1}]   {name:<10} t = {status.start_time + t:5.1f} s")
    if status.mode != DONE:
        report.stage = "grasp"
        report.reason = f"planning failed: {status.reason}" if status.mode == FAILED else \
            f"the plan did not end within {EXECUTION_LIMIT_S:.0f} s"
        log(f"[{index + 1}] {report.reason}; the arm stayed where it was")
        return report, plant.GetPositions(plant_context), context.get_time()
    simulator.AdvanceTo(context.get_time() + SETTLE_S)
    report.success, report.stage, report.reason = _judge(
        demonstrated, caption_wrong, scenario, start, _object_poses(diagram, context, scenario))
    log(f"[{index + 1}] {'success' if report.success else 'failure'}: {report.reason}")
    return report, plant.GetPositions(plant_context), context.get_time()


def run_scenario(scenario: Scenario, name: str, html: str | None = None, sheet: str | None = None,
                 meshcat: Meshcat | None = None, log=print) -> RunReport:
    """Every demonstration of ``scenario`` in turn (stopping at the first that fails); writes
    the Meshcat replay to ``html`` and the contact sheet PNG to ``sheet``."""
    if not scenario.demonstrations:
        raise ValueError(f"{name}: the scenario has no demonstrations to imitate")
    if meshcat is None and html is not None:
        meshcat = Meshcat()
    wall_start = time.perf_counter()
    steps, positions, simulated = [], None, 0.0
    if meshcat is not None:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    for index in range(len(scenario.demonstrations)):
        step, positions, simulated = run_step(scenario, index, positions, meshcat, log,
                                              start_time=simulated)
        steps.append(step)
        if not step.success:
            break
    report = RunReport(scenario=name, steps=steps, wall_s=time.perf_counter() - wall_start,
                       simulated_s=simulated)
    if meshcat is not None and html is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        write_text_atomic(html, meshcat.StaticHtml())
        report.html = html
    if sheet is not None:
        rows = [step.sheet_row for step in steps if step.sheet_row is not None]
        if rows:  # a step that rendered nothing has no row
            write_sheet(sheet, rows)
            report.sheet = sheet
    return report


def write_report(path: str, report: RunReport) -> None:
    write_text_atomic(path, json.dumps(report.to_json(), indent=2) + "\n")

