"""Visual-only copies of our SDF models, for the data generators' render-only scenes.

The generators pose every body kinematically and never simulate, so collision geometry is dead
weight there, and costly: Drake parses one of our object models with its collision spheres and
proximity properties in about 25 ms, and without them in under 1 ms. ``visual_sdf`` returns a
model's SDF text with every ``<collision>`` element dropped, optionally scaled uniformly and
renamed, for ``Parser.AddModelsFromString``. Visual geometry, body names and body order are
those of the file, so renders and label images are the same as from the full model.
"""

from __future__ import annotations

import functools
import pathlib
import re

from v2c_drake.scenario import MODELS_PACKAGE_XML

MODELS = MODELS_PACKAGE_XML.parent
OBJECTS = MODELS / "objects"  # <category>.sdf
TABLE = MODELS / "table" / "table.sdf"

_SCALED_TAGS = re.compile(r"<(size|radius|length|radii)>([^<]*)</\1>")
_POSE = re.compile(r"<pose>([^<]*)</pose>")
_COLLISION = re.compile(r"<collision .*?</collision>", re.S)
_MODEL_NAME = re.compile(r'<model name="[^"]*">')


@functools.lru_cache(maxsize=None)
def _without_collisions(path: pathlib.Path) -> str:
    return _COLLISION.sub("", path.read_text())


def visual_sdf(path: pathlib.Path, model_name: str, scale: float = 1.0) -> str:
    """The SDF model at ``path`` without collision elements, named ``model_name``, uniformly
    scaled by ``scale``: every pose translation and every box size, radius, length and
    ellipsoid radii multiplied by it (1.0 leaves the numbers as written)."""
    text = _without_collisions(pathlib.Path(path))
    if scale != 1.0:
        def scale_numbers(s: str, n: int | None = None) -> str:
            values = s.split()
            k = len(values) if n is None else n
            return " ".join([f"{float(v) * scale:.9g}" for v in values[:k]] + values[k:])

        text = _SCALED_TAGS.sub(lambda m: f"<{m[1]}>{scale_numbers(m[2])}</{m[1]}>", text)
        text = _POSE.sub(lambda m: f"<pose>{scale_numbers(m[1], 3)}</pose>", text)
    return _MODEL_NAME.sub(f'<model name="{model_name}">', text, count=1)


def object_sdf(category: str, model_name: str, scale: float = 1.0) -> str:
    """``visual_sdf`` of a category's model (models/objects/<category>.sdf)."""
    return visual_sdf(OBJECTS / f"{category}.sdf", model_name, scale)
