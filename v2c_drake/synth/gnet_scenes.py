"""Synthetic RGBD table scenes for GNet, as the robot camera sees them, rendered fast.

What is drawn, and the files (``write_example``); ``apps.gnet_data`` renders it. Speed comes
from building one MultibodyPlant + SceneGraph per *batch* of images rather than a diagram per
image. A batch (``apps.gnet_data.SceneBatch``) holds:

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

For each image (``ObjectPool.arrange``, then ``SceneBatch.render``) a subset of 3-10 pool objects
(about 7) is posed kinematically with ``SetFreeBodyPose`` on the plant's context (no simulation) at
random non-overlapping poses in the table region the camera sees (``REGION_X``, ``REGION_Y`` bound
each footprint), including touching neighbours: fruit resting on a plate (on its base, z =
``PLATE_BASE``) or in a cup (on its floor, z = ``CUP_FLOOR``), and a block flush against a block of
another category. The others are parked far outside the view. The camera (the scenario's
``robot_camera``: 480x360, fov_y 45 deg, at (0.52, 0, 0.85) looking down) is jittered by up to 3 cm
and 3 degrees per image, and colour, depth and label images are rendered directly with
``QueryObject.RenderColorImage`` / ``RenderDepthImage`` / ``RenderLabelImage``.

The depth image then gets Kinect-like noise (Gaussian, sigma(z) = 1.2 mm + 1.9 mm/m^2 (z -
0.4 m)^2 with z in metres, Nguyen et al. 2012; quantised to 1 mm) and holes (0): dropout in a band
at depth discontinuities, plus a few random elliptical blobs. The colour image gets mild sensor
noise. Labels are exact (from the label render, before any noise).

All randomness flows from numpy Generators: ``batch_rng(seed, b)`` for batch b and
``image_rng(seed, i)`` for image i, so any image can be re-rendered alone (shards are identical
to a single run). The ranges are ``shifts.TRAINING``'s.

Held-out shifts (``shifts.SHIFTS``; ``apps.gnet_data.generate_dataset(shifts=...)``) draw from
their own streams (``shifts.shift_rng(seed, name, 0, b)`` per batch, ``(..., 1, i)`` per image)
after every nominal draw is made, and replace only what they name: ``camera`` the camera pose
(instead of the jitter), ``lighting`` the lights, ``table`` the table top (a held-out texture
family and colour), ``scale`` the pool's size factors (the arrangement then follows the sizes),
``clutter`` adds objects to the nominal arrangement up to 11-14, ``noise`` the depth and colour
noise.
"""

from __future__ import annotations

import json
import math
import pathlib
from dataclasses import dataclass

import cv2
import numpy as np
from pydrake.geometry import Box, GeometryInstance, IllustrationProperties, PerceptionProperties, Rgba
from pydrake.math import RigidTransform
from pydrake.systems.sensors import CameraConfig

from v2c_drake import labels
from v2c_drake.data.gnet_dataset import image_split, stem
from v2c_drake.gnet.colour_mask import mask_box
from v2c_drake.gnet.grasp import Grasp
from v2c_drake.io import atomic_path, write_text_atomic
from v2c_drake.paths import DEFAULT_SCENARIO
from v2c_drake.scenario import TABLE_X, TABLE_Y, load_scenario
from v2c_drake.shifts import TRAINING, ClutterShift, NoiseShift, TableShift, held_out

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


class ObjectPool:
    """A batch's objects (the module docstring): ``categories``, every category once and
    ``POOL_EXTRA`` of them twice, and each one's size factor ``scales``, drawn from the batch's
    stream ``rng`` (``batch_rng``); ``shifted``: shift name -> its batch stream for the batch's
    held-out ``scale`` shift. ``arrange`` draws an image's arrangement of them."""

    def __init__(self, rng: np.random.Generator, shifted: dict[str, np.random.Generator] | None = None):
        shifted = shifted or {}
        names = list(labels.CATEGORY_NAMES)
        names += list(rng.choice(labels.CATEGORY_NAMES, POOL_EXTRA, replace=False))
        self.categories = names  # category of each pool object
        self.scales = rng.uniform(*TRAINING.object_scale, len(names))
        if "scale" in shifted:
            self.scales = shifted["scale"].choice(held_out("scale").factors, len(names))

    def radius(self, k: int) -> float:
        """Footprint radius (m) of pool object ``k`` at its batch's scale."""
        return labels.category(self.categories[k]).footprint_radius * float(self.scales[k])

    def arrange(self, rng: np.random.Generator, clutter: np.random.Generator | None = None) -> list[PlacedObject]:
        """A random arrangement of 3-10 pool objects (see the module docstring); ``clutter`` (the
        held-out stream) then adds pool objects, from its own draws, until 11-14 are placed."""
        low, high = TRAINING.objects_per_image
        n = int(rng.integers(low, high + 1))
        order = [int(k) for k in rng.permutation(len(self.categories))]
        placed: list[PlacedObject] = []
        table_footprints: list[tuple[float, float, float]] = []  # (x, y, r) standing on the table
        occupied: set[int] = set()  # instances that already carry something

        def free(x, y, r, skip=()):
            if not (REGION_X[0] + r <= x <= REGION_X[1] - r and REGION_Y[0] + r <= y <= REGION_Y[1] - r):
                return False
            return all(math.hypot(x - fx, y - fy) >= r + fr + GAP
                       for j, (fx, fy, fr) in enumerate(table_footprints) if j not in skip)

        def place(k: int, rng: np.random.Generator, touching_probability: float) -> None:
            cat = labels.category(self.categories[k])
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
