"""From a grasp rectangle in the robot camera's image and its depth image to a gripper pose.

Frames: W is the world (origin on the table top at the robot's base, +z up; the table top is
z = 0); C is the camera's optical frame as Drake defines it (+z along the view, +x to the image's
right, +y down the image); G is the gripper's ``tcp`` frame (between the pads, +z along the
fingers, the fingers closing along +-y). Pixel coordinates follow ``v2c_drake.gnet.grasp``: u is
the column and v the row, origin at the top-left pixel's centre, which is also the convention of
Drake's principal point. Depth images hold the distance along C's +z in metres; pixels without a
return (NaN, inf or 0) are ignored.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraConfig

from v2c_drake.gnet.grasp import Grasp
from v2c_drake.planning.gripper import FINGERTIP_BELOW_TCP, MAX_OPENING

# Keep the fingertips this far above the table when grasping (m).
FINGERTIP_CLEARANCE = 0.008
# Added to the rectangle's short side when opening the jaws for a grasp (m).
OPENING_MARGIN = 0.025
# Pixels this far above the table (m) belong to an object, the rest to the table.
OBJECT_MIN_HEIGHT = 0.004
# The object's top: this percentile of the heights of its pixels (robust to a few outliers).
TOP_PERCENTILE = 90.0


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """A pinhole camera: image size (pixels), focal lengths and principal point (pixels), and
    the optical frame's pose in the world, X_WC."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    X_WC: RigidTransform

    @classmethod
    def from_config(cls, config: CameraConfig) -> CameraModel:
        """The colour camera of a Drake CameraConfig whose X_PB is given in the world frame."""
        if config.X_PB.base_frame not in ("world", "", None):
            raise ValueError(f"camera {config.name!r}: X_PB must be given in the world frame, "
                             f"not {config.X_PB.base_frame!r}")
        X_WB = config.X_PB.GetDeterministicValue()
        X_BC = config.X_BC.GetDeterministicValue()
        cx, cy = config.principal_point()
        return cls(width=config.width, height=config.height, fx=config.focal_x(),
                   fy=config.focal_y(), cx=float(cx), cy=float(cy), X_WC=X_WB @ X_BC)

    @property
    def K(self) -> np.ndarray:
        """The 3 x 3 intrinsic matrix (pixels; the centre of pixel (0, 0) at (0.5, 0.5), as in
        Drake's camera intrinsics)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def pixel_to_world(u: float, v: float, depth_m: float, camera: CameraModel) -> np.ndarray:
    """p_W (m) of the point seen at pixel (u, v) (column, row) at depth ``depth_m`` along C's z."""
    p_C = np.array([(u - camera.cx) * depth_m / camera.fx, (v - camera.cy) * depth_m / camera.fy,
                    depth_m])
    return camera.X_WC @ p_C


def world_to_pixel(p_W: np.ndarray, camera: CameraModel) -> tuple[float, float, float]:
    """(u, v, depth): the pixel (column, row) where the world point ``p_W`` (m) is seen and its
    depth along C's z (m; <= 0 behind the camera), the inverse of ``pixel_to_world``."""
    p_C = camera.X_WC.inverse() @ np.asarray(p_W, dtype=float)
    return (float(camera.fx * p_C[0] / p_C[2] + camera.cx), float(camera.fy * p_C[1] / p_C[2] + camera.cy),
            float(p_C[2]))


def depth_for_height(u: float, v: float, z_W: float, camera: CameraModel) -> float:
    """The depth along C's z (m) at which the ray through pixel (u, v) meets the plane z = z_W."""
    ray_W = camera.X_WC.rotation() @ np.array([(u - camera.cx) / camera.fx,
                                               (v - camera.cy) / camera.fy, 1.0])
    if abs(ray_W[2]) < 1e-9:
        raise ValueError(f"the ray through pixel ({u:.1f}, {v:.1f}) is parallel to the table")
    return float((z_W - camera.X_WC.translation()[2]) / ray_W[2])


def heights_in_rectangle(grasp: Grasp, depth_image: np.ndarray, camera: CameraModel) -> np.ndarray:
    """Heights above the table (m) of the valid depth pixels inside the grasp's rectangle."""
    depth = np.asarray(depth_image, dtype=np.float64).reshape(camera.height, camera.width)
    half_w, half_h = grasp.width / 2, grasp.height / 2
    reach = math.hypot(half_w, half_h)
    u0 = max(0, int(math.floor(grasp.x - reach)))
    u1 = min(camera.width, int(math.ceil(grasp.x + reach)) + 1)
    v0 = max(0, int(math.floor(grasp.y - reach)))
    v1 = min(camera.height, int(math.ceil(grasp.y + reach)) + 1)
    if u0 >= u1 or v0 >= v1:
        return np.zeros(0)
    uu, vv = np.meshgrid(np.arange(u0, u1, dtype=np.float64), np.arange(v0, v1, dtype=np.float64))
    c, s = math.cos(grasp.theta), math.sin(grasp.theta)
    along = (uu - grasp.x) * c + (vv - grasp.y) * s
    across = -(uu - grasp.x) * s + (vv - grasp.y) * c
    d = depth[v0:v1, u0:u1]
    inside = (np.abs(along) <= half_w + 0.5) & (np.abs(across) <= half_h + 0.5)
    valid = inside & np.isfinite(d) & (d > 0)
    if not valid.any():
        return np.zeros(0)
    u, v, d = uu[valid], vv[valid], d[valid]
    p_C = np.stack([(u - camera.cx) * d / camera.fx, (v - camera.cy) * d / camera.fy, d])
    return (camera.X_WC.rotation().matrix() @ p_C)[2] + camera.X_WC.translation()[2]


def object_top_height(grasp: Grasp, depth_image: np.ndarray, camera: CameraModel) -> float | None:
    """Height (m) of the top of the object under a grasp rectangle above the table (z = 0):
    the ``TOP_PERCENTILE`` of the heights of its pixels; None when no valid pixel rises above
    the table."""
    heights = heights_in_rectangle(grasp, depth_image, camera)
    heights = heights[heights > OBJECT_MIN_HEIGHT]
    if heights.size == 0:
        return None
    return float(np.percentile(heights, TOP_PERCENTILE))


def object_centre(grasp: Grasp, top_z: float, camera: CameraModel) -> np.ndarray:
    """The centre (x, y) in the world (m) of the object whose silhouette the rectangle bounds and
    whose top is ``top_z`` above the table: the rectangle's centre seen at half that height.

    A silhouette is the whole object's projection, from its top (seen nearer, so farther from
    the image centre) to its foot on the table, so the ray through its centre crosses the
    object's vertical axis at about half its height. Seen at the top's depth instead, the
    centre is pulled towards the point below the camera by about offset * (height / 2) /
    depth: 8 mm for a 10 cm pear 18 cm off the camera's axis, enough to push it aside when the
    first jaw reaches it, so that it hangs tilted and topples when placed.
    """
    depth = depth_for_height(grasp.x, grasp.y, top_z / 2, camera)
    return pixel_to_world(grasp.x, grasp.y, depth, camera)[:2].copy()


def image_direction_in_world(angle: float, camera: CameraModel) -> np.ndarray:
    """The horizontal world unit vector (3,) of image direction ``angle`` (radians from +u
    towards +v), for a camera looking down at the table."""
    d_W = camera.X_WC.rotation() @ np.array([math.cos(angle), math.sin(angle), 0.0])
    d_W[2] = 0.0
    norm = np.linalg.norm(d_W)
    if norm < 1e-9:
        raise ValueError("the camera looks along the table; image directions have no horizontal part")
    return d_W / norm


def top_down_rotation(closing_W: np.ndarray) -> RotationMatrix:
    """R_WG of a gripper pointing straight down (G's z = -W's z) closing along ``closing_W``."""
    y = np.asarray(closing_W, dtype=float)
    z = np.array([0.0, 0.0, -1.0])
    x = np.cross(y, z)
    return RotationMatrix(np.column_stack([x, y, z]))


def grasp_height(top_z: float) -> float:
    """The tcp's height (m) for grasping an object whose top is at ``top_z`` on the table: at
    half its height (where blocks and fruits are widest) but with the fingertips clear of the
    table, and no higher than keeps the pads on the object and the housing above its top."""
    lowest = FINGERTIP_BELOW_TCP + FINGERTIP_CLEARANCE
    highest = top_z - 0.015
    return max(lowest, min(top_z / 2, highest))


@dataclasses.dataclass(frozen=True)
class GraspPose:
    """A top-down grasp in the world: X_WG, the tcp's pose to close the fingers at (m, world);
    ``opening_m``, the jaw opening to approach with; ``top_z``, the object's top above the
    table; ``width_m``, the object's extent across the jaws (the rectangle's short side)."""

    X_WG: RigidTransform
    opening_m: float
    top_z: float
    width_m: float


def grasp_to_pose(grasp: Grasp, depth_image: np.ndarray, camera: CameraModel,
                  max_opening: float = MAX_OPENING, margin: float = OPENING_MARGIN) -> GraspPose:
    """The top-down gripper pose that grasps the object under ``grasp``.

    The object's top comes from the depth image (see ``object_top_height``), its centre from
    ``object_centre``; the fingers close across the rectangle's short side, whose length in
    metres (at the top's depth) plus ``margin`` is the opening, capped at ``max_opening``.
    Raises ValueError when the rectangle has no depth above the table.
    """
    top_z = object_top_height(grasp, depth_image, camera)
    if top_z is None:
        raise ValueError(f"no valid depth above the table inside the {grasp.label or 'grasp'} "
                         f"rectangle at pixel ({grasp.x:.0f}, {grasp.y:.0f})")
    depth_top = depth_for_height(grasp.x, grasp.y, top_z, camera)
    closing = grasp.closing_angle
    half = grasp.opening_px / 2
    ends = [pixel_to_world(grasp.x + sign * half * math.cos(closing),
                           grasp.y + sign * half * math.sin(closing), depth_top, camera)
            for sign in (-1.0, 1.0)]
    width_m = float(np.linalg.norm(ends[1] - ends[0]))
    closing_W = image_direction_in_world(closing, camera)
    p_WG = np.array([*object_centre(grasp, top_z, camera), grasp_height(top_z)])
    return GraspPose(X_WG=RigidTransform(top_down_rotation(closing_W), p_WG),
                     opening_m=min(width_m + margin, max_opening), top_z=top_z, width_m=width_m)


def surface_point(grasp: Grasp, depth_image: np.ndarray,
                  camera: CameraModel) -> tuple[np.ndarray, float]:
    """The centre (x, y) of the object under ``grasp`` in the world (m, ``object_centre``) and
    its top's height, as a target to place something on or into. Raises ValueError without
    valid depth."""
    top_z = object_top_height(grasp, depth_image, camera)
    if top_z is None:
        raise ValueError(f"no valid depth above the table inside the {grasp.label or 'target'} "
                         f"rectangle at pixel ({grasp.x:.0f}, {grasp.y:.0f})")
    return object_centre(grasp, top_z, camera), top_z
