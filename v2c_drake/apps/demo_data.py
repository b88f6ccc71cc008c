"""Rendering demonstration clips (`v2c data demos`): ``render_demo`` builds a clip's scene (a
``synth.demos.DemoSpec``: everything random about it) as a MultibodyPlant + SceneGraph without a
robot (table and objects as ``synth.visual_sdf`` models with their round shapes as coarse
meshes, the hand of ``synth.hand``; every body is free and posed per frame with
``SetFreeBodyPose``, nothing is simulated) and renders it with ``QueryObject.RenderColorImage``
from the demo camera at 15 fps, cropped to the central square; ``generate_demos`` renders and
writes a set, in shards and worker processes (``synth.demos``'s module docstring says what is
drawn and what is written).
"""

from __future__ import annotations

import dataclasses
import pathlib
import tempfile
import time

import numpy as np
from pydrake.geometry import LightParameter, MakeRenderEngineVtk, RenderEngineVtkParams, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.planning import RobotDiagramBuilder
from pydrake.systems.sensors import CameraConfig

from v2c_drake.calibration import add_board
from v2c_drake.errors import InputError
from v2c_drake.parallel import default_workers, run_workers, worker_shards
from v2c_drake.planning.grasp_pose import CameraModel
from v2c_drake.progress import progress_bar
from v2c_drake.scenario import Scenario
from v2c_drake.shifts import (DEMO_RANGES, check_same_shifts, check_shifts, line_blur, motion_blur,
                              shift_streams)
from v2c_drake.synth.demos import (DemoClip, DemoSpec, check_same_ranges, demo_camera, demo_keyframes,
                                   hand_in_view, interpolate_keys, sample_demo, write_demo, write_split_annotations)
from v2c_drake.synth.gnet_scenes import add_table_top, held_out_table_texture, training_table_top
from v2c_drake.synth.hand import add_hand, hand_body_poses
from v2c_drake.synth.visual_sdf import TABLE, object_sdf, visual_sdf


def _square(image: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    s = min(h, w)
    return image[(h - s) // 2:(h - s) // 2 + s, (w - s) // 2:(w - s) // 2 + s]


def add_station_table(parser: Parser) -> None:
    """The station's plain table (``synth.visual_sdf``'s visual model), welded to the world."""
    (table,) = parser.AddModelsFromString(visual_sdf(TABLE, "table"), "sdf")
    parser.plant().WeldFrames(parser.plant().world_frame(), parser.plant().GetFrameByName("table_top", table))


def render_demo(spec: DemoSpec, camera: CameraConfig) -> DemoClip:
    """Builds the demo scene of ``spec`` and renders its frames (see the module docstring)."""
    renderer_shifts = shift_streams(spec.seed, tuple(n for n in spec.shifts if n in ("table", "noise")),
                                    3, spec.index)
    builder = RobotDiagramBuilder(time_step=0.0)  # a plant and SceneGraph, no ports
    plant, scene_graph = builder.plant(), builder.scene_graph()
    lights = [LightParameter(type="directional", frame="world", direction=list(d), intensity=i,
                             color=Rgba(*rgb, 1.0)) for d, i, rgb in spec.lights]
    scene_graph.AddRenderer(camera.renderer_name, MakeRenderEngineVtk(RenderEngineVtkParams(
        lights=lights, default_clear_color=list(camera.background.rgba[:3]))))
    parser = Parser(plant)
    with tempfile.TemporaryDirectory(prefix="v2c_demo_") as folder:
        if "table" in renderer_shifts:
            texture = held_out_table_texture(renderer_shifts["table"])
            add_table_top(plant, texture.reshape(-1, 3).mean(axis=0) / 255.0, texture, pathlib.Path(folder))
        elif spec.table_seed is not None:
            add_table_top(plant, *training_table_top(np.random.default_rng(spec.table_seed)), pathlib.Path(folder))
        else:
            add_station_table(parser)
        clip = _render_frames(spec, camera, builder, parser)
    if "noise" in renderer_shifts:
        clip.frames = motion_blur(clip.frames, renderer_shifts["noise"])
    elif spec.blur is not None:
        clip.frames = line_blur(clip.frames, *spec.blur)
    return clip


def _render_frames(spec: DemoSpec, camera: CameraConfig, builder: RobotDiagramBuilder,
                   parser: Parser) -> DemoClip:
    """The objects and the hand added to ``builder``'s plant (the table already in it), and the
    clip's frames rendered."""
    plant, scene_graph = builder.plant(), builder.scene_graph()
    bodies = []
    for placement in spec.placements:
        (instance,) = parser.AddModelsFromString(object_sdf(placement.category, placement.name, coarse=True), "sdf")
        bodies.append(plant.GetBodyByName("body", instance))
    hand = add_hand(plant, np.array(spec.skin_rgba), right=spec.hand == "righthand")
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    sg_context = scene_graph.GetMyContextFromRoot(context)
    rest = {}
    for placement, body in zip(spec.placements, bodies):
        rest[placement.name] = RigidTransform(RotationMatrix.MakeZRotation(placement.yaw),
                                              [placement.x, placement.y, 0.0])
        plant.SetFreeBodyPose(plant_context, body, rest[placement.name])
    label_to_instance = np.zeros(plant.num_bodies() + 1, np.uint8)
    for i, body in enumerate(bodies):
        label_to_instance[int(body.index())] = i + 1
    moved_body = bodies[[p.name for p in spec.placements].index(spec.moved)] if spec.moved else None

    color_camera, _ = camera.MakeCameras()
    world = scene_graph.world_frame_id()
    keys, X_PO, X_WO1 = demo_keyframes(spec, hand)
    intr = color_camera.core().intrinsics()
    X_CW = spec.X_WC.inverse()
    n, side = spec.num_frames, min(intr.width(), intr.height())
    frames = np.empty((n, side, side, 3), np.uint8)  # filled in place: no copy of the clip at the end
    visible = []
    first = last = None
    for i in range(n):
        X_WP, closure, holding, released = interpolate_keys(keys, i / (n - 1))
        poses = hand_body_poses(hand, X_WP, closure)
        for name, X in poses.items():
            plant.SetFreeBodyPose(plant_context, hand.bodies[name], X)
        if moved_body is not None:
            X_WO = X_WP @ X_PO if holding else (X_WO1 if released else rest[spec.moved])
            plant.SetFreeBodyPose(plant_context, moved_body, X_WO)
        query = scene_graph.get_query_output_port().Eval(sg_context)
        rgb = query.RenderColorImage(color_camera, world, spec.X_WC).data[:, :, :3]
        frames[i] = _square(rgb)
        if i in (0, n - 1):
            label = query.RenderLabelImage(color_camera, world, spec.X_WC).data[:, :, 0]
            label = np.where((label >= 0) & (label < len(label_to_instance)), label, 0)
            inst = _square(label_to_instance[label])
            first, last = (inst, last) if i == 0 else (first, inst)
        visible.append(hand_in_view(poses, X_CW, intr))
    return DemoClip(spec, frames, first, last, visible)


@dataclasses.dataclass
class GenerationSummary:
    rendered: int
    skipped: int
    wall_s: float
    splits: dict[str, int]

    @property
    def clips_per_s(self) -> float:
        return self.rendered / self.wall_s if self.wall_s > 0 else 0.0


def generate_demos(out: str | pathlib.Path, num_clips: int, seed: int,
                   shard: tuple[int, int] = (0, 1), progress: bool = True, workers: int = 1,
                   annotate: bool = True, shifts: tuple[str, ...] = (), ranges: str = "station") -> GenerationSummary:
    """Renders clips ``index = shard_i, shard_i + n, ...`` below ``num_clips`` into ``out``,
    skipping finished ones, then (``annotate``) rebuilds train.txt/val.txt/test.txt from all clips
    present. Clip ``index`` depends only on (seed, index), so shards together equal one run;
    ``workers`` > 1 splits the shard among that many processes (``v2c_drake.parallel``).
    ``shifts``: held-out shift names reaching "caption" (``v2c_drake.shifts``); a folder holding
    clips of other shifts is refused (InputError). ``ranges``: a name of ``shifts.DEMO_RANGES``; a
    folder holding clips of other ranges is refused too."""
    if num_clips < 1:
        raise InputError(f"--clips {num_clips}: expected at least 1")
    if ranges not in DEMO_RANGES:
        raise InputError(f"--ranges {ranges}: allowed {', '.join(DEMO_RANGES)}")
    shifts = check_shifts(shifts, "--shift", applies_to="caption")
    out = pathlib.Path(out)
    check_same_shifts(out, shifts)
    check_same_ranges(out, ranges)
    start = time.perf_counter()
    workers = min(workers, len(range(shard[0], num_clips, shard[1])))  # no more than the clips
    if workers > 1:
        parts = run_workers(generate_demos, [{"shard": s} for s in worker_shards(shard, workers)],
                            out=out, num_clips=num_clips, seed=seed, progress=progress, annotate=False,
                            shifts=shifts, ranges=ranges)
        rendered, skipped = sum(p.rendered for p in parts), sum(p.skipped for p in parts)
    else:
        camera = demo_camera()
        indices = range(shard[0], num_clips, shard[1])
        todo = [i for i in indices if not (out / "clips" / f"demo_{i:05d}.json").is_file()]
        for index in progress_bar(todo, desc="demos", unit="clip", disable=not progress):
            write_demo(out, render_demo(sample_demo(seed, index, camera, shifts, ranges), camera))
        rendered, skipped = len(todo), len(indices) - len(todo)
    wall = time.perf_counter() - start
    splits = write_split_annotations(out, num_clips, seed) if annotate else {}
    return GenerationSummary(rendered, skipped, wall, splits)


def synth_clips_per_s(num_clips: int = 12, workers: int | None = None) -> float:
    """Benchmark: demo clips rendered and written per second by ``generate_demos`` with
    ``workers`` processes (default: one per core) as `v2c data demos` runs it, into a temp dir,
    the workers' start-up included."""

    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        generate_demos(tmp, num_clips, seed=1, progress=False, workers=workers or default_workers())
        return num_clips / (time.perf_counter() - start)


def render_board_view(scenario: Scenario, X_WC: RigidTransform | None = None) -> np.ndarray:
    """What the scenario's demo camera (at its calibrated pose, or at ``X_WC``: the optical
    frame in the world) sees of its ``calibration_board`` on the empty station table, lit by the
    camera's headlight: (H, W, 3) uint8 RGB at the camera's own resolution (not cropped)."""
    camera = scenario.demo_camera
    builder = RobotDiagramBuilder(time_step=0.0)  # a plant and SceneGraph, no ports
    plant, scene_graph = builder.plant(), builder.scene_graph()
    scene_graph.AddRenderer(camera.renderer_name, MakeRenderEngineVtk(RenderEngineVtkParams(
        default_clear_color=list(camera.background.rgba[:3]))))
    add_station_table(Parser(plant))
    with tempfile.TemporaryDirectory(prefix="v2c_board_") as folder:
        add_board(plant, scenario.calibration_board, pathlib.Path(folder))
        plant.Finalize()
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        color_camera, _ = camera.MakeCameras()
        if X_WC is None:
            X_WC = CameraModel.from_config(camera).X_WC
        query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
        return query.RenderColorImage(color_camera, scene_graph.world_frame_id(), X_WC).data[:, :, :3].copy()
