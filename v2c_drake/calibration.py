"""Calibrating the demonstration camera from an ArUco board on the table (`v2c calibrate`).

A scenario's ``calibration_board`` (``scenario.CalibrationBoard``) is an OpenCV grid board lying
flat on the table top. ``estimate_camera_pose`` finds its markers in an image of the demo camera
(``cv2.aruco.ArucoDetector``), matches their corners to the board's (``GridBoard.matchImagePoints``)
and solves for the board's pose in the camera frame (``cv2.solvePnP``, the camera's intrinsics
known); the board's pose in the world is known, so the camera's is X_WC = X_WO X_CO^-1.

Frames: O is OpenCV's board frame, at the top-left corner of the marker grid as the board's
image shows it, x along its columns, y down its rows, z into the table; B is the board's centre
on the table top, x along its columns, z up. The texture ``board_texture`` is laid on the table
with its image columns along B's x and its rows along -y.

Pixels: OpenCV puts the centre of pixel (0, 0) at (0, 0), Drake's camera intrinsics (and this
project's ``planning.grasp_pose``) at (0.5, 0.5): the detected corners are moved by half a pixel
into Drake's convention before the pose is solved (measured on rendered boards: the corners sit
-0.50 px from where Drake's intrinsics project them, in both axes, over six camera poses).
"""

from __future__ import annotations

import dataclasses
import pathlib

import cv2
import numpy as np
from pydrake.geometry import Box, GeometryInstance, PerceptionProperties, Rgba
from pydrake.math import RigidTransform, RotationMatrix

from v2c_drake.scenario import CalibrationBoard, board_size

TEXTURE_PIXELS_PER_M = 2000  # the board's texture: 0.5 mm a pixel, far finer than any camera sees it


def grid_board(board: CalibrationBoard) -> cv2.aruco.GridBoard:
    """OpenCV's board of ``board``."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.dictionary))
    return cv2.aruco.GridBoard(tuple(board.markers), board.marker_length, board.separation, dictionary)


def board_texture(board: CalibrationBoard) -> np.ndarray:
    """The board as a printable image, uint8 (H, W) grey, ``TEXTURE_PIXELS_PER_M`` pixels a metre,
    its white margin included (``board_size``)."""
    width, height = board_size(board)
    margin = round(board.margin * TEXTURE_PIXELS_PER_M)
    inner = (round(width * TEXTURE_PIXELS_PER_M) - 2 * margin, round(height * TEXTURE_PIXELS_PER_M) - 2 * margin)
    grid = grid_board(board).generateImage(inner, marginSize=0, borderBits=1)
    return cv2.copyMakeBorder(grid, margin, margin, margin, margin, cv2.BORDER_CONSTANT, value=255)


def X_WB(board: CalibrationBoard, table_z: float = 0.0) -> RigidTransform:
    """The board's centre frame B on the table top (``table_z``, m) in the world."""
    return RigidTransform(RotationMatrix.MakeZRotation(np.radians(board.yaw_deg)),
                          [board.xy[0], board.xy[1], table_z])


def X_WO(board: CalibrationBoard, table_z: float = 0.0) -> RigidTransform:
    """OpenCV's board frame O (module docstring) in the world."""
    width, height = board_size(board)
    corner_B = [-(width / 2 - board.margin), height / 2 - board.margin, BOARD_THICKNESS]
    return X_WB(board, table_z) @ RigidTransform(RotationMatrix.MakeXRotation(np.pi), corner_B)


BOARD_THICKNESS = 0.001  # m: printed on card, lying on the table top


def add_board(plant, board: CalibrationBoard, folder: pathlib.Path, table_z: float = 0.0) -> None:
    """Registers ``board`` as perception geometry of ``plant``'s world body: a card
    ``BOARD_THICKNESS`` thick on the table top, its top face textured by ``board_texture``
    (written as ``folder``/board.png)."""
    path = folder / "board.png"
    cv2.imwrite(str(path), board_texture(board))
    width, height = board_size(board)
    X_WCard = X_WB(board, table_z) @ RigidTransform([0.0, 0.0, BOARD_THICKNESS / 2])
    instance = GeometryInstance(X_WCard, Box(width, height, BOARD_THICKNESS), "calibration_board")
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", Rgba(1, 1, 1, 1))
    perception.AddProperty("phong", "diffuse_map", str(path))
    instance.set_perception_properties(perception)
    plant.RegisterVisualGeometry(plant.world_body(), instance)


@dataclasses.dataclass(frozen=True)
class Calibration:
    """A camera pose estimated from a board: ``X_WC`` (the optical frame: +z forward, +x right,
    +y down), the ``markers`` found, and the corners' ``rms_px`` reprojection error (pixels)."""

    X_WC: RigidTransform
    markers: int
    rms_px: float


def estimate_camera_pose(rgb: np.ndarray, K: np.ndarray, board: CalibrationBoard,
                         table_z: float = 0.0) -> Calibration | None:
    """The camera pose from an image ``rgb`` (H, W, 3 uint8) of ``board`` taken by a camera of
    intrinsic matrix ``K`` (3 x 3, Drake's pixel convention); None when fewer than two of its
    markers are found (too few corners to trust a pose)."""
    grid = grid_board(board)
    parameters = cv2.aruco.DetectorParameters()
    corners, ids, _ = cv2.aruco.ArucoDetector(grid.getDictionary(), parameters).detectMarkers(
        cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
    if ids is None or len(ids) < 2:
        return None
    p_O, uv = grid.matchImagePoints(corners, ids)
    if p_O is None or len(p_O) < 8:
        return None
    uv = uv + 0.5  # OpenCV's pixel centres -> Drake's (module docstring)
    ok, rvec, tvec = cv2.solvePnP(p_O, uv, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        return None
    projected, _ = cv2.projectPoints(p_O, rvec, tvec, K, None)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - uv.reshape(-1, 2)) ** 2, axis=1))))
    X_CO = RigidTransform(RotationMatrix(cv2.Rodrigues(rvec)[0]), tvec.ravel())
    return Calibration(X_WO(board, table_z) @ X_CO.inverse(), int(len(ids)), rms)


def table_error(X_WC: RigidTransform, X_WC_estimate: RigidTransform, K: np.ndarray,
                region: tuple[tuple[float, float], tuple[float, float]], table_z: float = 0.0) -> np.ndarray:
    """How far (m) each point of a 10 x 10 grid over ``region`` ((x min, x max), (y min, y max),
    m) of the table top lands from itself when its pixel in the camera at ``X_WC`` is traced back
    to the table by the camera at ``X_WC_estimate``: the error in table metres of an image
    rectified with the estimated pose."""
    xs, ys = np.meshgrid(np.linspace(*region[0], 10), np.linspace(*region[1], 10))
    p_W = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, table_z)])  # (3, N)
    p_C = X_WC.inverse().multiply(p_W)
    pixels = K @ (p_C / p_C[2])  # (3, N): u, v, 1
    rays_W = X_WC_estimate.rotation().matrix() @ (np.linalg.inv(K) @ pixels)
    origin = X_WC_estimate.translation()[:, None]
    back = origin + rays_W * ((table_z - origin[2]) / rays_W[2])
    return np.linalg.norm(back[:2] - p_W[:2], axis=0)


@dataclasses.dataclass(frozen=True)
class TableView:
    """A canonical view of the table top, as a camera straight above it would film it whatever
    the real camera's pose: ``size`` pixels a side at ``pixels_per_m``, centred on ``centre``
    (x, y, m, world frame), image right along world -y and image down along world -x (the
    station's demo camera's own orientation). The default is the station's demo camera's view:
    0.88 m square at (0.52, 0), 240 pixels."""

    centre: tuple[float, float] = (0.52, 0.0)
    size: int = 240
    pixels_per_m: float = 240 / 0.88

    def homography(self, K: np.ndarray, X_WC: RigidTransform, table_z: float = 0.0) -> np.ndarray:
        """The 3 x 3 map from this view's pixels to the pixels of the camera (intrinsics ``K``,
        Drake's convention, at ``X_WC``), both in OpenCV's pixel convention (centres at
        integers): a table point's pixel here -> its pixel in the camera's image."""
        half = self.size / 2 / self.pixels_per_m
        x_max, y_max, step = self.centre[0] + half, self.centre[1] + half, 1 / self.pixels_per_m
        # table point (x, y, table_z, 1) of this view's pixel (u, v, 1), its centre at (u + 0.5) / ppm
        M = np.array([[0.0, -step, x_max - step / 2], [-step, 0.0, y_max - step / 2],
                      [0.0, 0.0, table_z], [0.0, 0.0, 1.0]])
        X_CW = X_WC.inverse().GetAsMatrix4()[:3]  # (3, 4)
        to_opencv = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])
        return to_opencv @ K @ X_CW @ M

    def rectify(self, image: np.ndarray, K: np.ndarray, X_WC: RigidTransform, table_z: float = 0.0,
                labels: bool = False) -> np.ndarray:
        """``image`` (H, W[, 3]) of the camera at ``X_WC`` (intrinsics ``K``) warped to this view:
        (size, size[, 3]). Exact for the table plane; what stands on it leans away from where the
        camera stood. Colour is interpolated and what lies outside the camera's image takes the
        nearest edge's colour (black there reads as an object); with ``labels`` (an instance or
        class image) values are taken from the nearest pixel and 0 outside."""
        flags = (cv2.INTER_NEAREST if labels else cv2.INTER_LINEAR) | cv2.WARP_INVERSE_MAP
        border = cv2.BORDER_CONSTANT if labels else cv2.BORDER_REPLICATE
        return cv2.warpPerspective(image, self.homography(K, X_WC, table_z), (self.size, self.size), flags=flags,
                                   borderMode=border)


@dataclasses.dataclass(frozen=True)
class Rectifier:
    """Warps the images of one camera (intrinsics ``K``, 3 x 3, at its calibrated pose ``X_WC``)
    to ``view``: a clip's frames and object masks before anything learned sees them."""

    K: np.ndarray
    X_WC: RigidTransform
    view: TableView = TableView()

    def __call__(self, image: np.ndarray, labels: bool = False) -> np.ndarray:
        return self.view.rectify(image, self.K, self.X_WC, labels=labels)

    def key(self) -> str:
        """The pose and intrinsics as text, rounded to 0.1 mm and 1e-5: what a feature cache of
        rectified clips depends on."""
        return ",".join(f"{v:.5f}" for v in (*self.X_WC.GetAsMatrix4()[:3].ravel(), *self.K.ravel()))
