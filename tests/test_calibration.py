"""Calibrating the demo camera from the scenario's ArUco board (v2c_drake.calibration): the board
rendered on the table from a known pose gives that pose back; `v2c data board`, `v2c calibrate`
and `v2c eval calibration` as a user runs them; bad boards and images are one line and exit 2; a
moved camera's clip rectified by its pose, and `v2c eval caption --rectify`."""

import dataclasses
import json

import cv2
import numpy as np
import pytest
from pydrake.math import RotationMatrix

from v2c_drake.apps import cli
from v2c_drake.apps.calibration_eval import TABLE_REGION, moved_pose
from v2c_drake.apps.demo_data import render_board_view, render_demo
from v2c_drake.calibration import Rectifier, TableView, estimate_camera_pose, table_error
from v2c_drake.planning.grasp_pose import CameraModel
from v2c_drake.scenario import CalibrationBoard
from v2c_drake.synth import demos

BOARD = "calibration_board: {markers: [5, 4], marker_length: 0.06, separation: 0.012, xy: [0.52, 0.0]}\n"


@pytest.fixture(scope="module")
def with_board(make_scenario):
    return dataclasses.replace(make_scenario(), calibration_board=CalibrationBoard())


@pytest.fixture
def scenario_file(scenario_yaml, tmp_path):
    path = tmp_path / "board.yaml"
    path.write_text(scenario_yaml() + BOARD)
    return path


def intrinsics(scenario) -> np.ndarray:
    return CameraModel.from_config(scenario.demo_camera).K


def demo_camera_pose(scenario):
    return CameraModel.from_config(scenario.demo_camera).X_WC


@pytest.mark.parametrize("moved", [None, 1, 2])
def test_the_board_gives_back_the_pose_it_was_filmed_from(with_board, moved):
    X_WC = demo_camera_pose(with_board) if moved is None else moved_pose(with_board, 1000, moved)
    found = estimate_camera_pose(render_board_view(with_board, X_WC), intrinsics(with_board),
                                 with_board.calibration_board)
    assert found.markers >= 16 and found.rms_px < 1.5  # (a marker seen very obliquely may be missed)
    angle = RotationMatrix(found.X_WC.rotation().inverse() @ X_WC.rotation()).ToAngleAxis().angle()
    assert np.degrees(angle) < 3.0
    table = table_error(X_WC, found.X_WC, intrinsics(with_board), TABLE_REGION)
    assert table.mean() < 0.004 and table.max() < 0.015  # m, on the table the demonstrations use


def test_a_moved_camera_s_image_rectified_by_its_estimated_pose_looks_as_from_the_nominal_one(with_board):
    K, view = intrinsics(with_board), TableView()
    nominal = view.rectify(render_board_view(with_board), K, demo_camera_pose(with_board))
    moved = render_board_view(with_board, moved_pose(with_board, 1000, 2))
    found = estimate_camera_pose(moved, K, with_board.calibration_board)
    rectified = view.rectify(moved, K, found.X_WC)
    seen = (rectified.sum(axis=2) > 0) & (nominal.sum(axis=2) > 0)  # both cameras see it
    difference = lambda a, b: float(np.abs(a.astype(int) - b.astype(int))[seen].mean())
    assert seen.mean() > 0.5
    assert difference(rectified, nominal) < 12 < 40 < difference(moved, nominal)  # grey levels


def test_an_image_without_the_board_finds_no_pose(with_board):
    empty = dataclasses.replace(with_board, calibration_board=CalibrationBoard(xy=[0.9, 0.45], markers=[2, 2]))
    image = render_board_view(empty)  # its board lies outside the camera's view
    assert estimate_camera_pose(image, intrinsics(with_board), with_board.calibration_board) is None


def test_a_user_prints_the_board_films_it_and_calibrates(scenario_file, tmp_path, capsys):
    assert cli.main(["data", "board", "--scenario", str(scenario_file), "--out", str(tmp_path / "print.png")]) == 0
    printed = cv2.imread(str(tmp_path / "print.png"), cv2.IMREAD_GRAYSCALE)
    assert printed.shape == (632, 776)  # 31.6 x 38.8 cm at 0.5 mm a pixel
    view = tmp_path / "view.png"
    assert cli.main(["data", "board", "--view", "--scenario", str(scenario_file), "--out", str(view)]) == 0
    capsys.readouterr()
    assert cli.main(["calibrate", str(view), "--scenario", str(scenario_file), "--json", str(tmp_path / "c.json"),
                     "--rectified", str(tmp_path / "top.png")]) == 0
    assert cv2.imread(str(tmp_path / "top.png")).shape == (240, 240, 3)
    out = capsys.readouterr().out
    assert "Found 20 markers" in out and "demo_camera:\n  X_PB:\n    base_frame: world" in out
    pose = json.loads((tmp_path / "c.json").read_text())
    assert np.allclose(pose["translation"], [0.52, 0.0, 0.95], atol=0.02)  # the test scenario's demo camera
    assert np.allclose(pose["rpy_deg"], [180.0, 0.0, -90.0], atol=1.0) or np.allclose(
        pose["rpy_deg"], [-180.0, 0.0, -90.0], atol=1.0)


def test_eval_calibration_reports_every_pose(scenario_file, tmp_path, capsys):
    out = tmp_path / "eval.json"
    assert cli.main(["eval", "calibration", "--poses", "2", "--scenario", str(scenario_file), "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["summary"]["found"] == 2 and [p["pose"] for p in report["poses"]] == [0, 1]
    assert report["summary"]["table_max_mm"]["max"] < 15
    assert "camera position, mm" in capsys.readouterr().out


@pytest.mark.parametrize("board, message", [
    ("{dictionary: DICT_9X9_50}", "calibration_board.dictionary: 'DICT_9X9_50' is not a cv2.aruco dictionary"),
    ("{markers: [8, 8]}", "calibration_board.markers: 8 x 8 markers, but DICT_4X4_50 has 50"),
    ("{markers: [3]}", "calibration_board.markers: expected [columns, rows]"),
    ("{marker_length: 0.0}", "calibration_board.marker_length: must be > 0 metres"),
    ("{xy: [1.2, 0.0]}", "calibration_board.xy: the board, 0.50 m across, does not lie on the table"),
])
def test_a_bad_board_names_its_field(scenario_yaml, tmp_path, capsys, board, message):
    path = tmp_path / "bad.yaml"
    path.write_text(scenario_yaml() + f"calibration_board: {board}\n")
    view = tmp_path / "view.png"
    cv2.imwrite(str(view), np.zeros((240, 240, 3), np.uint8))
    assert cli.main(["calibrate", str(view), "--scenario", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{path}: {message}" in err, err


def test_bad_images_are_one_line_and_exit_2(scenario_file, scenario_yaml, tmp_path, capsys):
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((240, 240, 3), 128, np.uint8))
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((100, 120, 3), np.uint8))
    (tmp_path / "notes.txt").write_text("hi")
    (tmp_path / "broken.png").write_bytes(b"not a png")
    no_board = tmp_path / "no_board.yaml"
    no_board.write_text(scenario_yaml())
    cases = [
        ([str(tmp_path / "missing.png")], "missing.png: no such file"),
        ([str(tmp_path / "notes.txt")], "notes.txt: expected an image (.png, .jpg, .jpeg) or a video"),
        ([str(tmp_path / "broken.png")], "broken.png: not a readable image"),
        ([str(small)], "small.png: 120x100 pixels, but"),
        ([str(blank)], "blank.png: found fewer than two markers of the calibration board"),
    ]
    for argv, message in cases:
        assert cli.main(["calibrate", *argv, "--scenario", str(scenario_file)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, (argv, err)
    for argv in (["calibrate", str(blank)], ["data", "board", "--out", str(tmp_path / "b.png")]):
        assert cli.main([*argv, "--scenario", str(no_board)]) == 2
        assert f"{no_board}: calibration_board: the scenario places no board" in capsys.readouterr().err
    assert not (tmp_path / "b.png").exists()


def test_a_board_file_stands_in_for_the_scenario_s(scenario_yaml, tmp_path, capsys):
    no_board = tmp_path / "no_board.yaml"
    no_board.write_text(scenario_yaml())
    board = tmp_path / "board.yaml"
    board.write_text("markers: [4, 3]\nmarker_length: 0.07\n")
    view = tmp_path / "view.png"
    assert cli.main(["data", "board", "--view", "--scenario", str(no_board), "--board", str(board),
                     "--out", str(view)]) == 0
    assert cli.main(["calibrate", str(view), "--scenario", str(no_board), "--board", str(board)]) == 0
    assert "Found 12 markers" in capsys.readouterr().out
    for text, message in (("markers: [4, 3, 2]\n", "board.markers: expected [columns, rows]"),
                          ("marker_length: wide\n", "malformed board: marker_length: expected a number"),
                          ("[1, 2]\n", "expected a mapping of CalibrationBoard fields")):
        board.write_text(text)
        assert cli.main(["calibrate", str(view), "--scenario", str(no_board), "--board", str(board)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"{board}: {message}" in err, err


def test_a_moved_clip_rectified_by_the_pose_it_was_filmed_from_looks_as_from_the_nominal_camera():
    camera = demos.demo_camera()
    moved = dataclasses.replace(demos.sample_demo(1000, 2, camera, ("demo_camera",)), num_frames=2)
    nominal = dataclasses.replace(moved, X_WC=camera.X_PB.GetDeterministicValue(), shifts=())
    X_WC = demos.filmed_from({"seed": 1000, "index": 2, "shifts": ["demo_camera"]}, camera)
    assert np.array_equal(X_WC.GetAsMatrix4(), moved.X_WC.GetAsMatrix4())
    rectify = Rectifier(CameraModel.from_config(camera).K, X_WC)
    filmed, seen_nominally = render_demo(moved, camera).frames[0], render_demo(nominal, camera).frames[0]
    difference = lambda a: float(np.abs(a.astype(int) - seen_nominally.astype(int)).mean())
    assert difference(rectify(filmed)) < difference(filmed) / 2


def test_eval_caption_rectifies_by_the_recorded_or_the_board_s_pose(tmp_path, capsys):
    from v2c_drake.apps.caption_commands import RECTIFY
    from v2c_drake.apps.caption_eval import RECTIFY as EVALUATED, clip_rectifiers
    from v2c_drake.data.demo_clips import load_split

    assert RECTIFY == EVALUATED  # the command line offers every way
    data = tmp_path / "moved"
    assert cli.main(f"data demos --out {data} --clips 2 --seed 1000 --shift demo_camera --workers 1".split()) == 0
    clips = load_split(data, "all")
    _, recorded = clip_rectifiers(data, clips, "recorded")
    _, board = clip_rectifiers(data, clips, "board")
    for clip in clips:  # the board's estimate is the recorded pose, to centimetres
        offset = board[clip.clip_id].X_WC.translation() - recorded[clip.clip_id].X_WC.translation()
        assert np.linalg.norm(offset) < 0.06
    for rectify in ("none", "recorded"):
        out = tmp_path / f"{rectify}.json"
        assert cli.main(["eval", "caption", "--data", str(data), "--split", "all", "--masker", "ground_truth",
                         "--rectify", rectify, "--json", str(out)]) == 0
        assert json.loads(out.read_text())["rectify"] == rectify
    assert (data / "features_ground_truth.pt").is_file() and (data / "features_ground_truth_recorded.pt").is_file()
    assert "rectified: recorded" in capsys.readouterr().out
