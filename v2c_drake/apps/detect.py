"""`v2c detect`: GNet's rectangles and labels drawn on a scenario's robot camera view or an image."""

from __future__ import annotations

import pathlib

import cv2
import numpy as np

from systems.station import make_station, ur5_default_state
from v2c_drake.apps.diagrams import read_scenario
from v2c_drake.errors import InputError
from v2c_drake.gnet.draw import draw_grasps
from v2c_drake.gnet.grasp import Grasp
from v2c_drake.gnet.model import GNet
from v2c_drake.io import native_stderr_silenced, write_png
from v2c_drake.kit.devices import cpu_interface, resolve_device


def robot_camera_images(scenario_path: str) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's robot camera view at time 0: rgb HxWx3 uint8, depth HxW float32 metres."""
    station = make_station(read_scenario(scenario_path))
    context = station.CreateDefaultContext()
    station.GetInputPort("ur5.desired_state").FixValue(context, ur5_default_state(station))
    station.GetInputPort("gripper.opening").FixValue(context, [0.0])
    rgb = station.GetOutputPort("robot_camera.color_image").Eval(context).data[:, :, :3]
    depth = station.GetOutputPort("robot_camera.depth_image").Eval(context).data[:, :, 0]
    return np.ascontiguousarray(rgb), np.array(depth, np.float32)


def read_rgbd(path: str | pathlib.Path) -> tuple[np.ndarray, np.ndarray | None]:
    """An RGB PNG and, when present, its depth PNG (16-bit mm; NAME_depth.png beside NAME.png,
    or NNNNNN_depth.png beside a data set's NNNNNN_rgb.png) as metres; depth None if absent."""
    path = pathlib.Path(path)
    with native_stderr_silenced():  # a broken PNG: libpng's own line, then ours
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InputError(f"{path}: not a readable image (give a scenario .yaml or an RGB .png)")
    base = path.stem[: -len("_rgb")] if path.stem.endswith("_rgb") else path.stem
    depth_path = path.with_name(f"{base}_depth.png")
    depth = None
    if depth_path.is_file():
        with native_stderr_silenced():
            raw = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.shape != bgr.shape[:2]:
            raise InputError(f"{depth_path}: not a 16-bit depth PNG of the image's size")
        depth = raw.astype(np.float32) / 1000.0
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth


def detect_and_draw(source: str, out: str | pathlib.Path, weights: str | pathlib.Path,
                    device: str = "cpu") -> list[Grasp]:
    """Runs GNet (on ``device``, ``kit.devices.resolve_device``'s names) on a scenario's robot
    camera view (``source`` a .yaml) or on an image (a .png, with its depth if present) and
    writes the drawing to ``out`` (PNG). Returns the grasps."""
    out = pathlib.Path(out)
    model = GNet.load(weights).to(resolve_device(device))
    if source.endswith((".yaml", ".yml")):
        rgb, depth = robot_camera_images(source)
    else:
        rgb, depth = read_rgbd(source)
    if model.config.input == "rgbd" and depth is None:
        raise InputError(f"{source}: GNet-RGBD needs a depth image beside it (NAME_depth.png); "
                         "or use --input rgb")
    with cpu_interface(model.segnet, model.classifier):
        grasps = model.detect(rgb, depth).grasps
    write_png(out, draw_grasps(rgb, grasps))
    return grasps
