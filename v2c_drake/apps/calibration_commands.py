"""`v2c calibrate`, `v2c data board` and `v2c eval calibration`: the demonstration camera's pose
from the scenario's ArUco board (v2c_drake.calibration)."""

from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np

from v2c_drake.apps.arguments import TRIAL_COUNT, output_file, seed
from v2c_drake.errors import InputError
from v2c_drake.paths import DEFAULT_SCENARIO

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
VIDEO_SUFFIXES = (".mp4", ".avi")


def _scenario_with_board(path: str, board: str | None = None):
    """The scenario at ``path``, its calibration board the one of the file ``board`` if given."""
    import dataclasses

    from v2c_drake.apps.diagrams import read_scenario
    from v2c_drake.scenario import load_board

    scenario = read_scenario(path)
    if board is not None:
        scenario = dataclasses.replace(scenario, calibration_board=load_board(board))
    if scenario.calibration_board is None:
        raise InputError(f"{path}: calibration_board: the scenario places no board to calibrate by "
                         "(add `calibration_board: {}` for the default one, or give --board FILE)")
    return scenario


def read_image(path: str) -> np.ndarray:
    """The image, or a video's first frame, at ``path`` as (H, W, 3) uint8 RGB; InputError naming
    the file for anything else."""
    import cv2

    from v2c_drake.video import read_video

    file = pathlib.Path(path)
    suffix = file.suffix.lower()
    if suffix not in IMAGE_SUFFIXES + VIDEO_SUFFIXES:
        raise InputError(f"{path}: expected an image ({', '.join(IMAGE_SUFFIXES)}) or a video "
                         f"({', '.join(VIDEO_SUFFIXES)})")
    if not file.is_file():
        raise InputError(f"{path}: no such file")
    if suffix in VIDEO_SUFFIXES:
        frames, _ = read_video(file)
        return frames[0]
    bgr = cv2.imread(str(file), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InputError(f"{path}: not a readable image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _calibrate(args: argparse.Namespace) -> None:
    from pydrake.math import RollPitchYaw

    from v2c_drake.calibration import TableView, estimate_camera_pose
    from v2c_drake.io import write_png, write_text_atomic
    from v2c_drake.planning.grasp_pose import CameraModel

    scenario = _scenario_with_board(args.scenario, args.board)
    rgb = read_image(args.image)
    camera = scenario.demo_camera
    if rgb.shape[:2] != (camera.height, camera.width):
        raise InputError(f"{args.image}: {rgb.shape[1]}x{rgb.shape[0]} pixels, but {args.scenario}'s demo_camera "
                         f"is {camera.width}x{camera.height}: calibrate an image of that camera")
    K = CameraModel.from_config(camera).K
    found = estimate_camera_pose(rgb, K, scenario.calibration_board)
    if found is None:
        raise InputError(f"{args.image}: found fewer than two markers of the calibration board "
                         f"({scenario.calibration_board.dictionary}); is the whole board in view?")
    X_PB = found.X_WC @ camera.X_BC.GetDeterministicValue().inverse()
    xyz = [round(float(v), 4) + 0.0 for v in X_PB.translation()]  # (+ 0.0: no -0.0)
    rpy = [round(float(v), 2) + 0.0 for v in np.degrees(RollPitchYaw(X_PB.rotation()).vector())]
    print(f"Found {found.markers} markers of the board (reprojection {found.rms_px:.2f} px rms). "
          f"The demo camera's pose, for {args.scenario}:")
    print(f"demo_camera:\n  X_PB:\n    base_frame: world\n    translation: {xyz}\n"
          f"    rotation: !Rpy {{deg: {rpy}}}")
    if args.rectified:
        view = TableView()
        write_png(args.rectified, view.rectify(rgb, K, found.X_WC))
        print(f"Wrote {args.rectified}: the image on the table plane as if filmed from straight above "
              f"({view.pixels_per_m:.0f} pixels a metre)")
    if args.json:
        write_text_atomic(args.json, json.dumps({"image": args.image, "markers": found.markers,
                                                 "rms_px": found.rms_px, "translation": xyz,
                                                 "rpy_deg": rpy}, indent=2) + "\n")
        print(f"Wrote {args.json}")


def _data_board(args: argparse.Namespace) -> None:
    from v2c_drake.apps.demo_data import render_board_view
    from v2c_drake.calibration import TEXTURE_PIXELS_PER_M, board_texture
    from v2c_drake.io import write_png
    from v2c_drake.scenario import board_size

    scenario = _scenario_with_board(args.scenario, args.board)
    if args.view:
        image = render_board_view(scenario)
        what = "the demo camera's view of the board on the table"
    else:
        image = board_texture(scenario.calibration_board)
        width, height = board_size(scenario.calibration_board)
        what = (f"the board to print at {width * 100:.1f} x {height * 100:.1f} cm "
                f"({1000 / TEXTURE_PIXELS_PER_M:.1f} mm a pixel)")
    write_png(args.out, image)
    print(f"Wrote {args.out}: {what}")


def _eval_calibration(args: argparse.Namespace) -> None:
    from v2c_drake.apps.calibration_eval import evaluate, format_table
    from v2c_drake.io import write_text_atomic

    scenario = _scenario_with_board(args.scenario, args.board)
    report = evaluate(scenario, args.poses, args.seed)
    print(format_table(report))
    write_text_atomic(args.json, json.dumps({"scenario": args.scenario, **report}, indent=2) + "\n")
    print(f"Wrote {args.json}")


def add_commands(data, train, evaluate, commands) -> None:
    """Adds `v2c calibrate`, `v2c data board` and `v2c eval calibration`."""
    scenario_help = f"scenario YAML whose calibration_board and demo_camera are used (default {DEFAULT_SCENARIO.name})"
    board_help = "a board YAML file (the fields of a scenario's calibration_board) in place of the scenario's"
    p = commands.add_parser("calibrate", help="the demo camera's pose from an image of the scenario's "
                                              "calibration board")
    p.add_argument("image", help="the demo camera's image (.png, .jpg) or video (.mp4, .avi: its first frame)")
    p.add_argument("--scenario", default=str(DEFAULT_SCENARIO), help=scenario_help)
    p.add_argument("--board", help=board_help)
    p.add_argument("--json", type=output_file(".json"), help="also write the pose here")
    p.add_argument("--rectified", type=output_file(".png"),
                   help="also write the image warped by the pose to the table seen from straight above")
    p.set_defaults(func=_calibrate)

    p = data.add_parser("board", help="the scenario's calibration board as an image to print, or as the "
                                      "demo camera sees it on the table (--view)")
    p.add_argument("--out", type=output_file(".png"), required=True, help="the PNG to write")
    p.add_argument("--scenario", default=str(DEFAULT_SCENARIO), help=scenario_help)
    p.add_argument("--board", help=board_help)
    p.add_argument("--view", action="store_true", help="render the demo camera's view of the board on the "
                                                       "empty table instead")
    p.set_defaults(func=_data_board)

    p = evaluate.add_parser("calibration", help="the demo camera's pose errors from the calibration board "
                                                "over the demo_camera shift's poses")
    p.add_argument("--json", type=output_file(".json"), required=True, help="the report to write")
    p.add_argument("--poses", type=TRIAL_COUNT, default=40, help="camera poses (default 40)")
    p.add_argument("--seed", type=seed, default=1000,
                   help="the poses of a demo_camera-shifted set of this seed (default 1000, the shift suite's)")
    p.add_argument("--scenario", default=str(DEFAULT_SCENARIO), help=scenario_help)
    p.add_argument("--board", help=board_help)
    p.set_defaults(func=_eval_calibration)
