"""Rendering the GNet data set (`v2c data gnet`): ``SceneBatch`` builds one MultibodyPlant +
SceneGraph + RenderEngineVtk per batch of images (the batch's ``synth.gnet_scenes.ObjectPool``,
table top and lights) and renders each image of it from the robot camera (colour, depth and
label images, then the sensor's noise and the ground truth: ``synth.gnet_scenes``'s module
docstring says what is drawn); ``generate_dataset`` renders and writes a set, in shards and
worker processes.
"""

from __future__ import annotations

import pathlib
import tempfile

import numpy as np
from pydrake.geometry import LightParameter, MakeRenderEngineVtk, RenderEngineVtkParams, Rgba
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.planning import RobotDiagramBuilder
from pydrake.systems.sensors import CameraConfig

from v2c_drake import labels
from v2c_drake.data.gnet_dataset import is_complete
from v2c_drake.gnet.grasp import grasps_from_instance_image
from v2c_drake.parallel import contiguous_parts, default_workers, run_workers
from v2c_drake.progress import progress_bar
from v2c_drake.shifts import (TRAINING, CameraShift, check_same_shifts, check_shifts, held_out_lights, moved_camera,
                              shift_streams)
from v2c_drake.synth.gnet_scenes import (BATCH_SIZE, PARK_X, ObjectPool, RenderedImage, add_table_top, batch_rng,
                                         held_out_table_texture, image_rng, kinect_depth, robot_camera_config,
                                         sensor_rgb, training_table_top, write_example)
from v2c_drake.synth.visual_sdf import object_sdf


class SceneBatch:
    """One plant + SceneGraph + renderer holding a batch's object pool, table and lights.

    ``SceneBatch(rng)`` draws the batch's randomness from ``rng`` (use ``batch_rng``);
    ``render(rng)`` renders one image from an image's stream (use ``image_rng``). ``shifted``:
    shift name -> its batch stream (``shifts.shift_streams(seed, names, 0, batch)``) for the
    batch's held-out shifts (``scale``, ``lighting``, ``table``).
    """

    def __init__(self, rng: np.random.Generator, camera: CameraConfig | None = None,
                 shifted: dict[str, np.random.Generator] | None = None):
        shifted = shifted or {}
        camera = robot_camera_config() if camera is None else camera
        self._color_camera, self._depth_camera = camera.MakeCameras()
        self._X_WC0 = camera.X_PB.GetDeterministicValue() @ camera.X_BC.GetDeterministicValue()
        self._tmp = tempfile.TemporaryDirectory(prefix="v2c_gnet_")

        self.pool = ObjectPool(rng, shifted)  # its draws first, then the lights', the table's, the noise's

        builder = RobotDiagramBuilder(time_step=0.0)  # a plant and SceneGraph, no ports
        plant, scene_graph = builder.plant(), builder.scene_graph()
        scene_graph.AddRenderer(self._color_camera.core().renderer_name(),
                                MakeRenderEngineVtk(self._render_params(rng, camera, shifted.get("lighting"))))
        parser = Parser(plant)
        self._bodies = []
        for k, (name, s) in enumerate(zip(self.pool.categories, self.pool.scales)):
            model = parser.AddModelsFromString(object_sdf(name, f"pool_{k}", float(s)), "sdf")[0]
            self._bodies.append(plant.GetBodyByName("body", model))
        self._add_table(plant, rng, shifted.get("table"))
        plant.Finalize()
        self._label_of_body = {int(b.index()): k for k, b in enumerate(self._bodies)}
        diagram = builder.Build()
        self._plant, self._scene_graph = plant, scene_graph
        self._context = diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)
        self._sg_context = scene_graph.GetMyContextFromRoot(self._context)
        self._world = scene_graph.world_frame_id()
        self._diagram = diagram
        intr = self._color_camera.core().intrinsics()
        self._noise = rng.standard_normal((intr.height(), intr.width(), 3), dtype=np.float32)

    def _render_params(self, rng: np.random.Generator, camera: CameraConfig,
                       lighting: np.random.Generator | None) -> RenderEngineVtkParams:
        """The renderer's lights (``TRAINING``'s; ``lighting``: the held-out stream) and shadows."""
        t = TRAINING
        params = RenderEngineVtkParams()
        params.default_clear_color = camera.background.rgba[:3]
        warm = lambda: Rgba(*np.clip(rng.normal(1.0, 0.06, 3), t.gnet_light_colour_min, 1.0), 1.0)
        lights = [LightParameter(type="directional", frame="camera", color=warm(),
                                 intensity=float(rng.uniform(*t.gnet_headlight_intensity)), direction=[0, 0, 1])]
        for _ in range(int(rng.integers(t.gnet_world_lights[0], t.gnet_world_lights[1] + 1))):
            sigma = t.gnet_world_light_slope_sigma
            d = np.array([rng.normal(0, sigma), rng.normal(0, sigma), -1.0])
            lights.append(LightParameter(type="directional", frame="world", color=warm(),
                                         intensity=float(rng.uniform(*t.gnet_world_light_intensity)),
                                         direction=(d / np.linalg.norm(d)).tolist()))
        params.lights = lights
        params.cast_shadows = bool(rng.random() < t.gnet_shadow_probability) and len(lights) > 1
        if lighting is not None:  # (without shadows: a low light's shadow map leaves artefacts)
            params.lights = held_out_lights(lighting, lights, [t.gnet_headlight_intensity] +
                                            [t.gnet_world_light_intensity] * (len(lights) - 1))
            params.cast_shadows = False
        return params

    def _add_table(self, plant, rng: np.random.Generator, table: np.random.Generator | None) -> None:
        """The table top: ``TRAINING``'s colour and texture, or (``table``: the held-out stream,
        drawn after the nominal draws) a held-out texture."""
        base, texture = training_table_top(rng)
        if table is not None:
            texture = held_out_table_texture(table)
        add_table_top(plant, base, texture, pathlib.Path(self._tmp.name))

    def render(self, rng: np.random.Generator,
               shifted: dict[str, np.random.Generator] | None = None) -> RenderedImage:
        """Arranges a random subset of the pool, jitters the camera and renders one image;
        ``shifted``: shift name -> its image stream for the image's held-out shifts
        (``camera``, ``clutter``, ``noise``)."""
        shifted = shifted or {}
        objects = self.pool.arrange(rng, shifted.get("clutter"))
        used = {p.pool_index: p for p in objects}
        for k, body in enumerate(self._bodies):
            p = used.get(k)
            X_WO = (RigidTransform(RotationMatrix.MakeZRotation(p.yaw), p.xyz) if p is not None
                    else RigidTransform([PARK_X + 0.5 * k, 0.0, 0.0]))
            self._plant.SetFreeBodyPose(self._plant_context, body, X_WO)
        jitter_deg, jitter_m = TRAINING.robot_camera_jitter_deg, TRAINING.robot_camera_jitter_m
        jitter = RigidTransform(RollPitchYaw(np.radians(rng.uniform(-jitter_deg, jitter_deg, 3))),
                                np.zeros(3))
        X_WC = RigidTransform(rng.uniform(-jitter_m, jitter_m, 3)) @ self._X_WC0 @ jitter
        if "camera" in shifted:
            X_WC = moved_camera(shifted["camera"], self._X_WC0, CameraShift())
        query = self._scene_graph.get_query_output_port().Eval(self._sg_context)
        rgb = query.RenderColorImage(self._color_camera, self._world, X_WC).data[..., :3]
        depth = query.RenderDepthImage(self._depth_camera, self._world, X_WC).data[..., 0]
        label = query.RenderLabelImage(self._color_camera, self._world, X_WC).data[..., 0]

        lut = np.zeros(1 << 16, np.uint16)  # render label (a body index) -> instance id
        for body_index, k in self._label_of_body.items():
            if k in used:
                lut[body_index] = used[k].instance
        instances = lut[label.astype(np.int64) & 0xFFFF]
        class_of = np.zeros(len(objects) + 1, np.uint8)
        for p in objects:
            class_of[p.instance] = labels.category(p.category).class_index
        intr = self._color_camera.core().intrinsics()
        return RenderedImage(
            rgb=sensor_rgb(rgb, rng, self._noise, shifted.get("noise")),
            depth=kinect_depth(depth, rng, shifted.get("noise")),
            instances=instances,
            classes=class_of[instances],
            objects=objects,
            X_WC=X_WC,
            intrinsics=dict(width=intr.width(), height=intr.height(), fx=intr.focal_x(),
                            fy=intr.focal_y(), cx=intr.center_x(), cy=intr.center_y()),
            grasps=grasps_from_instance_image(instances, {p.instance: p.category for p in objects}),
        )



def generate_dataset(out: str | pathlib.Path, images: int, seed: int = 0, shard: tuple[int, int] = (0, 1),
                     batch_size: int = BATCH_SIZE, progress: bool = True, workers: int = 1,
                     shifts: tuple[str, ...] = ()) -> tuple[int, int]:
    """Renders images ``shard[0], shard[0] + shard[1], ...`` below ``images`` into ``out`` (the
    format of ``v2c_drake.data.gnet_dataset``), skipping complete ones. Image i belongs to batch
    i // batch_size, whose pool, table and lights come from ``batch_rng(seed, batch)``, and its
    own draws from ``image_rng(seed, i)``, so any sharding gives the same files. ``workers`` > 1
    renders the images in that many processes, each taking a run of consecutive images
    (``parallel.contiguous_parts``), so that each builds only the batches it renders.
    ``shifts``: held-out shift names (``shifts.SHIFTS`` reaching "gnet"), recorded in every
    image's JSON; a folder holding images of other shifts is refused (InputError). Returns
    (rendered, skipped)."""
    shifts = check_shifts(shifts, "--shift", applies_to="gnet")
    out = pathlib.Path(out)
    check_same_shifts(out, shifts)
    todo = range(shard[0], images, shard[1])
    # the images still to render, as one int64 array: 8 bytes an image, not a Python list's ~36
    # (peak memory over 30 s at --images 1,000,000: 496 MB so, 539 MB as a list; 488 MB at 2,000)
    pending = np.fromiter((i for i in todo if not is_complete(out, i)), np.int64, count=-1)
    parts = contiguous_parts(pending, workers)
    if len(parts) > 1:
        run_workers(render_images, [{"indices": part} for part in parts], out=out, seed=seed,
                    batch_size=batch_size, progress=progress, shifts=shifts)
    elif parts:
        render_images(out, parts[0], seed, batch_size, progress, shifts)
    return len(pending), len(todo) - len(pending)


def render_images(out: pathlib.Path, indices: np.ndarray, seed: int, batch_size: int = BATCH_SIZE,
                  progress: bool = True, shifts: tuple[str, ...] = ()) -> None:
    """Renders and writes images ``indices`` (ascending integers), building each batch's scene
    once."""
    batch, current = None, None
    for i in map(int, progress_bar(indices, unit="img", desc="gnet data", disable=not progress)):
        if i // batch_size != current:
            current = i // batch_size
            batch = SceneBatch(batch_rng(seed, current), shifted=shift_streams(seed, shifts, 0, current))
        image = batch.render(image_rng(seed, i), shift_streams(seed, shifts, 1, i))
        write_example(out, i, seed, image, shifts)


def synth_images_per_s(images: int = 200, workers: int | None = None) -> float:
    """Images per second that ``generate_dataset`` renders and writes with ``workers`` processes
    (default: one per core) as `v2c data gnet` runs it: batches of 50 (each: plant, renderer and
    pool built once, then each image posed, rendered, noised, labelled and written) into a
    temporary directory, the workers' start-up included."""
    import time

    with tempfile.TemporaryDirectory(prefix="v2c_gnet_bench_") as tmp:
        t0 = time.perf_counter()
        generate_dataset(tmp, images, seed=0, progress=False, workers=workers or default_workers())
        return images / (time.perf_counter() - t0)
