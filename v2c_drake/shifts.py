"""Distribution shifts: the world moved outside the ranges the networks were trained on.

Two things live here, as data, side by side:

- ``TRAINING`` (``TrainingRanges``): every range the data generators (``synth.gnet_scenes``,
  ``synth.demos``, ``synth.hand``) and GNet's training augmentation (``gnet.augment``) draw their
  randomisation from. They read these numbers, and nothing else, so the training distribution
  is written in this one place.
- ``SHIFTS``: the named held-out shifts (``camera``, ``demo_camera``, ``lighting``, ``table``,
  ``scale``, ``clutter``, ``noise``, ``speed``, ``hand``), each with its held-out values, the
  training range it lies strictly outside of, and the figures it applies to (``FIGURES``).

A shift changes only what it names: its randomness is drawn from its own stream
(``shift_rng``), and every nominal draw is still made, so the same seed with and without a
shift gives the same objects, poses and other draws; with no shift nothing is drawn from a
shift stream.

Units: metres, degrees (as named), light intensities as RenderEngineVtk's ``LightParameter``
(1 = the default headlight), colours linear RGB in [0, 1]. Frames: world W (origin on the table
top at the robot's base, +z up); camera C (+z forward, +x right, +y down).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import pathlib

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.schema import Transform
from pydrake.geometry import LightParameter, RenderEngineVtkParams, Rgba
from pydrake.math import RigidTransform, RotationMatrix

from v2c_drake import labels
from v2c_drake.errors import InputError
from v2c_drake.scenario import ROBOT_CAMERA, ObjectConfig, PlacementRegion, Scenario

SHIFT_STREAM = 7919  # the seed component that separates shift streams from the nominal ones


@dataclasses.dataclass(frozen=True)
class TrainingRanges:
    """The training data's randomisation. Pairs are closed ranges (low, high) of a uniform draw
    unless said otherwise; counts are inclusive."""

    # GNet's robot camera: per-image jitter of each translation axis (m) and each RPY angle (deg)
    robot_camera_jitter_m: float = 0.03
    robot_camera_jitter_deg: float = 3.0
    # the demonstration camera: per-clip jitter, each axis (m) and each RPY angle (deg)
    demo_camera_jitter_m: float = 0.03
    demo_camera_jitter_deg: float = 2.0
    # GNet's objects: uniform size factor per object and batch; objects per image
    object_scale: tuple[float, float] = (0.9, 1.1)
    objects_per_image: tuple[int, int] = (3, 10)
    touching_probability: float = 0.5  # a placed object is first tried against a neighbour
    # GNet's lights: a headlight in the camera frame, 0-2 directional world lights of direction
    # (n1, n2, -1) normalised, n ~ N(0, world_light_slope_sigma); colours with every channel
    # drawn N(1, 0.06) clipped to [light_colour_min, 1]
    gnet_headlight_intensity: tuple[float, float] = (0.8, 1.2)
    gnet_world_light_intensity: tuple[float, float] = (0.2, 0.7)
    gnet_world_lights: tuple[int, int] = (0, 2)
    gnet_world_light_slope_sigma: float = 0.5
    gnet_light_colour_min: float = 0.8
    gnet_shadow_probability: float = 0.3
    # GNet's training relights each image (``GNetTrainConfig.colour_augment``): its colour
    # channels times a brightness b ~ U(gnet_brightness) and each channel also times
    # 1 + U(-gnet_colour_balance, gnet_colour_balance); with the headlight's range, b spans
    # headlight intensities 0.62-1.48, still inside the held-out lighting's gap (0.6, 1.5)
    gnet_brightness: tuple[float, float] = (0.77, 1.23)
    gnet_colour_balance: float = 0.1
    # ... and may repaint an image's background (``GNetTrainConfig.table_augment``,
    # gnet.augment.repaint) with probability gnet_repaint_probability: stripes (period in
    # pixels at the network's resolution) or two-colour blotches, families neither the generator
    # nor the held-out table shift draws, in colours at least gnet_repaint_colour_margin
    # (max-channel) from every held-out table colour
    gnet_repaint_probability: float = 0.5
    gnet_repaint_stripe_period: tuple[float, float] = (6.0, 40.0)
    gnet_repaint_colour_margin: float = 0.15
    # ... and may smear an image (``GNetTrainConfig.blur_augment``, gnet.augment.blur) with
    # probability gnet_blur_probability along a uniform direction over U(gnet_motion_blur_px)
    # pixels at the network's resolution (half the camera's): at most 8 camera pixels, which on
    # a demonstration frame GNet-RGB masks (1.89 camera pixels per frame pixel,
    # ``cnet.maskers.dataset_scale``) is 4.2 frame pixels, short of the noise shift's 5-9
    gnet_blur_probability: float = 0.5
    gnet_motion_blur_px: tuple[float, float] = (0.5, 4.0)
    # demonstration lights: 1-2 directional world lights of direction (u, v, -1) normalised with
    # |u|, |v| <= demo_light_slope (so within 40 deg of vertical), each channel of the colour
    # 1 - U(0, demo_light_tint)
    demo_light_intensity: tuple[float, float] = (0.8, 1.3)
    demo_lights: tuple[int, int] = (1, 2)
    demo_light_slope: float = 0.6
    demo_light_tint: float = 0.15
    # GNet's table top (synth.gnet_scenes.training_table_top): a palette colour times
    # U(table_colour_factor) per channel; textured with this probability by one of
    # ``table_textures`` (synth.gnet_scenes.table_texture). A demonstration is filmed on such a
    # table top with probability demo_training_table_probability, else on the station's plain
    # table (models/table/table.sdf); the shipped demonstration set draws only the station's
    table_palette: tuple[tuple[float, float, float], ...] = (
        (0.62, 0.45, 0.28), (0.75, 0.60, 0.42), (0.45, 0.30, 0.18), (0.85, 0.85, 0.82),
        (0.55, 0.55, 0.55), (0.30, 0.30, 0.32), (0.70, 0.68, 0.60), (0.25, 0.35, 0.45))
    table_colour_factor: tuple[float, float] = (0.8, 1.15)
    table_texture_probability: float = 0.6
    table_textures: tuple[str, ...] = ("noise", "wood", "tiles")
    demo_training_table_probability: float = 0.0
    # GNet's depth: sigma(z) = a + b (z - 0.4 m)^2 (m), half the pixels of the discontinuity band
    # dropped, 0-5 elliptical holes; colour: gain 1 +- rgb_gain per channel, Gaussian noise
    depth_sigma_m: tuple[float, float] = (0.0012, 0.0019)
    depth_band_dropout: float = 0.5
    depth_holes: tuple[int, int] = (0, 5)
    rgb_gain: float = 0.08
    rgb_noise_sigma: tuple[float, float] = (1.0, 4.0)  # grey levels
    # demonstration frames: with probability demo_blur_probability the whole clip is smeared
    # along one uniform direction over an integer length of demo_motion_blur_px pixels
    # (shifts.line_blur); else sharp. The shipped demonstration set is sharp
    demo_blur_probability: float = 0.0
    demo_motion_blur_px: tuple[int, int] = (2, 3)
    # demonstration clips: duration (s) at a fixed frame rate, so the hand's speed scales with
    # its inverse; the scenario's own demonstrations (`v2c run`, the imitation trials) last
    # demo_scenario_duration_s
    demo_duration_s: tuple[float, float] = (3.0, 6.0)
    demo_scenario_duration_s: float = 4.5
    # skin: a mix of a light and a dark tone, t ~ U(0, 1), plus N(0, skin_jitter) per channel
    skin_light: tuple[float, float, float] = (0.96, 0.80, 0.69)
    skin_dark: tuple[float, float, float] = (0.33, 0.20, 0.13)
    skin_jitter: float = 0.02
    # gloves: with probability glove_probability the hand is a glove of a uniform colour at
    # least glove_margin (Euclidean, RGB) from every held-out glove colour (synth.hand.training_glove);
    # the shipped demonstration set has no gloves
    glove_probability: float = 0.0
    glove_margin: float = 0.3


TRAINING = TrainingRanges()

# The caption networks' second training set (`v2c data demos --ranges wide`): the station's
# demonstrations with every demonstration range widened towards, and still short of, the held-out
# shifts: the camera jittered twice as far (6 cm, 6 deg per axis; the demo_camera shift moves it
# 10 cm and tilts it 10-20 deg), lights 0.65-1.45 (the same middle, so the lighting shift's
# factors stay outside) up to 55 deg from vertical with a tint of up to 0.3, a glove in half the
# clips, one of GNet's training table tops in 60%, a blur of 2-3 pixels in half. Every field that
# is not a demonstration's is TRAINING's.
WIDE_DEMOS = dataclasses.replace(
    TRAINING, demo_camera_jitter_m=0.06, demo_camera_jitter_deg=6.0, demo_light_intensity=(0.65, 1.45),
    demo_light_slope=1.0, demo_light_tint=0.3, glove_probability=0.5, demo_training_table_probability=0.6,
    demo_blur_probability=0.5)
# `v2c data demos --ranges NAME`: "station" (the default; the evaluation sets and the first
# training set) or "wide"
DEMO_RANGES = {"station": TRAINING, "wide": WIDE_DEMOS}

# The figures of `v2c eval shifts`: GNet-RGBD's held-out rectangle and class accuracy, the grasp
# trials, caption exact and BLEU_4 (CNet and V2C), and the imitation trials (CNet + GNet-RGBD).
FIGURES = ("gnet", "grasp", "caption", "imitation")


@dataclasses.dataclass(frozen=True)
class CameraShift:
    """The robot camera moved ``move_m`` along a random horizontal direction of the world and
    tilted ``tilt_deg`` about a random axis in its image plane (so at least one axis leaves the
    training jitter box: move / sqrt(2) > 3 cm, tilt / sqrt(2) > 3 deg)."""

    move_m: tuple[float, float] = (0.05, 0.10)
    tilt_deg: tuple[float, float] = (5.0, 10.0)


@dataclasses.dataclass(frozen=True)
class DemoCameraShift:
    """The demonstration camera moved ``move_m`` along a random horizontal direction, raised or
    lowered by ``height_m``, and turned ``tilt_deg`` back towards where it looked: an oblique
    view of the same table, as a camera set up to film a demonstration is pointed at it (tilted
    about a random axis, it often looks past the table's edge; docs/design.md)."""

    move_m: float = 0.10
    height_m: float = 0.15
    tilt_deg: tuple[float, float] = (10.0, 20.0)


@dataclasses.dataclass(frozen=True)
class LightingShift:
    """Every light's intensity set to a factor (``dim`` or ``bright``, drawn) times the middle
    of its training range, plus one coloured light (one of ``colours``, each with a channel
    far below the training minimum) from a low side angle (``elevation_deg`` above the table)."""

    dim: tuple[float, float] = (0.4, 0.6)
    bright: tuple[float, float] = (1.5, 2.0)
    colours: tuple[tuple[float, float, float], ...] = ((1.0, 0.45, 0.25), (0.35, 0.5, 1.0),
                                                      (0.45, 1.0, 0.4), (1.0, 0.4, 0.9))
    elevation_deg: tuple[float, float] = (5.0, 15.0)
    side_intensity: tuple[float, float] = (0.6, 0.9)


@dataclasses.dataclass(frozen=True)
class TableShift:
    """A table top of a texture family training never uses (``textures``: a two-colour checker,
    a woven cloth), in colours outside the training palette (``palette``: saturated)."""

    textures: tuple[str, ...] = ("checker", "cloth")
    palette: tuple[tuple[float, float, float], ...] = ((0.15, 0.45, 0.20), (0.60, 0.12, 0.12),
                                                      (0.40, 0.20, 0.55), (0.10, 0.30, 0.65))


@dataclasses.dataclass(frozen=True)
class ScaleShift:
    """Every object scaled by one of ``factors``."""

    factors: tuple[float, ...] = (0.85, 1.15)


@dataclasses.dataclass(frozen=True)
class ClutterShift:
    """``objects`` objects (inclusive) on the table; the added ones are first tried touching a
    neighbour with ``touching_probability``."""

    objects: tuple[int, int] = (11, 14)
    touching_probability: float = 0.9


@dataclasses.dataclass(frozen=True)
class NoiseShift:
    """Depth noise sigma times ``depth_sigma_factor``, every pixel of the discontinuity band
    dropped (``band_dropout``) and ``extra_holes`` more holes (so 6-15 against 0-5); colour noise
    of sigma ``rgb_noise_sigma`` grey levels; demonstration frames blurred along a random
    direction over ``motion_blur_px`` pixels."""

    depth_sigma_factor: float = 2.0
    band_dropout: float = 1.0
    extra_holes: tuple[int, int] = (6, 10)
    rgb_noise_sigma: tuple[float, float] = (6.0, 10.0)
    motion_blur_px: tuple[int, int] = (5, 9)


@dataclasses.dataclass(frozen=True)
class SpeedShift:
    """The demonstration's duration multiplied by one of ``factors`` (0.5: twice as fast)."""

    factors: tuple[float, ...] = (0.5, 2.0)


@dataclasses.dataclass(frozen=True)
class HandShift:
    """A gloved hand of one of ``colours`` (RGB), none near the skin tones' line."""

    colours: tuple[tuple[float, float, float], ...] = ((0.15, 0.35, 0.85), (0.20, 0.70, 0.30),
                                                      (0.55, 0.20, 0.70), (0.95, 0.90, 0.15))


@dataclasses.dataclass(frozen=True)
class Shift:
    """One named shift: what it changes (``held_out``, its values), the training range beside
    it (``training``, in words; the numbers are ``TRAINING``'s) and the ``figures`` it applies
    to (a figure a shift does not reach is left out of its row)."""

    name: str
    held_out: object
    training: str
    figures: tuple[str, ...]


SHIFTS: dict[str, Shift] = {s.name: s for s in (
    Shift("camera", CameraShift(), "each axis +-3 cm, each angle +-3 deg", ("gnet", "grasp", "imitation")),
    Shift("demo_camera", DemoCameraShift(), "each axis +-3 cm, each angle +-2 deg", ("caption", "imitation")),
    Shift("lighting", LightingShift(), "headlight 0.8-1.2 and 0-2 world lights 0.2-0.7 of near-white "
          "colour, both GNets' images relit x0.77-1.23, each channel +-10% (GNet); 1-2 lights 0.8-1.3 "
          "within 40 deg of vertical (demonstrations)", FIGURES),
    Shift("table", TableShift(), "plain, noise, wood grain or tiles in the wood/grey/blue palette, "
          "and GNet-RGB's images half repainted with stripes or blotches (GNet); the station's plain "
          "table (demonstrations)", ("gnet", "caption")),
    Shift("scale", ScaleShift(), "0.9-1.1 per object", ("gnet",)),
    Shift("clutter", ClutterShift(), "3-10 objects, half first tried touching a neighbour (GNet); 3 "
          "(grasp trials); 4-5 (imitation)",
          ("gnet", "grasp", "imitation")),
    Shift("noise", NoiseShift(), "depth sigma 1.2 mm + 1.9 mm/m^2 (z - 0.4 m)^2, half the edge band "
          "and 0-5 holes; colour noise 1-4 grey levels, GNet-RGB's images half smeared 0.5-4 px; sharp "
          "demonstrations", ("gnet", "caption", "imitation")),
    Shift("speed", SpeedShift(), "demonstrations of 3-6 s (4.5 s in the imitation trials)", ("caption", "imitation")),
    Shift("hand", HandShift(), "skin tones from light to dark", ("caption", "imitation")),
)}
SHIFT_NAMES = tuple(SHIFTS)


def parse_shifts(text: str, field: str = "--shift", applies_to: str | None = None) -> tuple[str, ...]:
    """The shift names of ``NAME[,NAME]`` in ``SHIFTS`` order; InputError naming ``field`` for an
    unknown or repeated name, or (``applies_to``, a figure of ``FIGURES``) one that does not
    reach that figure."""
    names = [name.strip() for name in text.split(",")]
    return check_shifts(names, field, applies_to)


def check_shifts(names, field: str, applies_to: str | None = None) -> tuple[str, ...]:
    """``names`` checked as ``parse_shifts`` does; the first bad one is named as ``field[i]``
    when ``names`` is a list from a file (``field`` "shifts") or as ``field`` otherwise."""
    for i, name in enumerate(names):
        where = f"{field}[{i}]" if field == "shifts" else field
        if name not in SHIFTS:
            raise InputError(f"{where}: unknown shift {name!r}; allowed: {', '.join(SHIFT_NAMES)}")
        if list(names).count(name) > 1:
            raise InputError(f"{where}: {name!r} is named twice")
        if applies_to is not None and applies_to not in SHIFTS[name].figures:
            reaching = [n for n, s in SHIFTS.items() if applies_to in s.figures]
            raise InputError(f"{where}: {name!r} does not change {_WHAT[applies_to]}; allowed: "
                             f"{', '.join(reaching)}")
    return tuple(n for n in SHIFT_NAMES if n in names)


_WHAT = {"gnet": "GNet's images", "grasp": "the grasp trials", "caption": "demonstration clips",
         "imitation": "the imitation trials"}


def shift_rng(seed: int, name: str, *key: int) -> np.random.Generator:
    """The stream of shift ``name`` for ``key`` (e.g. (0, batch), (1, image)) in a data set
    seeded ``seed``: one per shift, so shifts combined draw what each draws alone, and disjoint
    from every nominal stream (none has ``SHIFT_STREAM`` second)."""
    return np.random.default_rng([seed, SHIFT_STREAM, SHIFT_NAMES.index(name), *key])


def shift_streams(seed: int, names: tuple[str, ...], *key: int) -> dict[str, np.random.Generator]:
    """``shift_rng`` of each of ``names`` for ``key``."""
    return {name: shift_rng(seed, name, *key) for name in names}


def held_out(name: str):
    """The held-out values of shift ``name`` (its dataclass)."""
    return SHIFTS[name].held_out


# ---------------------------------------------------------------------------------------------
# Draws of the held-out values


def camera_move(rng: np.random.Generator, move_m: tuple[float, float] | float, tilt_deg: tuple[float, float],
                height_m: float = 0.0, R_WC: RotationMatrix | None = None) -> tuple[np.ndarray, RotationMatrix]:
    """A held-out camera displacement: (p, R) with p (m, world) of horizontal length in
    ``move_m`` along a random direction plus +-``height_m`` in z, and R a tilt in ``tilt_deg``
    about an axis of the camera's image plane (camera frame), so that X_WC' =
    RigidTransform(p) @ X_WC @ RigidTransform(R). The axis is random, or, given the camera's
    orientation ``R_WC``, the one that turns the optical axis against the horizontal move
    (back towards what the camera looked at)."""
    low, high = (move_m, move_m) if np.isscalar(move_m) else move_m
    heading = rng.uniform(-math.pi, math.pi)
    length = rng.uniform(low, high)
    up = height_m * (1.0 if rng.random() < 0.5 else -1.0)
    p = np.array([length * math.cos(heading), length * math.sin(heading), up])
    axis_angle = rng.uniform(-math.pi, math.pi)  # drawn either way: the tilt's draw stays in place
    tilt = math.radians(rng.uniform(*tilt_deg))
    axis = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
    if R_WC is not None:  # the axis turning the optical axis (R_WC's z) against the horizontal move
        back_W = np.cross(R_WC.matrix()[:, 2], [-p[0], -p[1], 0.0])
        if np.linalg.norm(back_W) > 1e-9:  # none when the camera looks along the move
            axis = R_WC.inverse() @ (back_W / np.linalg.norm(back_W))
    return p, RotationMatrix(AngleAxis(tilt, axis))


def moved_camera(rng: np.random.Generator, X_WC: RigidTransform, shift: CameraShift | DemoCameraShift) -> RigidTransform:
    """``X_WC`` displaced by a ``camera_move`` of ``shift``'s values."""
    if isinstance(shift, DemoCameraShift):
        p, R = camera_move(rng, shift.move_m, shift.tilt_deg, shift.height_m, X_WC.rotation())
    else:
        p, R = camera_move(rng, shift.move_m, shift.tilt_deg)
    return RigidTransform(p) @ X_WC @ RigidTransform(R)


def intensity_factor(rng: np.random.Generator, shift: LightingShift = LightingShift()) -> float:
    """A held-out light intensity factor: ``dim`` or ``bright``, either with probability 1/2."""
    return float(rng.uniform(*(shift.dim if rng.random() < 0.5 else shift.bright)))


def side_light(rng: np.random.Generator, shift: LightingShift = LightingShift()) -> LightParameter:
    """The coloured directional world light from a low side angle of ``shift``."""
    azimuth = rng.uniform(-math.pi, math.pi)
    elevation = math.radians(rng.uniform(*shift.elevation_deg))
    direction = [-math.cos(elevation) * math.cos(azimuth), -math.cos(elevation) * math.sin(azimuth),
                 -math.sin(elevation)]  # from the light towards the table
    colour = shift.colours[int(rng.integers(len(shift.colours)))]
    return LightParameter(type="directional", frame="world", color=Rgba(*colour, 1.0),
                          intensity=float(rng.uniform(*shift.side_intensity)), direction=direction)


def held_out_lights(rng: np.random.Generator, nominal: list[LightParameter],
                    training_intensities: list[tuple[float, float]]) -> list[LightParameter]:
    """``nominal`` lights with each intensity set to one held-out factor times the middle of
    its ``training_intensities`` range, plus the ``side_light``."""
    factor = intensity_factor(rng)
    lights = []
    for light, (low, high) in zip(nominal, training_intensities, strict=True):
        lights.append(LightParameter(type=light.type, frame=light.frame, color=light.color,
                                     intensity=factor * (low + high) / 2, direction=light.direction))
    return lights + [side_light(rng)]


def glove_colour(rng: np.random.Generator, shift: HandShift = HandShift()) -> np.ndarray:
    """A held-out glove colour, RGBA."""
    return np.array([*shift.colours[int(rng.integers(len(shift.colours)))], 1.0])


def motion_blur(frames: np.ndarray, rng: np.random.Generator, shift: NoiseShift = NoiseShift()) -> np.ndarray:
    """Frames (T, H, W, 3) uint8 blurred along one random direction over a held-out length."""
    length = int(rng.integers(shift.motion_blur_px[0], shift.motion_blur_px[1] + 1))
    return line_blur(frames, length, math.degrees(rng.uniform(0, math.pi)))


def line_blur(frames: np.ndarray, length: int, angle: float) -> np.ndarray:
    """Frames (T, H, W, 3) uint8 each averaged along a line of ``length`` pixels at ``angle``
    degrees (counter-clockwise from the image's +x), as a camera moving during the exposure."""
    import cv2

    kernel = np.zeros((length, length), np.float32)
    kernel[length // 2, :] = 1.0
    rotation = cv2.getRotationMatrix2D(((length - 1) / 2, (length - 1) / 2), angle, 1.0)
    kernel = cv2.warpAffine(kernel, rotation, (length, length))
    kernel /= kernel.sum()
    return np.stack([cv2.filter2D(frame, -1, kernel) for frame in frames])


# ---------------------------------------------------------------------------------------------
# Shifted data sets are never training data


def first_record(folder: str | pathlib.Path,
                 patterns: tuple[str, ...] = ("[0-9]*.json", "clips/demo_*.json")) -> dict | None:
    """The first record of a `v2c data gnet` or `v2c data demos` set (``NNNNNN.json`` or
    ``clips/demo_NNNNN.json``, the first of ``patterns`` that matches); None when there is none,
    or it is not a readable JSON object."""
    folder = pathlib.Path(folder)
    for pattern in patterns:
        first = next(iter(sorted(folder.glob(pattern))), None)
        if first is not None:
            try:
                record = json.loads(first.read_text())
            except (ValueError, OSError):
                return None
            return record if isinstance(record, dict) else None
    return None


def data_set_shifts(folder: str | pathlib.Path) -> tuple[str, ...] | None:
    """The shifts a `v2c data gnet` or `v2c data demos` set was rendered with (empty: nominal;
    None: no readable record, which the set's reader reports), from its first record (the
    generators refuse to mix shifts in one folder)."""
    record = first_record(folder)
    return None if record is None else tuple(record.get("shifts", ()))


def refuse_shifted(folder: str | pathlib.Path, flag: str = "--data") -> None:
    """InputError when ``folder`` holds a shifted data set: training reads nominal data only."""
    shifts = data_set_shifts(folder)
    if shifts:
        raise InputError(f"{flag} {folder}: a held-out shifted set ({', '.join(shifts)}), for "
                         f"evaluation only; train on a set rendered without --shift")


def check_same_shifts(folder: str | pathlib.Path, shifts: tuple[str, ...], flag: str = "--out") -> None:
    """InputError when ``folder`` already holds a set rendered with other shifts (resuming into
    it would mix two distributions)."""
    existing = data_set_shifts(folder)
    if existing is not None and existing != tuple(shifts):
        def describe(s):
            return f"shifts {', '.join(s)}" if s else "no shift"
        raise InputError(f"{flag} {folder}: holds a set rendered with {describe(existing)}; this run "
                         f"asks for {describe(shifts)}: use another folder")


# Where the clutter shift adds objects (metres, world frame): the robot camera's view of the
# table within the arm's reach.
CLUTTER_REGION = PlacementRegion(x=[0.28, 0.76], y=[-0.36, 0.36])


def shifted_scenario(scenario: Scenario, shifts) -> Scenario:
    """``scenario`` (its station nominal) under the held-out ``shifts`` (names checked by
    ``check_shifts``), recorded in its ``shifts`` field. The station's part is made here,
    each from its own stream ``shift_rng(random_seed, name, 4)``: ``camera`` moves and tilts the
    robot camera (``X_PB``; the planner reads the moved pose), ``lighting`` gives the robot
    camera's renderer a held-out headlight intensity and a coloured low side light, ``clutter``
    adds objects of categories not yet on the table (random placements in ``CLUTTER_REGION``
    after the scenario's own, as close as ``PLACEMENT_CLEARANCE`` allows) up to 11-14. The
    demonstration's part (demo_camera, lighting, noise, speed, hand) is drawn by the demo
    renderer from the ``shifts`` field."""
    shifts = check_shifts(list(shifts), "shifts")  # in SHIFTS order
    cameras = dict(scenario.cameras)
    objects = list(scenario.objects)
    if ROBOT_CAMERA in cameras and ("camera" in shifts or "lighting" in shifts):
        camera = copy.deepcopy(cameras[ROBOT_CAMERA])
        if "camera" in shifts:
            X_PB = moved_camera(shift_rng(scenario.random_seed, "camera", 4),
                                camera.X_PB.GetDeterministicValue(), CameraShift())
            camera.X_PB = Transform(X_PB)
        if "lighting" in shifts:
            rng = shift_rng(scenario.random_seed, "lighting", 4)
            headlight = LightParameter(type="directional", frame="camera", intensity=intensity_factor(rng),
                                       direction=[0, 0, 1])
            camera.renderer_class = RenderEngineVtkParams(
                lights=[headlight, side_light(rng)], default_clear_color=list(camera.background.rgba[:3]))
        cameras[ROBOT_CAMERA] = camera
    if "clutter" in shifts:
        rng = shift_rng(scenario.random_seed, "clutter", 4)
        clutter: ClutterShift = held_out("clutter")
        total = int(rng.integers(clutter.objects[0], clutter.objects[1] + 1))
        present = {o.category for o in objects}
        free = [name for name in labels.CATEGORY_NAMES if name not in present]
        extra = list(rng.permutation(free))[:max(0, total - len(objects))]
        objects += [ObjectConfig(category=str(name), region=CLUTTER_REGION) for name in extra]
    return dataclasses.replace(scenario, cameras=cameras, objects=objects, shifts=list(shifts))


def scenario_under_its_shifts(scenario: Scenario, source: str) -> Scenario:
    """``scenario`` as read from ``source`` under the held-out shifts its ``shifts`` field names
    (``shifted_scenario``): InputError naming ``source`` and the field for a name that is not a
    shift or does not change the imitation."""
    try:
        names = check_shifts(scenario.shifts, "shifts", applies_to="imitation")
    except InputError as error:
        raise InputError(f"{source}: {error}") from None
    return shifted_scenario(dataclasses.replace(scenario, shifts=[]), names) if names else scenario
