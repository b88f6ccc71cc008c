"""The 17 object categories of the paper, with the facts every module shares about them.

Class index 0 is the background; category ``CATEGORIES[i]`` has class index ``i + 1``.
Sizes are in metres, masses in kilograms, colours are linear RGB in [0, 1].
"""

from __future__ import annotations

import dataclasses

# The surfaces inside a support, from the models (models/objects/generate.py builds them so):
PLATE_BASE_HEIGHT = 0.008  # top of a plate's base disk, inside its rim (m)
CUP_FLOOR_HEIGHT = 0.010  # top of a cup's floor (m)


@dataclasses.dataclass(frozen=True)
class Category:
    """One object category.

    ``footprint_radius`` bounds the object's outline seen from above (for placement checks);
    ``height`` is the top of the object above the surface it rests on.
    ``kind`` is one of ``block``, ``fruit``, ``plate`` or ``cup``.
    """

    name: str
    kind: str
    colour: tuple[float, float, float]
    footprint_radius: float
    height: float
    mass: float

    @property
    def graspable(self) -> bool:
        """Blocks and fruits are picked up; plates and cups are only targets."""
        return self.kind in ("block", "fruit")

    @property
    def relation(self) -> str | None:
        """The relation an object placed on this one has to it, or None if nothing can be."""
        return {"block": "on", "plate": "on", "cup": "into"}.get(self.kind)

    @property
    def support_height(self) -> float | None:
        """Height (m) above this object's base of the surface that something placed on or into
        it rests on: a block's top, a plate's base, a cup's floor; None for fruit."""
        return {"block": self.height, "plate": PLATE_BASE_HEIGHT,
                "cup": CUP_FLOOR_HEIGHT}.get(self.kind)

    @property
    def class_index(self) -> int:
        return CATEGORY_NAMES.index(self.name) + 1

    @property
    def model_url(self) -> str:
        return f"package://v2c_drake_models/objects/{self.name}.sdf"


_BLOCK = dict(kind="block", footprint_radius=0.0354, height=0.05, mass=0.10)
_PLATE = dict(kind="plate", footprint_radius=0.09, height=0.02, mass=0.30)
_CUP = dict(kind="cup", footprint_radius=0.05, height=0.09, mass=0.30)

CATEGORIES: tuple[Category, ...] = (
    Category("pink_block", colour=(1.00, 0.45, 0.70), **_BLOCK),
    Category("blue_block", colour=(0.10, 0.30, 0.90), **_BLOCK),
    Category("yellow_block", colour=(0.95, 0.85, 0.10), **_BLOCK),
    Category("green_block", colour=(0.10, 0.70, 0.20), **_BLOCK),
    Category("red_block", colour=(0.85, 0.10, 0.10), **_BLOCK),
    Category("purple_block", colour=(0.50, 0.15, 0.70), **_BLOCK),
    Category("orange_block", colour=(1.00, 0.50, 0.05), **_BLOCK),
    Category("pear", "fruit", (0.75, 0.80, 0.30), footprint_radius=0.035, height=0.10, mass=0.18),
    Category("kiwi", "fruit", (0.45, 0.33, 0.20), footprint_radius=0.031, height=0.05, mass=0.08),
    Category("apple", "fruit", (0.80, 0.08, 0.12), footprint_radius=0.037, height=0.072, mass=0.18),
    Category("lemon", "fruit", (0.98, 0.90, 0.20), footprint_radius=0.041, height=0.056, mass=0.10),
    Category("orange", "fruit", (1.00, 0.55, 0.00), footprint_radius=0.038, height=0.074, mass=0.18),
    Category("green_plate", colour=(0.10, 0.70, 0.20), **_PLATE),
    Category("blue_plate", colour=(0.10, 0.30, 0.90), **_PLATE),
    Category("red_plate", colour=(0.85, 0.10, 0.10), **_PLATE),
    Category("blue_cup", colour=(0.10, 0.30, 0.90), **_CUP),
    Category("red_cup", colour=(0.85, 0.10, 0.10), **_CUP),
)

CATEGORY_NAMES: tuple[str, ...] = tuple(c.name for c in CATEGORIES)
NUM_CLASSES = len(CATEGORIES)  # 17; with the background, segmentation has 18 classes
GRASPABLE: tuple[str, ...] = tuple(c.name for c in CATEGORIES if c.graspable)  # the 12 of the trials

_BY_NAME = {c.name: c for c in CATEGORIES}


MIN_COLOUR_DISTANCE = 0.25  # max-channel distance of object and target colours (linear RGB)


def colours_distinct(a: str, b: str) -> bool:
    """Whether categories ``a`` and ``b`` differ in colour by at least ``MIN_COLOUR_DISTANCE``
    in some channel: a demonstration moves an object onto a target of another colour, so that
    the video difference map tells them apart (the clips' and the imitation tasks' rule)."""
    difference = max(abs(x - y) for x, y in zip(category(a).colour, category(b).colour))
    return difference >= MIN_COLOUR_DISTANCE


def category(name: str) -> Category:
    """The category called ``name``; KeyError names the allowed ones."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown category {name!r}; allowed: {', '.join(CATEGORY_NAMES)}") from None
