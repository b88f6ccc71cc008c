"""Regenerates models/meshes/unit_sphere.obj and unit_cylinder.obj, the coarse stand-ins for
ellipsoids, spheres and cylinders in the demonstration renderer (``synth.visual_sdf``, ``coarse``).

Run from anywhere: ``.venv/bin/python models/meshes/generate.py``; ``--check`` fails if a
committed file differs from what this writes (the output is deterministic).

RenderEngineVtk tessellates every primitive finely (an ellipsoid into about 5,000 triangles, a
cylinder into about 200), and on the CPU renderer that geometry is most of a 240x240 frame's cost.
These meshes carry per-vertex normals, so they shade smoothly like the primitives:

- ``unit_sphere.obj``: radius 1 about the origin, 32 segments around z by 16 from pole to pole
  (960 triangles). Scaled by (a, b, c) it is the ellipsoid with radii a, b, c.
- ``unit_cylinder.obj``: radius 1, length 1 along z, centred on the origin, 16 sides, capped
  (64 triangles). Scaled by (r, r, l) it is Drake's Cylinder(r, l).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))

from v2c_drake.io import generated_files_main  # noqa: E402

SPHERE_SEGMENTS = (32, 16)  # around z, pole to pole
CYLINDER_SIDES = 16


def _obj(vertices: list[tuple[float, float, float]], normals: list[tuple[float, float, float]],
         faces: list[tuple[int, int, int]], comment: str) -> str:
    """OBJ text; vertex i has normal i; faces are 0-based, counter-clockwise seen from outside."""
    lines = [f"# {comment}"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in normals]
    lines += ["f " + " ".join(f"{k + 1}//{k + 1}" for k in face) for face in faces]
    return "\n".join(lines) + "\n"


def unit_sphere(around: int, rings: int) -> str:
    vertices = []  # ring i (polar angle pi i / rings), column j (azimuth 2 pi j / around)
    for i in range(rings + 1):
        polar = math.pi * i / rings
        for j in range(around):
            azimuth = 2 * math.pi * j / around
            vertices.append((math.sin(polar) * math.cos(azimuth), math.sin(polar) * math.sin(azimuth),
                             math.cos(polar)))
    faces = []
    for i in range(rings):
        for j in range(around):
            a, b = i * around + j, i * around + (j + 1) % around
            c, d = a + around, b + around
            if i > 0:  # the top ring's quads degenerate to triangles at the pole
                faces.append((a, c, b))
            if i < rings - 1:
                faces.append((b, c, d))
    return _obj(vertices, vertices, faces, f"unit sphere, {around} x {rings} segments")


def unit_cylinder(sides: int) -> str:
    ring = [(math.cos(2 * math.pi * j / sides), math.sin(2 * math.pi * j / sides)) for j in range(sides)]
    vertices, normals, faces = [], [], []
    for x, y in ring:  # the side: smooth radial normals
        vertices += [(x, y, -0.5), (x, y, 0.5)]
        normals += [(x, y, 0.0), (x, y, 0.0)]
    for j in range(sides):
        a, b, c, d = 2 * j, 2 * j + 1, 2 * ((j + 1) % sides), 2 * ((j + 1) % sides) + 1
        faces += [(a, c, b), (b, c, d)]
    for z in (-0.5, 0.5):  # the caps: flat normals, a fan about the centre
        centre = len(vertices)
        vertices.append((0.0, 0.0, z))
        vertices += [(x, y, z) for x, y in ring]
        normals += [(0.0, 0.0, math.copysign(1.0, z))] * (sides + 1)
        for j in range(sides):
            a, b = centre + 1 + j, centre + 1 + (j + 1) % sides
            faces.append((centre, b, a) if z < 0 else (centre, a, b))
    return _obj(vertices, normals, faces, f"unit cylinder, {sides} sides")


def main(argv=None) -> int:
    files = {HERE / "unit_sphere.obj": unit_sphere(*SPHERE_SEGMENTS),
             HERE / "unit_cylinder.obj": unit_cylinder(CYLINDER_SIDES)}
    return generated_files_main(files, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    sys.exit(main())
