"""A person's hand and forearm made of primitives, as kinematic bodies of a MultibodyPlant.

The hand is 12 free bodies with visual geometry only: a palm box, four fingers and a thumb of
two cylinder segments each, and a forearm cylinder. The cylinders are the 16-sided mesh
``visual_sdf.COARSE_CYLINDER`` scaled to size, not Drake's Cylinder (nor capsules):
RenderEngineVtk tessellates primitives finely, ten capsules triple a software-rendered frame's
time and the 11 primitive cylinders cost about a tenth of it. Nothing is simulated; the demo
renderer sets every body's pose per frame with ``MultibodyPlant.SetFreeBodyPose`` from
``hand_body_poses``.

Palm frame P (metres): origin at the palm box's centre, +x towards the fingers, +z out of the
back of the hand (palm down over the table: +z up), +y to the hand's left. A right hand's thumb
is on +y, a left hand's on -y. Finger curl rotates each segment about its joint's +y axis, which
turns the fingertips towards -z (under the palm), i.e. closes the hand.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.geometry import Box, Mesh
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RigidBody, SpatialInertia

from v2c_drake.shifts import TRAINING, HandShift
from v2c_drake.synth.visual_sdf import COARSE_CYLINDER


@dataclasses.dataclass(frozen=True)
class HandShape:
    """Dimensions of the hand in metres (an adult's, roughly)."""

    palm: tuple[float, float, float] = (0.085, 0.080, 0.024)  # length (x), width (y), thickness
    finger_radius: float = 0.0085
    # (proximal, distal) segment lengths of index, middle, ring and little finger
    finger_lengths: tuple[tuple[float, float], ...] = ((0.045, 0.040), (0.050, 0.043),
                                                       (0.047, 0.040), (0.037, 0.032))
    thumb_radius: float = 0.0100
    thumb_lengths: tuple[float, float] = (0.040, 0.034)
    forearm_radius: float = 0.030
    forearm_length: float = 0.34
    # full curl of the proximal and the distal joint (rad) at closure 1
    curl: tuple[float, float] = (1.05, 0.9)


SEGMENTS = ("index", "middle", "ring", "little", "thumb")


@dataclasses.dataclass
class Hand:
    """The hand's bodies in a plant, by name: ``palm``, ``forearm``, ``<finger>_<1|2>``."""

    bodies: dict[str, RigidBody]
    shape: HandShape
    right: bool


def add_hand(plant: MultibodyPlant, skin_rgba: np.ndarray, right: bool,
             shape: HandShape = HandShape(), prefix: str = "hand") -> Hand:
    """Adds the hand's bodies (free, with visual geometry of colour ``skin_rgba``) to an
    unfinalised ``plant`` in a model instance ``prefix``."""
    instance = plant.AddModelInstance(prefix)
    inertia = SpatialInertia.SolidSphereWithMass(0.1, 0.02)  # never simulated
    bodies: dict[str, RigidBody] = {}

    def body(name: str, geometry, X_BG: RigidTransform) -> None:
        b = plant.AddRigidBody(f"{prefix}_{name}", instance, inertia)
        plant.RegisterVisualGeometry(b, X_BG, geometry, f"{prefix}_{name}", skin_rgba)
        bodies[name] = b

    def cylinder(radius: float, length: float) -> Mesh:
        return Mesh(str(COARSE_CYLINDER), np.array([radius, radius, length]))

    body("palm", Box(*shape.palm), RigidTransform())
    # cylinders lie along their z axis: turn it onto the body's +x
    along_x = RigidTransform(RotationMatrix.MakeYRotation(math.pi / 2))
    body("forearm", cylinder(shape.forearm_radius, shape.forearm_length), along_x)
    for name, (l1, l2) in zip(SEGMENTS[:4], shape.finger_lengths):
        for k, length in ((1, l1), (2, l2)):
            body(f"{name}_{k}", cylinder(shape.finger_radius, length),
                 RigidTransform(along_x.rotation(), [length / 2, 0, 0]))
    for k, length in ((1, shape.thumb_lengths[0]), (2, shape.thumb_lengths[1])):
        body(f"thumb_{k}", cylinder(shape.thumb_radius, length),
             RigidTransform(along_x.rotation(), [length / 2, 0, 0]))
    return Hand(bodies, shape, right)


def hand_body_poses(hand: Hand, X_WP: RigidTransform, closure: float) -> dict[str, RigidTransform]:
    """World poses of every hand body for palm pose ``X_WP`` and finger ``closure`` in [0, 1]
    (0 open and flat, 1 fully curled). Segment frames sit at their joint, +x along the segment."""
    s = hand.shape
    L, W, T = s.palm
    c1, c2 = closure * s.curl[0], closure * s.curl[1]
    poses = {"palm": X_WP,
             # the forearm's frame is its centre, behind the palm along -x
             "forearm": X_WP @ RigidTransform([-L / 2 - s.forearm_length / 2 + 0.01, 0, 0.004])}
    spacing = (W - 2 * s.finger_radius) / 3
    for i, (name, (l1, _)) in enumerate(zip(SEGMENTS[:4], s.finger_lengths)):
        y = (W / 2 - s.finger_radius - i * spacing) * (1 if hand.right else -1)  # index on thumb side
        X_P1 = RigidTransform(RotationMatrix.MakeYRotation(c1), [L / 2, y, 0])
        X_12 = RigidTransform(RotationMatrix.MakeYRotation(c2), [l1, 0, 0])
        poses[f"{name}_1"] = X_WP @ X_P1
        poses[f"{name}_2"] = X_WP @ X_P1 @ X_12
    # the thumb leaves the palm's side near its base, splayed forward and under the palm
    side = 1 if hand.right else -1
    splay = RotationMatrix(RollPitchYaw(0, 0.35, side * 0.75))
    X_PT = RigidTransform(splay, [-L / 6, side * W / 2, -T / 4])
    X_T1 = RigidTransform(RotationMatrix.MakeZRotation(-side * 0.9 * closure)
                          @ RotationMatrix.MakeYRotation(0.3 * closure))
    X_T2 = RigidTransform(RotationMatrix.MakeYRotation(0.6 * closure), [s.thumb_lengths[0], 0, 0])
    poses["thumb_1"] = X_WP @ X_PT @ X_T1
    poses["thumb_2"] = X_WP @ X_PT @ X_T1 @ X_T2
    return poses


def skin_tone(rng: np.random.Generator) -> np.ndarray:
    """A random skin colour, RGBA in [0, 1], from light to dark with small jitter
    (``TRAINING.skin_light``, ``skin_dark``, ``skin_jitter``)."""
    light = np.array(TRAINING.skin_light)
    dark = np.array(TRAINING.skin_dark)
    t = rng.uniform()
    rgb = (1 - t) * light + t * dark + rng.normal(0, TRAINING.skin_jitter, 3)
    return np.array([*np.clip(rgb, 0, 1), 1.0])


def training_glove(rng: np.random.Generator, shift: HandShift = HandShift()) -> np.ndarray:
    """A glove of the training ranges, RGBA in [0, 1]: a uniform colour at least
    ``TRAINING.glove_margin`` (Euclidean, RGB) from every held-out glove colour of ``shift``."""
    held_out = np.array(shift.colours)
    while True:
        rgb = rng.uniform(0, 1, 3)
        if np.linalg.norm(held_out - rgb, axis=1).min() >= TRAINING.glove_margin:
            return np.array([*rgb, 1.0])
