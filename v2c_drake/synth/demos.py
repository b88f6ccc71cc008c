"""Synthetic human demonstration clips for CNet: a hand moves one object onto/into another.

Each clip is one seeded draw (``sample_demo(seed, index)``): 3-8 objects of the 17 categories
(repeats allowed, so look-alikes abound) placed on the table by ``scenario.resolve_placements``,
a command of the grammar, a skin tone, the demo camera's pose jittered by a few cm/deg, random
directional lights, and, where the ranges give them a probability (the station's are 0), a
glove, one of GNet's training table tops, a slight motion blur: a ``DemoSpec``, which
``apps.demo_data.render_demo`` renders from the scenario's ``demo_camera`` at 15 fps.

The demonstration: the hand enters, reaches the object, closes its fingers, carries it on an arc
to the target (on top of a block, on a plate, inside a cup), opens, and withdraws. About 5% of
clips are ``wait``: the hand comes in, hovers and leaves; nothing moves. The first and last
frames never show the hand.

Which side a hand comes from, in image terms: the demo camera looks straight down with image
right = world -y and image down = world -x. The ``righthand`` enters from the image's RIGHT
edge (world -y), the ``lefthand`` from its LEFT edge (world +y); its forearm stays on that side.

Object and target of one clip never share a colour (e.g. no apple on red_plate): the paper's
VDM differences colour masks, and an object on a same-coloured target leaves no trace there.

On disk (``write_demo``, ``apps.demo_data.generate_demos``), per clip ``clips/<clip_id>.mp4``
(OpenCV, mp4v), ``.json`` (the command, objects, moved object and target, per-frame hand
visibility; written last, so its presence marks the clip done) and ``_first.png`` / ``_last.png``:
instance images of the first and last frame (uint8; 0 = table, background or hand, i + 1 = the
json's object i). Then ``train.txt`` / ``val.txt`` / ``test.txt`` in the IIT-V2C format, a 60/10/30
split decided per clip from the seed and its index (``data.splits``).

The ranges are ``shifts.DEMO_RANGES[ranges]``'s (their demo_*, table_*, glove_* and skin_* fields):
"station" (``shifts.TRAINING``, the default; every evaluation set) or "wide"
(``shifts.WIDE_DEMOS``, the caption networks' second training set), recorded in each clip's json
when not the station's. Held-out shifts (``shifts.SHIFTS`` that reach "caption";
``apps.demo_data.generate_demos(shifts=...)``, recorded in each clip's json) draw from their own
streams (``shifts.shift_rng(seed, name, 2, index)`` for the clip's draws, ``(..., 3, index)`` for
the renderer's) after every nominal draw, and replace only what they name: ``demo_camera`` the
camera pose (instead of the jitter), ``lighting`` the lights, ``speed`` the duration (so the frame
count), ``hand`` the skin colour (a glove), ``table`` the table top (a held-out texture), ``noise``
blurs every frame along one direction (instead of the clip's training blur).
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.sensors import CameraConfig

from v2c_drake import labels
from v2c_drake.commands import HANDS, Command
from v2c_drake.data.iit_v2c import Clip, write_annotations
from v2c_drake.data.splits import DEMOS_STREAM, SPLIT_NAMES, split_of
from v2c_drake.errors import InputError
from v2c_drake.io import write_png, write_text_atomic
from v2c_drake.paths import DEFAULT_SCENARIO
from v2c_drake.scenario import (ObjectConfig, ObjectPlacement, PlacementRegion, Scenario,
                                load_scenario, resolve_placements)
from v2c_drake.shifts import (DEMO_RANGES, TRAINING, DemoCameraShift, first_record, glove_colour, held_out,
                              intensity_factor, moved_camera, shift_streams, side_light)
from v2c_drake.synth.hand import Hand, skin_tone, training_glove
from v2c_drake.video import write_video

FPS = 15
WAIT_FRACTION = 0.05
NUM_OBJECTS = (3, 8)
REGION = PlacementRegion(x=[0.30, 0.75], y=[-0.35, 0.35], yaw_deg=[-180.0, 180.0])
ENTRY_Y = 0.80  # |world y| (m) of the palm where the hand enters and leaves, out of view


@dataclasses.dataclass(frozen=True)
class DemoSpec:
    """Everything random about one clip; ``apps.demo_data.render_demo`` turns it into frames."""

    clip_id: str
    seed: int
    index: int
    command: str
    placements: tuple[ObjectPlacement, ...]
    moved: str | None  # instance name of the moved object (None for wait)
    target: str | None  # instance name of the target
    num_frames: int
    skin_rgba: tuple[float, ...]  # the hand's colour: a skin tone or a glove
    X_WC: RigidTransform  # the jittered demo camera pose
    lights: tuple[tuple[tuple[float, ...], float, tuple[float, ...]], ...]  # (direction, intensity, rgb)
    place_offset: tuple[float, float]  # object's xy on the target, relative to its centre (m)
    place_yaw: float  # rotation of the object about z during the carry (rad)
    hover: tuple[float, float]  # a wait clip's hover point (m, world xy)
    # GNet's training table top drawn from default_rng(table_seed) (gnet_scenes.training_table_top);
    # None: the station's plain table
    table_seed: int | None = None
    blur: tuple[int, float] | None = None  # (length px, angle deg) of the clip's line_blur; None: sharp
    shifts: tuple[str, ...] = ()  # held-out shifts (v2c_drake.shifts); the renderer applies table, noise
    ranges: str = "station"  # the training ranges it was drawn from (shifts.DEMO_RANGES)

    @property
    def hand(self) -> str:
        return self.command.split()[0]


def clip_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of clip ``index`` of a data set seeded ``seed`` (shards draw the same)."""
    return np.random.default_rng([seed, index])


def _pairs(placements) -> list[tuple[ObjectPlacement, ObjectPlacement]]:
    """(object, target) instance pairs that make a valid command with distinct colours."""
    out = []
    for t in placements:
        if labels.category(t.category).relation is None:
            continue
        for o in placements:
            if o is t or not labels.category(o.category).graspable:
                continue
            try:
                Command.move(o.category, t.category)
            except InputError:
                continue  # e.g. a fruit stacked on a block, or a block on one of its kind
            if labels.colours_distinct(o.category, t.category):
                out.append((o, t))
    return out


def sample_demo(seed: int, index: int, camera: CameraConfig, shifts: tuple[str, ...] = (),
                ranges: str = "station") -> DemoSpec:
    """The clip ``index`` of a data set seeded ``seed``: scene, command, camera, light, hand,
    drawn from ``shifts.DEMO_RANGES[ranges]``; ``shifts`` (checked names) replace their part by
    held-out values (the module docstring). Every range draws the same numbers of the clip's
    stream, so one seed gives the same objects and command under every ``ranges``."""
    rng = clip_rng(seed, index)
    wait = rng.uniform() < WAIT_FRACTION
    hand = HANDS[int(rng.integers(2))]
    while True:
        n = int(rng.integers(NUM_OBJECTS[0], NUM_OBJECTS[1] + 1))
        cats = [labels.CATEGORY_NAMES[int(k)] for k in rng.integers(0, labels.NUM_CLASSES, n)]
        placements = None
        while cats:
            scenario = Scenario(random_seed=int(rng.integers(2**31)),
                                objects=[ObjectConfig(category=c, region=REGION) for c in cats])
            try:
                placements = resolve_placements(scenario, source=f"clip {index}")
                break
            except InputError:
                cats = cats[:-1]  # too crowded: drop one object
        if placements is None or len(placements) < NUM_OBJECTS[0]:
            continue
        pairs = _pairs(placements)
        if wait or pairs:
            break
    if wait:
        command, moved, target = str(Command.wait(hand)), None, None
    else:
        o, t = pairs[int(rng.integers(len(pairs)))]
        command, moved, target = str(Command.move(o.category, t.category, hand)), o.name, t.name
    t = DEMO_RANGES[ranges]
    duration = rng.uniform(*t.demo_duration_s)
    X_WB = camera.X_PB.GetDeterministicValue()
    jitter = RigidTransform(RollPitchYaw(*np.radians(rng.uniform(-t.demo_camera_jitter_deg, t.demo_camera_jitter_deg, 3))),
                            rng.uniform(-t.demo_camera_jitter_m, t.demo_camera_jitter_m, 3))
    lights = []
    for _ in range(int(rng.integers(t.demo_lights[0], t.demo_lights[1] + 1))):
        d = np.array([rng.uniform(-t.demo_light_slope, t.demo_light_slope),
                      rng.uniform(-t.demo_light_slope, t.demo_light_slope), -1.0])
        lights.append((tuple(d / np.linalg.norm(d)), float(rng.uniform(*t.demo_light_intensity)),
                       tuple(np.clip(1.0 - rng.uniform(0, t.demo_light_tint, 3), 0, 1))))
    target_kind = labels.category(next(p for p in placements if p.name == target).category).kind \
        if target else None
    reach = {"block": 0.006, "plate": 0.035, "cup": 0.002}.get(target_kind, 0.0)
    spec = DemoSpec(
        clip_id=f"demo_{index:05d}", seed=seed, index=index, command=command,
        placements=tuple(placements), moved=moved, target=target,
        num_frames=int(round(duration * FPS)) + 1,
        skin_rgba=tuple(skin_tone(rng)), X_WC=X_WB @ jitter, lights=tuple(lights),
        place_offset=tuple(rng.uniform(-reach, reach, 2)), place_yaw=float(rng.uniform(-0.6, 0.6)),
        hover=(float(rng.uniform(*REGION.x)), float(rng.uniform(*REGION.y))), ranges=ranges)
    if rng.random() < t.glove_probability:
        spec = dataclasses.replace(spec, skin_rgba=tuple(training_glove(rng)))
    if rng.random() < t.demo_training_table_probability:
        spec = dataclasses.replace(spec, table_seed=int(rng.integers(2**31)))
    if rng.random() < t.demo_blur_probability:
        low, high = t.demo_motion_blur_px
        spec = dataclasses.replace(spec, blur=(int(rng.integers(low, high + 1)), float(rng.uniform(0.0, 180.0))))
    return shifted_spec(spec, shifts, duration, X_WB)


def filmed_from(record: dict, camera: CameraConfig) -> RigidTransform:
    """X_WC, the demo camera's optical frame, that a written clip (its json ``record``) was
    rendered from: the clip's draw (seed, index, shifts, ranges) made again by ``sample_demo``,
    as a calibration measured when the clip was filmed would give it."""
    return sample_demo(record["seed"], record["index"], camera, tuple(record.get("shifts", ())),
                       record.get("ranges", "station")).X_WC


def shifted_spec(spec: DemoSpec, shifts: tuple[str, ...], duration: float, X_WB: RigidTransform) -> DemoSpec:
    """``spec`` with the held-out ``shifts`` drawn (``shift_rng(spec.seed, name, 2,
    spec.index)``): ``duration`` (s) is the nominal one, ``X_WB`` the camera's unjittered pose."""
    if not shifts:
        return spec
    streams = shift_streams(spec.seed, shifts, 2, spec.index)
    changes: dict = {"shifts": tuple(shifts)}
    if "speed" in streams:
        factors = held_out("speed").factors
        changes["num_frames"] = int(round(duration * factors[int(streams["speed"].integers(len(factors)))] * FPS)) + 1
    if "demo_camera" in streams:
        changes["X_WC"] = moved_camera(streams["demo_camera"], X_WB, DemoCameraShift())
    if "lighting" in streams:
        rng = streams["lighting"]
        middle = sum(TRAINING.demo_light_intensity) / 2
        factor = intensity_factor(rng)
        side = side_light(rng)
        changes["lights"] = tuple((d, factor * middle, rgb) for d, _, rgb in spec.lights) + (
            (tuple(side.direction), side.intensity, tuple(side.color.rgba[:3])),)
    if "hand" in streams:
        changes["skin_rgba"] = tuple(glove_colour(streams["hand"]))
    return dataclasses.replace(spec, **changes)


# ---------------------------------------------------------------------------------------------
# The hand's motion


def _smooth(s: float) -> float:
    """Minimum-jerk time scaling of s in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


@dataclasses.dataclass(frozen=True)
class _Key:
    t: float  # fraction of the clip's duration
    p: np.ndarray  # palm position in W (m)
    yaw: float  # palm heading about world z (rad)
    closure: float  # finger closure in [0, 1]
    holding: bool  # the object moves with the palm from this key to the next


def _palm_pose(p: np.ndarray, yaw: float) -> RigidTransform:
    """Palm down, fingers along heading ``yaw``, pitched slightly towards the fingertips."""
    return RigidTransform(RotationMatrix.MakeZRotation(yaw) @ RotationMatrix.MakeYRotation(0.15), p)


def demo_keyframes(spec: DemoSpec, hand: Hand) -> tuple[list[_Key], RigidTransform | None,
                                                        RigidTransform | None]:
    """The palm's keyframes, and the moved object's pose in the palm frame (X_PO) while held and
    its final world pose (X_WO1); both None for a wait clip."""
    side = -1.0 if spec.hand == "righthand" else 1.0  # world y of the entry edge
    by_name = {p.name: p for p in spec.placements}
    L, _, T = hand.shape.palm
    if spec.moved is None:
        goal = np.array([*spec.hover, 0.14])
        start = np.array([goal[0], side * ENTRY_Y, 0.30])
        yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
        keys = [_Key(0.0, start, yaw, 0.0, False), _Key(0.45, goal, yaw, 0.0, False),
                _Key(0.6, goal + [0, 0, 0.02], yaw, 0.2, False), _Key(1.0, start, yaw, 0.0, False)]
        return keys, None, None
    obj, target = by_name[spec.moved], by_name[spec.target]
    h_obj = labels.category(obj.category).height
    p_obj = np.array([obj.x, obj.y, 0.0])
    start = np.array([obj.x + 0.05, side * ENTRY_Y, 0.30])
    yaw = math.atan2(p_obj[1] - start[1], p_obj[0] - start[0])
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    p_grasp = p_obj - fwd * (L / 2 + 0.012) + [0, 0, h_obj + T / 2 + 0.004]
    X_WP_grasp = _palm_pose(p_grasp, yaw)
    X_WO0 = RigidTransform(RotationMatrix.MakeZRotation(obj.yaw), p_obj)
    X_PO = X_WP_grasp.inverse() @ X_WO0
    rest = labels.category(target.category).support_height
    p_obj1 = np.array([target.x + spec.place_offset[0], target.y + spec.place_offset[1], rest])
    X_WO1 = RigidTransform(RotationMatrix.MakeZRotation(obj.yaw + spec.place_yaw), p_obj1)
    X_WP_place = X_WO1 @ X_PO.inverse()
    p_place = X_WP_place.translation()
    yaw_place = yaw + spec.place_yaw
    mid = (p_grasp + p_place) / 2 + [0, 0, 0.16]
    up = np.array([0, 0, 0.06])
    end = np.array([p_place[0] + 0.05, side * ENTRY_Y, 0.32])
    keys = [
        _Key(0.00, start, yaw, 0.0, False),
        _Key(0.22, p_grasp + [0, 0, 0.07], yaw, 0.0, False),
        _Key(0.30, p_grasp, yaw, 0.0, False),
        _Key(0.38, p_grasp, yaw, 1.0, True),
        _Key(0.43, p_grasp + up, yaw, 1.0, True),
        _Key(0.53, mid, (yaw + yaw_place) / 2, 1.0, True),
        _Key(0.64, p_place + up, yaw_place, 1.0, True),
        _Key(0.70, p_place, yaw_place, 1.0, False),
        _Key(0.77, p_place, yaw_place, 0.0, False),
        _Key(0.83, p_place + [0, 0, 0.07], yaw_place, 0.0, False),
        _Key(1.00, end, yaw_place, 0.0, False),
    ]
    return keys, X_PO, X_WO1


def interpolate_keys(keys: list[_Key], s: float) -> tuple[RigidTransform, float, bool, bool]:
    """Palm pose, closure, whether the object is held now, and whether it has been released."""
    for i, (k0, k1) in enumerate(zip(keys, keys[1:])):
        if s <= k1.t:
            a = _smooth((s - k0.t) / (k1.t - k0.t))
            p = (1 - a) * k0.p + a * k1.p
            yaw = (1 - a) * k0.yaw + a * k1.yaw
            closure = (1 - a) * k0.closure + a * k1.closure
            released = not k0.holding and any(k.holding for k in keys[:i])
            return _palm_pose(p, yaw), closure, k0.holding, released
    last = keys[-1]
    return _palm_pose(last.p, last.yaw), last.closure, False, True


# ---------------------------------------------------------------------------------------------
# Rendering


@dataclasses.dataclass
class DemoClip:
    """A rendered clip: ``frames`` uint8 (T, S, S, 3) RGB; instance images of the first and last
    frame, uint8 (S, S), 0 = none, i + 1 = ``spec.placements[i]``; ``hand_visible`` per frame."""

    spec: DemoSpec
    frames: np.ndarray
    first_instances: np.ndarray
    last_instances: np.ndarray
    hand_visible: list[bool]


def demo_camera() -> CameraConfig:
    """The demo camera of the default scenario (scenarios/stack_blocks.yaml)."""
    return load_scenario(DEFAULT_SCENARIO).demo_camera


def hand_in_view(poses: dict[str, RigidTransform], X_CW: RigidTransform, intr) -> bool:
    """Whether the palm or a fingertip projects inside the camera image."""
    for name in ("palm", "middle_2", "thumb_2"):
        p_C = X_CW @ poses[name].translation()
        if p_C[2] <= 0:
            continue
        u = intr.focal_x() * p_C[0] / p_C[2] + intr.center_x()
        v = intr.focal_y() * p_C[1] / p_C[2] + intr.center_y()
        if 0 <= u < intr.width() and 0 <= v < intr.height():
            return True
    return False


# ---------------------------------------------------------------------------------------------
# Files


def write_demo(out: pathlib.Path, clip: DemoClip) -> None:
    """The clip's files under ``out/clips``; its json last (it marks the clip finished)."""
    spec = clip.spec
    clips = out / "clips"
    write_video(clips / f"{spec.clip_id}.mp4", clip.frames)
    write_png(clips / f"{spec.clip_id}_first.png", clip.first_instances)
    write_png(clips / f"{spec.clip_id}_last.png", clip.last_instances)
    record = {
        "clip_id": spec.clip_id, "seed": spec.seed, "index": spec.index,
        "command": spec.command, "hand": spec.hand, "fps": FPS,
        "num_frames": int(len(clip.frames)),
        "objects": [dataclasses.asdict(p) for p in spec.placements],
        "moved": spec.moved, "target": spec.target,
        "hand_visible": clip.hand_visible,
    }
    if spec.shifts:
        record["shifts"] = list(spec.shifts)
    if spec.ranges != "station":
        record["ranges"] = spec.ranges
    write_text_atomic(clips / f"{spec.clip_id}.json", json.dumps(record) + "\n")


def data_set_ranges(folder: str | pathlib.Path) -> str | None:
    """The training ranges (``shifts.DEMO_RANGES``) a `v2c data demos` set was drawn from, read
    from its first clip's json; None when it holds no readable clip."""
    record = first_record(folder, ("clips/demo_*.json",))
    return None if record is None else record.get("ranges", "station")


def check_same_ranges(folder: pathlib.Path, ranges: str) -> None:
    """InputError when ``folder`` already holds clips of other training ranges (resuming into it
    would mix two distributions)."""
    existing = data_set_ranges(folder)
    if existing is not None and existing != ranges:
        raise InputError(f"--out {folder}: holds clips of the {existing!r} ranges; this run asks for "
                         f"{ranges!r}: use another folder")


def write_split_annotations(out: pathlib.Path, num_clips: int, seed: int) -> dict[str, int]:
    """``train.txt``, ``val.txt`` and ``test.txt`` (each clip's split: ``data.splits``) from the
    per-clip json files present; returns the clip count of each."""
    splits: dict[str, list[Clip]] = {name: [] for name in SPLIT_NAMES}
    for index in range(num_clips):
        path = out / "clips" / f"demo_{index:05d}.json"
        if not path.is_file():
            continue
        record = json.loads(path.read_text())
        splits[split_of(seed, index, DEMOS_STREAM)].append(
            Clip(record["clip_id"], 0, record["num_frames"] - 1, record["command"]))
    for name, clips in splits.items():
        write_annotations(out / f"{name}.txt", clips)
    return {name: len(clips) for name, clips in splits.items()}
