"""Regenerates models/objects/<name>.sdf for the 17 categories of v2c_drake/labels.py.

Run from anywhere: ``.venv/bin/python models/objects/generate.py``. The output is deterministic
(same labels.py, same bytes), so the committed .sdf files can be checked with ``--check``.

Every model is called after its category and has one link, ``body``, whose frame is the model
frame: the origin is the centre of the object's footprint on the surface it rests on, z up, so a
pose with z = 0 rests it on the table. Height, footprint radius, mass and colour come from
labels.py; the visual diffuse colour is the category's colour.

Contact is plain point contact between primitives (friction 0.8). To make that robust, flat
faces that carry an object rest on small hidden spheres rather than on a single box- or
cylinder-pair contact point: blocks have eight 6 mm corner spheres (the box itself is inset by 0.5 mm),
fruits have four support spheres tangent to the table under them (so round fruit does not roll
away) and collide as spheres (one for apple and orange, a chain of three for the elongated kiwi and
lemon; their visuals are ellipsoids), plates and cups stand on eight support spheres (their base is raised by 0.5 mm).
Inertias are computed from the shapes (uniform density per part; a cup's floor carries 80% of
its mass so it does not tip).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))

from v2c_drake.io import generated_files_main  # noqa: E402
from v2c_drake.labels import CATEGORIES, CUP_FLOOR_HEIGHT, PLATE_BASE_HEIGHT, Category  # noqa: E402

MU = 0.8
INSET = 0.0005  # how far a supporting face sits behind its contact spheres
BUMP = 0.002  # radius of the hidden contact spheres
BLOCK_BUMP = 0.006  # radius of a block's corner spheres

# Plates: a disk base and a rim of boxes, total height = labels height (0.02).
PLATE_BASE = PLATE_BASE_HEIGHT
PLATE_RIM_T = 0.007
PLATE_RIM_N = 16
# Cups: a floor and a wall of thin boxes, outer radius = footprint radius, height = labels height.
CUP_FLOOR = CUP_FLOOR_HEIGHT
CUP_WALL_T = 0.005
CUP_WALL_N = 16
CUP_FLOOR_MASS_FRACTION = 0.8


@dataclass(frozen=True)
class Part:
    """A primitive: kind is box (size), cylinder (radius, length), ellipsoid (a, b, c), sphere (r)."""

    kind: str
    dims: tuple[float, ...]
    xyz: tuple[float, float, float]
    yaw: float = 0.0

    def volume(self) -> float:
        d = self.dims
        if self.kind == "box":
            return d[0] * d[1] * d[2]
        if self.kind == "cylinder":
            return math.pi * d[0] ** 2 * d[1]
        if self.kind == "ellipsoid":
            return 4 / 3 * math.pi * d[0] * d[1] * d[2]
        return 4 / 3 * math.pi * d[0] ** 3

    def inertia(self, m: float) -> np.ndarray:
        """Rotational inertia about the part's centre, in the link's axes."""
        d = self.dims
        if self.kind == "box":
            x, y, z = d
            diag = (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)
        elif self.kind == "cylinder":
            r, h = d
            diag = (m * (3 * r * r + h * h) / 12,) * 2 + (m * r * r / 2,)
        elif self.kind == "ellipsoid":
            a, b, c = d
            diag = (m * (b * b + c * c) / 5, m * (a * a + c * c) / 5, m * (a * a + b * b) / 5)
        else:
            diag = (2 / 5 * m * d[0] ** 2,) * 3
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        return R @ np.diag(diag) @ R.T

    def geometry(self) -> str:
        d = [_f(x) for x in self.dims]
        if self.kind == "box":
            return f"<box><size>{' '.join(d)}</size></box>"
        if self.kind == "cylinder":
            return f"<cylinder><radius>{d[0]}</radius><length>{d[1]}</length></cylinder>"
        if self.kind == "ellipsoid":
            return f"<ellipsoid><radii>{' '.join(d)}</radii></ellipsoid>"
        return f"<sphere><radius>{d[0]}</radius></sphere>"

    def pose(self) -> str:
        return f"<pose>{_v(self.xyz)} 0 0 {_f(self.yaw)}</pose>"


def _f(x: float) -> str:
    if abs(x) < 1e-12:
        return "0"
    s = f"{x:.9g}"
    return "0" if s in ("-0", "0") else s


def _v(xs) -> str:
    return " ".join(_f(x) for x in xs)


def _ring(n: int, r_out: float, t: float, z0: float, z1: float) -> list[Part]:
    """n boxes of radial thickness t whose inner faces meet, outer faces at r_out."""
    r_in = r_out - t
    half_len = r_in * math.tan(math.pi / n)
    parts = []
    for i in range(n):
        phi = 2 * math.pi * i / n
        rc = r_in + t / 2
        parts.append(
            Part("box", (t, 2 * half_len, z1 - z0), (rc * math.cos(phi), rc * math.sin(phi), (z0 + z1) / 2), phi)
        )
    return parts


def _supports(n: int, rho: float, phase: float = 0.0) -> list[Part]:
    """n hidden spheres of radius BUMP on a circle of radius rho, tangent to z = 0."""
    return [
        Part(
            "sphere",
            (BUMP,),
            (rho * math.cos(phase + 2 * math.pi * i / n), rho * math.sin(phase + 2 * math.pi * i / n), BUMP),
        )
        for i in range(n)
    ]


def _band(n: int, heights, reach: float, rho: float) -> list[Part]:
    """Rings of n hidden spheres (radius rho) reaching out to radius reach, at the given heights."""
    c = reach - rho
    return [
        Part("sphere", (rho,), (c * math.cos(2 * math.pi * i / n), c * math.sin(2 * math.pi * i / n), z))
        for z in heights
        for i in range(n)
    ]


def design(cat: Category):
    """(mass parts with their masses, visual parts, collision parts) for a category."""
    h, r = cat.height, cat.footprint_radius
    if cat.kind == "block":
        s = h
        cube = Part("box", (s, s, s), (0, 0, s / 2))
        b = s - 2 * INSET
        # Corner spheres of BLOCK_BUMP radius: their centres stay well outside a block below
        # even when a dropped block lands a few mm into it, so stacks do not sink.
        corners = [
            Part("sphere", (BLOCK_BUMP,), (sx * (s / 2 - BLOCK_BUMP), sy * (s / 2 - BLOCK_BUMP), z))
            for sx in (-1, 1)
            for sy in (-1, 1)
            for z in (BLOCK_BUMP, s - BLOCK_BUMP)
        ]
        return [(cube, cat.mass)], [cube], [Part("box", (b, b, b), (0, 0, s / 2))] + corners
    if cat.kind == "fruit":
        c = h / 2
        if cat.name == "pear":
            r_up = 0.025
            shapes = [Part("sphere", (r,), (0, 0, r)), Part("sphere", (r_up,), (0, 0, h - r_up))]
            # The pear's centre of mass sits ~1 cm above its lower sphere's centre, so a grasp
            # across the widest part (one contact point per pad on a sphere) lets it tip about
            # the grasp axis. Two hidden rings of spheres, proud of the equator by < 1 mm, give
            # each pad two contacts one above the other, whatever the grasp angle.
            spheres = shapes + _band(16, (r - 0.006, r + 0.006), r + 0.0008, 0.007)
        elif cat.name in ("kiwi", "lemon"):  # elongated, lying on its side along x
            shapes = [Part("ellipsoid", (r, c, c), (0, 0, c))]
            # Collision: a chain of spheres along x inside the ellipsoid's outline (see below).
            r_end = 0.8 * c
            x_end = r - r_end
            spheres = [Part("sphere", (c,), (0, 0, c))] + [
                Part("sphere", (r_end,), (sx * x_end, 0, c)) for sx in (-1, 1)
            ]
        else:  # apple, orange: slightly flattened spheres
            shapes = [Part("ellipsoid", (r, r, c), (0, 0, c))]
            spheres = [Part("sphere", (c,), (0, 0, c))]
        # Point contact with ellipsoids goes through a general convex solver that underestimates
        # deep penetrations (fruit sank through a cup's floor); spheres have exact closed forms.
        total = sum(p.volume() for p in shapes)
        masses = [(p, cat.mass * p.volume() / total) for p in shapes]
        return masses, shapes, spheres + _supports(4, 0.012, math.pi / 4)
    if cat.kind == "plate":
        base_visual = Part("cylinder", (r, PLATE_BASE), (0, 0, PLATE_BASE / 2))
        rim_out = _rim_outer_radius(r, PLATE_RIM_T, PLATE_RIM_N)
        rim = _ring(PLATE_RIM_N, rim_out, PLATE_RIM_T, PLATE_BASE - 0.002, h)
        solids = [base_visual] + rim
        total = sum(p.volume() for p in solids)
        masses = [(p, cat.mass * p.volume() / total) for p in solids]
        base_collision = Part("cylinder", (r, PLATE_BASE - INSET), (0, 0, (PLATE_BASE + INSET) / 2))
        return masses, solids, [base_collision] + rim + _supports(8, 0.075)
    if cat.kind == "cup":
        wall_out = _rim_outer_radius(r, CUP_WALL_T, CUP_WALL_N)
        floor_visual = Part("cylinder", (wall_out, CUP_FLOOR), (0, 0, CUP_FLOOR / 2))
        wall = _ring(CUP_WALL_N, wall_out, CUP_WALL_T, CUP_FLOOR - 0.002, h)
        masses = [(floor_visual, cat.mass * CUP_FLOOR_MASS_FRACTION)]
        masses += [(p, cat.mass * (1 - CUP_FLOOR_MASS_FRACTION) / len(wall)) for p in wall]
        floor_collision = Part("cylinder", (wall_out, CUP_FLOOR - INSET), (0, 0, (CUP_FLOOR + INSET) / 2))
        return masses, [floor_visual] + wall, [floor_collision] + wall + _supports(8, 0.038)
    raise ValueError(f"unknown kind {cat.kind!r}")


def _rim_outer_radius(r: float, t: float, n: int) -> float:
    """Outer-face radius of a ring of n boxes (thickness t) whose outer corners lie on radius r."""
    # corners at sqrt(r_out^2 + ((r_out - t) tan(pi/n))^2) = r; solve the quadratic in r_out.
    k = math.tan(math.pi / n)
    a = 1 + k * k
    b = -2 * t * k * k
    c = t * t * k * k - r * r
    return (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)


def sdf(cat: Category) -> str:
    masses, visuals, collisions = design(cat)
    m = sum(mass for _, mass in masses)
    com = sum(mass * np.array(p.xyz) for p, mass in masses) / m
    inertia = np.zeros((3, 3))
    for p, mass in masses:
        d = np.array(p.xyz) - com
        inertia += p.inertia(mass) + mass * (d @ d * np.eye(3) - np.outer(d, d))
    inertia[np.abs(inertia) < 1e-15] = 0.0
    colour = _v(cat.colour)
    proximity = (
        f"<drake:proximity_properties><drake:mu_dynamic>{_f(MU)}</drake:mu_dynamic>"
        f"<drake:mu_static>{_f(MU)}</drake:mu_static></drake:proximity_properties>"
    )
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- {cat.name}: generated by models/objects/generate.py from v2c_drake/labels.py; do not edit."
        f" kind {cat.kind}, height {_f(cat.height)} m, footprint radius {_f(cat.footprint_radius)} m,"
        f" mass {_f(cat.mass)} kg. Frame origin: centre of the footprint on the resting surface, z up. -->",
        '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
        f'  <model name="{cat.name}">',
        '    <link name="body">',
        "      <pose>0 0 0 0 0 0</pose>",
        "      <inertial>",
        f"        <pose>{_v(com)} 0 0 0</pose>",
        f"        <mass>{_f(m)}</mass>",
        "        <inertia>",
        f"          <ixx>{_f(inertia[0, 0])}</ixx><ixy>{_f(inertia[0, 1])}</ixy><ixz>{_f(inertia[0, 2])}</ixz>",
        f"          <iyy>{_f(inertia[1, 1])}</iyy><iyz>{_f(inertia[1, 2])}</iyz><izz>{_f(inertia[2, 2])}</izz>",
        "        </inertia>",
        "      </inertial>",
    ]
    for i, p in enumerate(visuals):
        lines.append(
            f'      <visual name="visual_{i}">{p.pose()}<geometry>{p.geometry()}</geometry>'
            f"<material><diffuse>{colour} 1</diffuse></material></visual>"
        )
    for i, p in enumerate(collisions):
        lines.append(
            f'      <collision name="collision_{i}">{p.pose()}<geometry>{p.geometry()}</geometry>'
            f"{proximity}</collision>"
        )
    lines += ["    </link>", "  </model>", "</sdf>", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    files = {HERE / f"{cat.name}.sdf": sdf(cat) for cat in CATEGORIES}
    return generated_files_main(files, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    sys.exit(main())
