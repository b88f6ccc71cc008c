"""Synthetic RGBD table scenes for GNet, as the robot camera sees them, rendered fast.

Speed comes from building one MultibodyPlant + SceneGraph per *batch* of images rather than a
diagram per image. A batch (``SceneBatch``) holds:

- a pool of objects: every category of labels.py once, and ``POOL_EXTRA`` random categories a
  second time. Each pool object is uniformly scaled by its own factor in [0.9, 1.1] (object size
  +-10% per batch), by parsing ``synth.visual_sdf.object_sdf``: the category's SDF text scaled
  in memory, its collision elements dropped (only visuals are needed), so no files are written
  for the objects.
- the table top as our own visual box (the station's table spans x -0.35..1.05, y -0.6..0.6, top at
  z = 0) whose colour is random and, with probability 0.6, textured by a procedural PNG (noise,
  wood grain or tiles) written to a temporary directory and used as its ``diffuse_map``.
- RenderEngineVtk with random lights: always a light in the camera frame (the station's default
  headlight), plus 0-2 directional world lights of random direction, colour and intensity, and
  shadows on or off.

For each image (``SceneBatch.render``) a subset of 3-10 pool objects (about 7) is posed
kinematically with ``SetFreeBodyPose`` on the plant's context (no simulation) at random
non-overlapping poses in the table region the camera sees (``REGION_X``, ``REGION_Y`` bound each
footprint), including touching neighbours: fruit resting on a plate (on its base, z =
``PLATE_BASE``) or in a cup (on its floor, z = ``CUP_FLOOR``), and a block flush against a block
of another category. The others are parked far outside the view. The camera (the scenario's
``robot_camera``: 480x360, fov_y 45 deg, at (0.52, 0, 0.85) looking down) is jittered by up to
3 cm and 3 degrees per image, and colour, depth and label images are rendered directly with
``QueryObject.RenderColorImage`` / ``RenderDepthImage`` / ``RenderLabelImage``.

The depth image then gets Kinect-like noise (Gaussian, sigma(z) = 1.2 mm + 1.9 mm/m^2 (z -
0.4 m)^2 with z in metres, Nguyen et al. 2012; quantised to 1 mm) and holes (0): dropout in a band
at depth discontinuities, plus a few random elliptical blobs. The colour image gets mild sensor
noise. Labels are exact (from the label render, before any noise).

All randomness flows from numpy Generators: ``batch_rng(seed, b)`` for batch b and
``image_rng(seed, i)`` for image i, so any image can be re-rendered alone (shards are identical
to a single run). The ranges are ``shifts.TRAINING``'s.

Held-out shifts (``shifts.SHIFTS``; ``generate_dataset(shifts=...)``) draw from their own
streams (``shifts.shift_rng(seed, name, 0, b)`` per batch, ``(..., 1, i)`` per image) after every
nominal draw is made, and replace only what they name: ``camera`` the camera pose (instead of
the jitter), ``lighting`` the lights, ``table`` the table top (a held-out texture family and
colour), ``scale`` the pool's size factors (the arrangement then follows the sizes), ``clutter``
adds objects to the nominal arrangement up to 11-14, ``noise`` the depth and colour noise.
"""

from __future__ import annotations

import json
import math
import pathlib
import tempfile
from dataclasses import dataclass

import cv2
import numpy as np
from pydrake.geometry import (Box, GeometryInstance, IllustrationProperties, LightParameter,
                              MakeRenderEngineVtk, PerceptionProperties, RenderEngineVtkParams,
                              Rgba)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.planning import RobotDiagramBuilder
from pydrake.systems.sensors import CameraConfig

from v2c_drake import labels
from v2c_drake.data.gnet_dataset import image_split, is_complete, stem
from v2c_drake.gnet.colour_mask import mask_box
from v2c_drake.gnet.grasp import Grasp, grasps_from_instance_image
from v2c_drake.io import atomic_path, write_text_atomic
from v2c_drake.parallel import contiguous_parts, default_workers, run_workers
from v2c_drake.paths import DEFAULT_SCENARIO
from v2c_drake.progress import progress_bar
from v2c_drake.scenario import TABLE_X, TABLE_Y, load_scenario
from v2c_drake.shifts import (TRAINING, CameraShift, ClutterShift, NoiseShift, TableShift, check_same_shifts,
                              check_shifts, held_out, held_out_lights, moved_camera, shift_streams)
from v2c_drake.synth.visual_sdf import object_sdf

POOL_EXTRA = 5  # categories present twice in a batch's pool
REGION_X = (0.24, 0.80)  # metres: every object's footprint lies inside this table region, which
REGION_Y = (-0.38, 0.38)  # the robot camera sees whole even with objects 10 cm tall and jitter
PLATE_BASE = labels.PLATE_BASE_HEIGHT  # metres: top of a plate's base disk
CUP_FLOOR = labels.CUP_FLOOR_HEIGHT  # metres: top of a cup's floor; its wall is 5 mm thick
CUP_WALL = 0.005
GAP = 0.004  # metres: clearance between footprints of objects that are not touching
PARK_X = 20.0  # parked objects stand at x >= this, far outside the view


def batch_rng(seed: int, batch: int) -> np.random.Generator:
    """The random stream of batch ``batch`` (pool, sizes, table, lights)."""
    return np.random.default_rng([seed, 0, batch])


def image_rng(seed: int, index: int) -> np.random.Generator:
    """The random stream of image ``index`` (subset, poses, camera jitter, noise)."""
    return np.random.default_rng([seed, 1, index])


def robot_camera_config() -> CameraConfig:
    """The ``robot_camera`` of the default scenario (stack_blocks.yaml)."""
    return load_scenario(DEFAULT_SCENARIO).cameras["robot_camera"]


@dataclass(frozen=True)
class PlacedObject:
    """One object of a rendered image.

    ``instance``: id in the instance image (1..); ``pool_index``: which pool body;
    ``xyz`` (m) and ``yaw`` (rad): the model frame (footprint centre) in the world;
    ``scale``: its size factor; ``resting_on``: the instance it stands on/in, or 0 (the table).
    """

    category: str
    instance: int
    pool_index: int
    xyz: tuple[float, float, float]
    yaw: float
    scale: float
    resting_on: int = 0


@dataclass
class RenderedImage:
    """One synthetic image and its ground truth.

    ``rgb`` HxWx3 uint8; ``depth`` HxW float32 metres with noise, 0 = hole; ``instances`` HxW
    uint16 (0 = background/table, k = ``objects[k-1]``); ``classes`` HxW uint8 class index
    (0 = background); ``X_WC`` the camera pose (RigidTransform, camera frame: +z forward, +x
    right, +y down); ``intrinsics`` dict width, height, fx, fy, cx, cy (pixels); ``grasps``
    instance -> ground-truth Grasp (``grasps_from_instance_image``) of the visible objects.
    """

    rgb: np.ndarray
    depth: np.ndarray
    instances: np.ndarray
    classes: np.ndarray
    objects: list[PlacedObject]
    X_WC: RigidTransform
    intrinsics: dict
    grasps: dict[int, Grasp]


def table_texture(rng: np.random.Generator, base: np.ndarray, size: int = 256) -> np.ndarray:
    """A random procedural table texture (size x size x 3 uint8, RGB) around colour ``base``
    (linear RGB in [0, 1]): one of ``TRAINING.table_textures``, smooth noise, wood grain or tiles."""
    kind = rng.choice(list(TRAINING.table_textures))
    h = np.zeros((size, size), np.float32)
    for cells, amp in ((4, 0.5), (16, 0.3), (64, 0.2)):  # multi-scale value noise
        coarse = rng.normal(0, 1, (cells, cells)).astype(np.float32)
        h += amp * cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC)
    if kind == "wood":
        y = np.arange(size, dtype=np.float32)[:, None]
        h = np.sin(2 * np.pi * (y / rng.uniform(8, 30) + 0.6 * h)) + 0.3 * h
    elif kind == "tiles":
        n = int(rng.integers(2, 6))
        yy, xx = np.mgrid[0:size, 0:size]
        grout = ((yy % (size // n)) < 3) | ((xx % (size // n)) < 3)
        h = 0.3 * h
        h[grout] = -2.0
    contrast = rng.uniform(0.04, 0.15)
    img = np.clip(base[None, None, :] * (1 + contrast * h[..., None]), 0, 1)
    return (img * 255).astype(np.uint8)


def training_table_top(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None]:
    """A table top of the training ranges: (colour, linear RGB in [0, 1]; texture, a
    ``table_texture`` around it, or None for a plain top), for ``add_table_top``."""
    t = TRAINING
    base = np.array(t.table_palette[rng.integers(len(t.table_palette))]) * rng.uniform(*t.table_colour_factor, 3)
    base = np.clip(base, 0.05, 0.95)
    texture = table_texture(rng, base) if rng.random() < t.table_texture_probability else None
    return base, texture


def held_out_table_texture(rng: np.random.Generator, size: int = 256,
                           shift: TableShift = TableShift()) -> np.ndarray:
    """A table texture of a family training never draws (``TableShift.textures``), size x size x 3
    uint8 RGB: a checker of two held-out palette colours with 4-8 squares a side, or a woven
    cloth (a held-out colour, threads 3-6 px wide, warp and weft shaded apart)."""
    kind = shift.textures[int(rng.integers(len(shift.textures)))]
    first, second = rng.choice(len(shift.palette), 2, replace=False)
    base = np.array(shift.palette[first], np.float32)
    yy, xx = np.mgrid[0:size, 0:size]
    if kind == "checker":
        cell = size // int(rng.integers(4, 9))
        odd = ((yy // cell + xx // cell) % 2).astype(bool)
        img = np.where(odd[..., None], np.array(shift.palette[second], np.float32), base)
    else:  # cloth
        thread = int(rng.integers(3, 7))
        warp = ((yy // thread + xx // thread) % 2 == 0)
        ripple = 0.5 + 0.5 * np.cos(np.pi * ((np.where(warp, xx, yy) % thread) + 0.5) / thread)
        shade = np.where(warp, 1.0, 0.75) * (0.8 + 0.2 * ripple)
        img = base[None, None, :] * shade[..., None]
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


def add_table_top(plant, colour: np.ndarray, texture: np.ndarray | None, folder: pathlib.Path) -> None:
    """Registers the table top (the station's: x TABLE_X, y TABLE_Y, top at z = 0, 4 cm thick)
    as visual geometry of ``plant``'s world body: plain ``colour`` (RGB) for illustration, and
    for perception ``texture`` (HxWx3 uint8 RGB, written as ``folder``/table.png and used as its
    diffuse map) or, when None, ``colour``."""
    X_WT = RigidTransform([(TABLE_X[0] + TABLE_X[1]) / 2, (TABLE_Y[0] + TABLE_Y[1]) / 2, -0.02])
    shape = Box(TABLE_X[1] - TABLE_X[0], TABLE_Y[1] - TABLE_Y[0], 0.04)
    # One GeometryInstance with both roles: illustration (plain colour) and perception
    # (texture or colour); the plant labels it with the world body's index, which no object has.
    instance = GeometryInstance(X_WT, shape, "table_top")
    illustration = IllustrationProperties()
    illustration.AddProperty("phong", "diffuse", Rgba(*colour, 1.0))
    perception = PerceptionProperties()
    if texture is not None:
        path = folder / "table.png"
        cv2.imwrite(str(path), cv2.cvtColor(texture, cv2.COLOR_RGB2BGR))
        perception.AddProperty("phong", "diffuse", Rgba(1, 1, 1, 1))
        perception.AddProperty("phong", "diffuse_map", str(path))
    else:
        perception.AddProperty("phong", "diffuse", Rgba(*colour, 1.0))
    instance.set_illustration_properties(illustration)
    instance.set_perception_properties(perception)
    plant.RegisterVisualGeometry(plant.world_body(), instance)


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

        names = list(labels.CATEGORY_NAMES)
        names += list(rng.choice(labels.CATEGORY_NAMES, POOL_EXTRA, replace=False))
        self.pool = names  # category of each pool body
        self.scales = rng.uniform(*TRAINING.object_scale, len(names))
        if "scale" in shifted:
            self.scales = shifted["scale"].choice(held_out("scale").factors, len(names))

        builder = RobotDiagramBuilder(time_step=0.0)  # a plant and SceneGraph, no ports
        plant, scene_graph = builder.plant(), builder.scene_graph()
        scene_graph.AddRenderer(self._color_camera.core().renderer_name(),
                                MakeRenderEngineVtk(self._render_params(rng, camera, shifted.get("lighting"))))
        parser = Parser(plant)
        self._bodies = []
        for k, (name, s) in enumerate(zip(names, self.scales)):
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

    def radius(self, k: int) -> float:
        """Footprint radius (m) of pool object ``k`` at its batch's scale."""
        return labels.category(self.pool[k]).footprint_radius * float(self.scales[k])

    def arrange(self, rng: np.random.Generator, clutter: np.random.Generator | None = None) -> list[PlacedObject]:
        """A random arrangement of 3-10 pool objects (see the module docstring); ``clutter`` (the
        held-out stream) then adds pool objects, from its own draws, until 11-14 are placed."""
        low, high = TRAINING.objects_per_image
        n = int(rng.integers(low, high + 1))
        order = [int(k) for k in rng.permutation(len(self.pool))]
        placed: list[PlacedObject] = []
        table_footprints: list[tuple[float, float, float]] = []  # (x, y, r) standing on the table
        occupied: set[int] = set()  # instances that already carry something

        def free(x, y, r, skip=()):
            if not (REGION_X[0] + r <= x <= REGION_X[1] - r and REGION_Y[0] + r <= y <= REGION_Y[1] - r):
                return False
            return all(math.hypot(x - fx, y - fy) >= r + fr + GAP
                       for j, (fx, fy, fr) in enumerate(table_footprints) if j not in skip)

        def place(k: int, rng: np.random.Generator, touching_probability: float) -> None:
            cat = labels.category(self.pool[k])
            r, s = self.radius(k), float(self.scales[k])
            instance = len(placed) + 1
            pose = None
            if rng.random() < touching_probability:
                pose = self._touching(rng, k, cat, placed, occupied, free)
            if pose is None:
                for _ in range(50):
                    x, y = rng.uniform(*REGION_X), rng.uniform(*REGION_Y)
                    if free(x, y, r):
                        pose = (x, y, 0.0, rng.uniform(-math.pi, math.pi), 0)
                        break
            if pose is None:
                return
            x, y, z, yaw, on = pose
            if on:
                occupied.add(on)
            if on == 0:
                table_footprints.append((x, y, r))
            # (a block against a block keeps its footprint circle for the objects placed later)
            placed.append(PlacedObject(cat.name, instance, k, (x, y, z), yaw, s, on))

        for k in order[:n]:
            place(k, rng, TRAINING.touching_probability)
        if clutter is not None:
            shift: ClutterShift = held_out("clutter")
            target = int(clutter.integers(shift.objects[0], shift.objects[1] + 1))
            for k in order[n:]:
                if len(placed) >= target:
                    break
                place(k, clutter, shift.touching_probability)
        return placed

    def _touching(self, rng, k, cat, placed, occupied, free):
        """A pose (x, y, z, yaw, resting_on) touching an already placed object, or None."""
        r = self.radius(k)
        candidates = [p for p in placed if p.resting_on == 0 and p.instance not in occupied
                      and p.category != cat.name]
        rng.shuffle(candidates)
        for base in candidates:
            bcat = labels.category(base.category)
            br = self.radius(base.pool_index)
            bx, by, _ = base.xyz
            if cat.kind == "fruit" and bcat.kind == "plate":
                reach = max(0.0, br - r - 0.012 * base.scale)
                a, d = rng.uniform(-math.pi, math.pi), reach * math.sqrt(rng.random())
                return (bx + d * math.cos(a), by + d * math.sin(a), PLATE_BASE * base.scale,
                        rng.uniform(-math.pi, math.pi), base.instance)
            if cat.kind == "fruit" and bcat.kind == "cup":
                inner = br - (CUP_WALL + 0.001) * base.scale
                if r < inner - 0.002:
                    reach = inner - r - 0.001
                    a = rng.uniform(-math.pi, math.pi)
                    return (bx + reach * math.cos(a), by + reach * math.sin(a), CUP_FLOOR * base.scale,
                            rng.uniform(-math.pi, math.pi), base.instance)
            if cat.kind == "block" and bcat.kind == "block":
                side = bcat.height * base.scale  # block: height = side
                own = cat.height * self.scales[k]
                face = base.yaw + rng.integers(4) * math.pi / 2
                along = side / 2 + own / 2 + rng.uniform(0.0, 0.002)
                lateral = rng.uniform(-0.3, 0.3) * side
                x = bx + along * math.cos(face) - lateral * math.sin(face)
                y = by + along * math.sin(face) + lateral * math.cos(face)
                skip = {j for j, p in enumerate(p for p in placed if p.resting_on == 0) if p.instance == base.instance}
                if free(x, y, r, skip=skip):
                    return (x, y, 0.0, base.yaw + rng.uniform(-0.05, 0.05), 0)
        return None

    def render(self, rng: np.random.Generator,
               shifted: dict[str, np.random.Generator] | None = None) -> RenderedImage:
        """Arranges a random subset of the pool, jitters the camera and renders one image;
        ``shifted``: shift name -> its image stream for the image's held-out shifts
        (``camera``, ``clutter``, ``noise``)."""
        shifted = shifted or {}
        objects = self.arrange(rng, shifted.get("clutter"))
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


def sensor_rgb(rgb: np.ndarray, rng: np.random.Generator, noise: np.ndarray,
               held_out: np.random.Generator | None = None) -> np.ndarray:
    """Mild colour-camera effects on an HxWx3 uint8 render: brightness/white-balance gain of
    +-8% per channel and Gaussian pixel noise of sigma 1-4 grey levels (``TRAINING``'s; with
    ``held_out``, the noise shift's stream, a held-out sigma). ``noise`` is a standard normal
    field of the image's shape (drawn once per batch), rolled by a random offset per image
    (drawing fresh normals per image costs more than the render)."""
    gain = rng.uniform(1 - TRAINING.rgb_gain, 1 + TRAINING.rgb_gain, 3).astype(np.float32)
    shift = (int(rng.integers(rgb.shape[0])), int(rng.integers(rgb.shape[1])))
    sigma = np.float32(rng.uniform(*TRAINING.rgb_noise_sigma))
    if held_out is not None:
        sigma = np.float32(held_out.uniform(*NoiseShift().rgb_noise_sigma))
    out = rgb.astype(np.float32) * gain + sigma * np.roll(noise, shift, axis=(0, 1))
    return np.clip(out, 0, 255).astype(np.uint8)


def kinect_depth(depth: np.ndarray, rng: np.random.Generator,
                 held_out: np.random.Generator | None = None) -> np.ndarray:
    """Kinect-like depth (HxW float32 metres, 0 = hole) from an exact depth render (out-of-range
    pixels inf or 0): axial Gaussian noise sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 m, rounding to
    1 mm, dropout of half the pixels in a 1-3 px band around depth discontinuities over 1 cm, and
    0-5 random elliptical holes 3-15 px across (``TRAINING``'s). With ``held_out`` (the noise
    shift's stream): ``NoiseShift``'s sigma factor and band dropout, and its extra holes."""
    t, noise = TRAINING, NoiseShift()
    z = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    valid = z > 0
    sigma = (t.depth_sigma_m[0] + t.depth_sigma_m[1] * (z - 0.4) ** 2) * (
        noise.depth_sigma_factor if held_out is not None else 1.0)
    z = np.where(valid, z + rng.normal(0.0, 1.0, z.shape).astype(np.float32) * sigma, 0.0)
    z = np.round(z * 1000.0) / 1000.0
    kernel = np.ones((3, 3), np.uint8)
    jump = (cv2.dilate(z, kernel) - cv2.erode(z, kernel)) > 0.01
    width = int(rng.integers(1, 4))
    band = cv2.dilate(jump.astype(np.uint8), np.ones((width, width), np.uint8)) > 0
    dropout = noise.band_dropout if held_out is not None else t.depth_band_dropout
    holes = band & (rng.random(z.shape) < dropout)
    blobs = np.zeros(z.shape, np.uint8)
    H, W = z.shape

    def add_holes(rng: np.random.Generator, count: int) -> None:
        for _ in range(count):
            centre = (int(rng.integers(W)), int(rng.integers(H)))
            axes = (int(rng.integers(2, 8)), int(rng.integers(2, 8)))
            cv2.ellipse(blobs, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)

    add_holes(rng, int(rng.integers(t.depth_holes[0], t.depth_holes[1] + 1)))
    if held_out is not None:
        add_holes(held_out, int(held_out.integers(noise.extra_holes[0], noise.extra_holes[1] + 1)))
    z[holes | (blobs > 0) | ~valid] = 0.0
    return z.astype(np.float32)


BATCH_SIZE = 50  # images per SceneBatch (one plant + renderer)


# zlib level 1 with run-length matching and every row filtered by its difference to the row
# above: the four files of an image take 9.6 ms to encode and 331 KB (on 20 of the set's images),
# against 16.9 ms and 320 KB when libpng tries every filter on every row, its default
PNG_OPTIONS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE,
               cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP]


def _write_png(path: pathlib.Path, image: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), image, PNG_OPTIONS):
            raise OSError(f"could not write {path}")


def write_example(root: pathlib.Path, index: int, seed: int, image, shifts: tuple[str, ...] = ()) -> None:
    """Writes one ``RenderedImage`` as image ``index`` (the format of ``data.gnet_dataset``),
    rendered with the held-out ``shifts`` (``v2c_drake.shifts``; recorded when not empty)."""
    s = stem(root, index)
    _write_png(s.with_name(s.name + "_rgb.png"), cv2.cvtColor(image.rgb, cv2.COLOR_RGB2BGR))
    depth_mm = np.clip(np.round(image.depth * 1000.0), 0, 65535).astype(np.uint16)
    _write_png(s.with_name(s.name + "_depth.png"), depth_mm)
    _write_png(s.with_name(s.name + "_class.png"), image.classes.astype(np.uint8))
    _write_png(s.with_name(s.name + "_instance.png"), image.instances.astype(np.uint16))
    counts = np.bincount(image.instances.ravel(), minlength=len(image.objects) + 1)
    objects = []
    for p in image.objects:
        pixels = int(counts[p.instance])
        grasp = image.grasps.get(p.instance)
        objects.append({
            "category": p.category, "class_index": labels.category(p.category).class_index,
            "instance": p.instance, "xyz": [float(v) for v in p.xyz], "yaw": float(p.yaw),
            "scale": float(p.scale), "resting_on": p.resting_on, "pixels": pixels,
            "box": list(mask_box(image.instances == p.instance)) if pixels else None,
            "grasp": grasp.to_dict() if grasp is not None else None,
        })
    intr = image.intrinsics
    record = {
        "index": index, "seed": seed, "split": image_split(seed, index),
        "width": intr["width"], "height": intr["height"],
        "camera": {"X_WC": image.X_WC.GetAsMatrix4().tolist(),
                   **{k: float(intr[k]) for k in ("fx", "fy", "cx", "cy")}},
        "objects": objects,
    }
    if shifts:
        record["shifts"] = list(shifts)
    write_text_atomic(s.with_suffix(".json"), json.dumps(record, indent=1) + "\n")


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
