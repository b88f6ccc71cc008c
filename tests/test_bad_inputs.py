"""The bad-input promise, over every `v2c` command: one line on stderr naming the file or field
and what is allowed, exit status 2, no traceback, and nothing written.

Each case is a command line whose ``{d}`` is a folder of prepared inputs (good and bad files:
``fixture`` below); after the command the folder must hold exactly what it held before.
"""

from __future__ import annotations

import json
import pathlib
import pickle
import shutil

import cv2
import numpy as np
import pytest
import torch

from v2c_drake.apps import cli
from v2c_drake.data.iit_v2c import Clip, write_annotations
from v2c_drake.kit.checkpoints import checkpoint_path
from v2c_drake.paths import DEFAULT_SCENARIO, SHIPPED_WEIGHTS
from v2c_drake.video import write_video

GOOD = str(DEFAULT_SCENARIO)


def _replaced(text: str, old: str, new: str) -> str:
    """``text`` with ``old`` (which it must hold) replaced by ``new``."""
    assert old in text, old
    return text.replace(old, new)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, scenario_yaml) -> pathlib.Path:
    """The prepared inputs: scenarios, data sets, weights, recipes, videos, good and bad."""
    d = tmp_path_factory.mktemp("inputs")
    (d / "empty.yaml").write_text("")
    (d / "binary.yaml").write_bytes(bytes(range(256)) * 4)
    # bad scenarios: the tests' inline one (conftest.py) with one part broken
    (d / "nan_xy.yaml").write_text(scenario_yaml(objects="- {category: red_block, xy: [.nan, 0.16], yaw_deg: 20}\n"))
    (d / "inf_duration.yaml").write_text(_replaced(scenario_yaml(), "simulation_duration: 5.0",
                                                   "simulation_duration: .inf"))
    (d / "negative_seed.yaml").write_text(_replaced(scenario_yaml(), "random_seed: 0", "random_seed: -1"))
    (d / "huge_camera.yaml").write_text(_replaced(scenario_yaml(), "width: 480", "width: 20000"))
    (d / "no_robot_camera.yaml").write_text(_replaced(scenario_yaml(), "robot_camera:", "side_camera:"))
    (d / "bad_command.yaml").write_text(scenario_yaml(demonstrations=(
        "righthand stack red_block on blue_block", "lefthand juggle apple")))
    (d / "outside_model.yaml").write_text(_replaced(
        scenario_yaml(), "file: package://v2c_drake_models/station.dmd.yaml", "file: /etc/hostname"))
    (d / "no_demos.yaml").write_text(scenario_yaml(demonstrations=()))
    (d / "missing_weights.yaml").write_text(scenario_yaml(grasp_detector="!GNetGrasps {weights: nowhere.pt}"))
    (d / "bad_input_kind.yaml").write_text(scenario_yaml(grasp_detector="!GNetGrasps {input: thermal}"))
    (d / "garbage.pt").write_bytes(b"not a checkpoint")
    torch.save({"weights": torch.zeros(2)}, d / "keyless.pt")
    (d / "bad_recipe.yaml").write_text("train:\n  optimizer: {lr: fast}\n")
    (d / "unknown_recipe_key.yaml").write_text("epochs: 3\nlearning_speed: 2\n")
    (d / "not_a_video.mp4").write_bytes(b"\x00" * 100)
    write_video(d / "short.mp4", np.zeros((4, 32, 32, 3), np.uint8))
    (d / "picture.png").write_bytes(b"not a png")
    # a GNet data set whose only image record is truncated, and one with a key missing
    for name, record in (("truncated_set", '{"index": 0, "seed": 0, "spl'),
                         ("keyless_set", json.dumps({"index": 0, "seed": 0, "split": "test"}))):
        (d / name).mkdir()
        (d / name / "000000.json").write_text(record)
    (d / "demos_without_splits").mkdir()
    (d / "unknown_shift.yaml").write_text(scenario_yaml() + "shifts: [camera, weather]\n")
    (d / "shifted_gnet").mkdir()
    (d / "shifted_gnet" / "000000.json").write_text(json.dumps({"index": 0, "seed": 0, "shifts": ["noise"]}))
    (d / "shifted_demos" / "clips").mkdir(parents=True)
    (d / "shifted_demos" / "clips" / "demo_00000.json").write_text(json.dumps({"shifts": ["hand"]}))
    (d / "a_file").write_text("x")
    report = {"trials": 6, "successes": 6, "success_rate": 1.0, "per_category": {},
              "failures_by_reason": {}, "failures": []}
    (d / "whole.json").write_text(json.dumps(report))
    (d / "shard0.json").write_text(json.dumps({**report, "shard": "0/2"}))
    # hostile model paths: out of the package by `..` and by an absolute part
    for name, url in (("dotdot_model", "package://v2c_drake_models/../../../../../etc/passwd"),
                      ("absolute_model", "package://v2c_drake_models//etc/passwd")):
        (d / f"{name}.yaml").write_text(_replaced(
            scenario_yaml(), "file: package://v2c_drake_models/station.dmd.yaml", f"file: {url}"))
    # what a person may mistype in a scenario
    (d / "words_for_number.yaml").write_text(_replaced(scenario_yaml(), "simulation_duration: 5.0",
                                                       "simulation_duration: five"))
    (d / "words_in_xy.yaml").write_text(scenario_yaml(objects="- {category: red_block, xy: [a, b]}\n"))
    (d / "objects_as_text.yaml").write_text(_replaced(scenario_yaml(), "objects:\n", "objects: lots\nunused:\n"))
    (d / "demos_as_number.yaml").write_text(scenario_yaml(demonstrations=()).replace(
        "demonstrations: []", "demonstrations: 3"))
    (d / "missing_gpu.yaml").write_text(scenario_yaml(grasp_detector="!GNetGrasps {device: 'cuda:7'}"))
    (d / "huge_time_step.yaml").write_text(scenario_yaml() + "plant_config: {time_step: 10}\n")
    pickle.dump({"weights": [1, 2]}, (d / "raw.pickle.pt").open("wb"), protocol=4)
    (d / "raw_weights.yaml").write_text(scenario_yaml(grasp_detector=f"!GNetGrasps {{weights: {d}/raw.pickle.pt}}"))
    (d / "picture_as_video.yaml").write_text(_replaced(
        scenario_yaml(), "- command: righthand stack red_block on blue_block",
        "- {command: righthand stack red_block on blue_block, video: d/picture.png}"))  # from the test's folder
    write_video(d / "clip.mp4", np.zeros((30, 32, 32, 3), np.uint8))  # as many frames as CNet samples
    png = (d / "trunc.png")
    ok, data = cv2.imencode(".png", np.full((40, 40, 3), 128, np.uint8))
    png.write_bytes(data.tobytes()[:60])  # a PNG cut short: libpng's own line would come first
    checkpoint_path(d / "resumed.pt").write_bytes(b"PK\x03\x04 cut short")
    # a GNet set whose only image lacks its PNGs, and one holding PNGs without their record
    record = {"index": 0, "seed": 0, "split": "test", "width": 8, "height": 6, "camera": {}, "objects": []}
    for name in ("pngless_set", "orphan_set"):
        (d / name).mkdir()
        (d / name / "000000.json").write_text(json.dumps(record))
    for kind, image in (("rgb", np.zeros((6, 8, 3), np.uint8)), ("depth", np.zeros((6, 8), np.uint16)),
                        ("class", np.zeros((6, 8), np.uint8)), ("instance", np.zeros((6, 8), np.uint16))):
        cv2.imwrite(str(d / "orphan_set" / f"000000_{kind}.png"), image)
    cv2.imwrite(str(d / "orphan_set" / "000001_rgb.png"), np.zeros((6, 8, 3), np.uint8))
    # demonstration sets: a clip whose video is broken, and a clip annotated without its record
    for name, clips in (("broken_demos", ["demo_00000"]), ("recordless_demos", ["demo_00000", "demo_00001"])):
        (d / name / "clips").mkdir(parents=True)
        for split in ("train", "val"):
            (d / name / f"{split}.txt").write_text("")
        write_annotations(d / name / "test.txt", [Clip(c, 0, 29, "lefthand wait") for c in clips])
        (d / name / "clips" / "demo_00000.json").write_text(json.dumps({"clip_id": "demo_00000", "num_frames": 30}))
        for which in ("first", "last"):
            cv2.imwrite(str(d / name / "clips" / f"demo_00000_{which}.png"), np.zeros((32, 32), np.uint8))
        write_video(d / name / "clips" / "demo_00000.mp4", np.zeros((30, 32, 32, 3), np.uint8))
    (d / "broken_demos" / "clips" / "demo_00000.mp4").write_bytes(b"\x00" * 100)
    return d


CASES = {
    # v2c run
    "run: missing scenario": ("run {d}/none.yaml", "none.yaml: no such scenario file"),
    "run: empty scenario": ("run {d}/empty.yaml", "empty.yaml: the scenario is empty"),
    "run: binary scenario": ("run {d}/binary.yaml", "binary.yaml: not a text file"),
    "run: NaN position": ("run {d}/nan_xy.yaml", "objects[0].xy[0]: must be a finite number"),
    "run: infinite duration": ("run {d}/inf_duration.yaml", "simulation_duration: must be a finite"),
    "run: negative seed": ("run {d}/negative_seed.yaml", "random_seed: must be >= 0"),
    "run: huge camera": ("run {d}/huge_camera.yaml", "cameras.robot_camera.width: must be 1 to 2048"),
    "run: no robot camera": ("run {d}/no_robot_camera.yaml", "cameras.robot_camera: missing"),
    "run: bad second command": ("run {d}/bad_command.yaml", "demonstrations[1].command"),
    "run: model outside packages": ("run {d}/outside_model.yaml", "is outside the model packages"),
    "run: no demonstrations": ("run {d}/no_demos.yaml", "demonstrations: the scenario has none"),
    "run: missing GNet weights": ("run {d}/missing_weights.yaml", "nowhere.pt"),
    "run: bad GNet input": ("run {d}/bad_input_kind.yaml", "grasp_detector.input: 'thermal'"),
    "run: json is a folder": ("run " + GOOD + " --json {d}", "is a folder"),
    "run: json suffix": ("run " + GOOD + " --json {d}/r.txt", "expected a .json file"),
    "run: html suffix": ("run " + GOOD + " --html {d}/r.png", "expected a .html file"),
    "run: sheet suffix": ("run " + GOOD + " --sheet {d}/s.jpg", "expected a .png file"),
    "run: json in a file": ("run " + GOOD + " --json {d}/a_file/r.json", "is not a folder"),
    # v2c simulate
    "simulate: zero duration": ("simulate " + GOOD + " --duration 0", "--duration: expected a finite"),
    "simulate: infinite duration": ("simulate " + GOOD + " --duration inf", "--duration: expected a finite"),
    "simulate: NaN duration": ("simulate " + GOOD + " --duration nan", "--duration: expected a finite"),
    "simulate: words for duration": ("simulate " + GOOD + " --duration long", "--duration: expected a number"),
    "simulate: video suffix": ("simulate " + GOOD + " --video {d}/v.gif", "expected a .mp4 or .avi file"),
    "simulate: html is a folder": ("simulate " + GOOD + " --html {d}", "is a folder"),
    "simulate: NaN scenario": ("simulate {d}/nan_xy.yaml --html {d}/r.html", "objects[0].xy[0]"),
    # v2c diagram
    "diagram: png": ("diagram " + GOOD + " --out {d}/d.png", "expected a .svg or .dot file"),
    "diagram: missing scenario": ("diagram {d}/none.yaml --out {d}/d.dot", "no such scenario file"),
    "diagram: no out": ("diagram " + GOOD, "--out"),
    # v2c bench
    "bench: unknown metric": ("bench --only fastness", "--only: unknown metric 'fastness'"),
    "bench: json suffix": ("bench --json {d}/b.csv", "expected a .json file"),
    # v2c data gnet / demos
    "data gnet: zero images": ("data gnet --out {d}/set --images 0", "--images: expected an integer >= 1"),
    "data gnet: negative seed": ("data gnet --out {d}/set --images 2 --seed -4", "--seed: expected a seed >= 0"),
    "data gnet: bad shard": ("data gnet --out {d}/set --images 2 --shard 3/2", "--shard '3/2'"),
    "data gnet: words for shard": ("data gnet --out {d}/set --images 2 --shard half", "--shard 'half'"),
    "data gnet: zero workers": ("data gnet --out {d}/set --images 2 --workers 0", "--workers: expected an integer >= 1"),
    "data gnet: out is a file": ("data gnet --out {d}/a_file --images 2", "is a file; give a folder"),
    "data demos: zero clips": ("data demos --out {d}/demos --clips 0", "--clips: expected an integer >= 1"),
    "data demos: negative seed": ("data demos --out {d}/demos --clips 2 --seed -1", "--seed: expected a seed"),
    "data demos: bad shard": ("data demos --out {d}/demos --clips 2 --shard 1/0", "--shard '1/0'"),
    "data verify: not a folder": ("data verify {d}/a_file", "a_file: no such data set folder"),
    "data verify: not a data set": ("data verify {d}/demos_without_splits/..", "neither a GNet set"),
    # v2c train gnet / encoder / cnet
    "train gnet: no data": ("train gnet --data {d}/none --out {d}/g.pt", "none: no such data directory"),
    "train gnet: truncated record": ("train gnet --data {d}/truncated_set --out {d}/g.pt", "000000.json: not a readable image record"),
    "train gnet: record without a key": ("train gnet --data {d}/keyless_set --out {d}/g.pt", "000000.json: the image record has no 'width'"),
    "train gnet: unknown device": ("train gnet --data {d}/keyless_set --out {d}/g.pt --device gpu", "--device: expected one of auto, cpu, cuda, cuda:N"),
    "train detector: unknown device": ("train detector --detector hybrid --data {d}/keyless_set --out {d}/h.pt --device tpu", "--device: expected one of auto, cpu, cuda, cuda:N"),
    "train gnet: bad recipe value": ("train gnet --config {d}/bad_recipe.yaml --data {d}/keyless_set --out {d}/g.pt", "bad_recipe.yaml: train.optimizer.lr"),
    "train gnet: missing recipe": ("train gnet --config {d}/none.yaml --data {d}/keyless_set --out {d}/g.pt", "none.yaml"),
    "train gnet: zero epochs": ("train gnet --data {d}/keyless_set --epochs 0", "--epochs: expected an integer >= 1"),
    "train gnet: negative classifier epochs": ("train gnet --data {d}/keyless_set --classifier-epochs -1", "--classifier-epochs: expected an integer >= 0"),
    "train gnet: bad input": ("train gnet --data {d}/keyless_set --input depth", "--input: invalid choice"),
    "train gnet: bad arch": ("train gnet --data {d}/keyless_set --arch vgg", "--arch: invalid choice: 'vgg'"),
    "train gnet: bad optimizer": ("train gnet --data {d}/keyless_set --optimizer rmsprop", "--optimizer: invalid choice: 'rmsprop'"),
    "train gnet: out suffix": ("train gnet --data {d}/keyless_set --out {d}/g.onnx", "expected a .pt file"),
    "train gnet: bad init": ("train gnet --data {d}/keyless_set --out {d}/g.pt --init {d}/garbage.pt", "000000.json"),
    "train encoder: no data": ("train encoder --data {d}/none --out {d}/e.pt", "none: no such data set folder"),
    "train encoder: no splits": ("train encoder --data {d}/demos_without_splits --out {d}/e.pt", "train.txt"),
    "train encoder: unknown recipe key": ("train encoder --config {d}/unknown_recipe_key.yaml --data {d}/none --out {d}/e.pt", "learning_speed"),
    "train encoder: bad masker": ("train encoder --data {d}/none --masker auto", "--masker: invalid choice: 'auto'"),
    "train cnet: bad model": ("train cnet --data {d}/none --model lstm", "--model: invalid choice"),
    "train cnet: zero epochs": ("train cnet --data {d}/none --epochs 0", "--epochs: expected an integer >= 1"),
    "train cnet: no data": ("train cnet --data {d}/none --out {d}/c.pt", "none: no such data set folder"),
    "train detector: unknown detector": ("train detector --detector magic --data {d}/none --out {d}/x.pt", "--detector: invalid choice: 'magic'"),
    "train detector: no data": ("train detector --detector hybrid --data {d}/none --out {d}/x.pt", "none: no such data directory"),
    "train detector: truncated record": ("train detector --detector grconvnet --data {d}/truncated_set --out {d}/x.pt", "000000.json: not a readable image record"),
    "train detector: bad recipe value": ("train detector --detector multimodal --config {d}/bad_recipe.yaml --data {d}/none --out {d}/x.pt", "bad_recipe.yaml: train.optimizer.lr"),
    "train detector: unknown recipe key": ("train detector --detector multiobject --config {d}/unknown_recipe_key.yaml --data {d}/none --out {d}/x.pt", "epochs: unknown field"),
    "train detector: out suffix": ("train detector --detector hybrid --data {d}/none --out {d}/x.onnx", "expected a .pt file"),
    "train detector: zero epochs": ("train detector --detector hybrid --data {d}/none --out {d}/x.pt --epochs 0", "--epochs: expected an integer >= 1"),
    # v2c eval gnet / grasp / detector / caption / tasks
    "eval gnet: no data": ("eval gnet --data {d}/none --json {d}/e.json", "none: no such data directory"),
    "eval gnet: truncated record": ("eval gnet --data {d}/truncated_set --json {d}/e.json", "not a readable image record"),
    "eval gnet: garbage weights": ("eval gnet --data {d}/keyless_set --weights {d}/garbage.pt --json {d}/e.json", "the image record has no"),
    "eval gnet: bad split": ("eval gnet --data {d}/keyless_set --split val2 --json {d}/e.json", "--split: invalid choice"),
    "eval gnet: json suffix": ("eval gnet --data {d}/keyless_set --json {d}/e.yaml", "expected a .json file"),
    "eval grasp: zero trials": ("eval grasp --trials 0 --json {d}/g.json", "--trials: expected an integer >= 1"),
    "eval grasp: negative seed": ("eval grasp --seed -2 --json {d}/g.json", "--seed: expected a seed >= 0"),
    "eval grasp: bad perception": ("eval grasp --perception magic --json {d}/g.json", "--perception: invalid choice"),
    "eval grasp: missing weights": ("eval grasp --perception gnet --weights {d}/none.pt --json {d}/g.json", "none.pt"),
    "eval grasp: garbage weights": ("eval grasp --perception gnet --weights {d}/garbage.pt --trials 1 --json {d}/g.json", "garbage.pt: not a readable GNet weights file"),
    "eval grasp: bad shard": ("eval grasp --shard 2/2 --json {d}/g.json", "--shard '2/2'"),
    "eval grasp: html is a file": ("eval grasp --html {d}/a_file --json {d}/g.json", "is a file; give a folder"),
    "eval grasp: missing detector weights": ("eval grasp --perception grconvnet --weights {d}/none.pt --json {d}/g.json", "--perception grconvnet: no GR-ConvNet weights at"),
    "eval grasp: garbage detector weights": ("eval grasp --perception hybrid --weights {d}/garbage.pt --json {d}/g.json", "garbage.pt: not a readable Hybrid Grasp weights file"),
    "eval grasp: GNet weights for a detector": ("eval grasp --perception multiobject --weights " + str(SHIPPED_WEIGHTS["gnet_rgbd"]) + " --json {d}/g.json", "its config is not a Multi-Object Grasp's"),
    "eval detector: unknown detector": ("eval detector --detector magic --data {d}/none --json {d}/e.json", "--detector: invalid choice: 'magic'"),
    "eval detector: missing weights": ("eval detector --detector grconvnet --data {d}/none --weights {d}/none.pt --json {d}/e.json", "none.pt: no GR-ConvNet weights there; train one with `v2c train detector"),
    "eval detector: garbage weights": ("eval detector --detector multimodal --data {d}/none --weights {d}/garbage.pt --json {d}/e.json", "garbage.pt: not a readable Multi-Modal Grasp weights file"),
    "eval detector: no data": ("eval detector --detector gnet --data {d}/none --json {d}/e.json", "none: no such data directory"),
    "eval detector: bad split": ("eval detector --detector hybrid --data {d}/none --split val2 --json {d}/e.json", "--split: invalid choice"),
    "eval detector: json suffix": ("eval detector --detector hybrid --data {d}/none --json {d}/e.csv", "expected a .json file"),
    "eval caption: no data": ("eval caption --data {d}/none --json {d}/c.json", "none: no such data set folder"),
    "eval caption: no splits": ("eval caption --data {d}/demos_without_splits", "test.txt: no such annotation file"),
    "eval caption: bad split": ("eval caption --data {d}/none --split val2", "--split: invalid choice"),
    "eval tasks: zero tasks": ("eval tasks --tasks 0", "--tasks: expected an integer >= 1"),
    "eval tasks: bad captioner": ("eval tasks --captioner gpt", "--captioner: invalid choice"),
    "eval tasks: json suffix": ("eval tasks --json {d}/t.txt", "expected a .json file"),
    "eval tasks: bad shard": ("eval tasks --shard 0/0", "--shard '0/0'"),
    "eval shifts: unknown shift": ("eval shifts --json {d}/s.json --shift camera,weather", "--shift: unknown shift 'weather'; allowed: camera"),
    "eval shifts: zero clips": ("eval shifts --json {d}/s.json --clips 0", "--clips: expected an integer >= 1"),
    "eval shifts: zero grasp trials": ("eval shifts --json {d}/s.json --grasp-trials 0", "--grasp-trials: expected an integer >= 1"),
    "eval shifts: zero images": ("eval shifts --json {d}/s.json --images 0", "--images: expected an integer >= 1"),
    "eval shifts: json suffix": ("eval shifts --json {d}/s.txt", "expected a .json file"),
    "eval shifts: bad shard": ("eval shifts --json {d}/s.json --shard 3/2", "--shard '3/2'"),
    "eval grasp: shift not reaching the trials": ("eval grasp --shift hand --json {d}/g.json", "'hand' does not change the grasp trials"),
    "eval tasks: unknown shift": ("eval tasks --shift rain", "--shift: unknown shift 'rain'"),
    "data gnet: shift not reaching images": ("data gnet --out {d}/g --images 1 --shift speed", "'speed' does not change GNet's images"),
    "data gnet: resume under other shifts": ("data gnet --out {d}/shifted_gnet --images 1", "holds a set rendered with shifts noise"),
    "data demos: repeated shift": ("data demos --out {d}/o --clips 1 --shift hand,hand", "'hand' is named twice"),
    "train gnet: shifted set": ("train gnet --data {d}/shifted_gnet", "a held-out shifted set (noise)"),
    "train cnet: shifted set": ("train cnet --data {d}/shifted_demos", "a held-out shifted set (hand)"),
    "run: unknown shift": ("run {d}/unknown_shift.yaml", "shifts[1]: unknown shift 'weather'"),
    "eval merge: not a report": ("eval merge --out {d}/m.json {d}/a_file", "a_file: not a readable shard report"),
    "eval merge: not a shard": ("eval merge --out {d}/m.json {d}/whole.json", "whole.json: not the report of a shard"),
    "eval merge: a shard missing": ("eval merge --out {d}/m.json {d}/shard0.json", "shard 1/2 is missing"),
    # v2c detect / caption
    "detect: missing image": ("detect {d}/none.png --out {d}/o.png", "none.png: not a readable image"),
    "detect: not an image": ("detect {d}/picture.png --out {d}/o.png", "picture.png: not a readable image"),
    "detect: out suffix": ("detect " + GOOD + " --out {d}/o.jpg", "expected a .png file"),
    "detect: garbage weights": ("detect " + GOOD + " --out {d}/o.png --weights {d}/garbage.pt", "garbage.pt: not a readable GNet weights file"),
    "detect: NaN scenario": ("detect {d}/nan_xy.yaml --out {d}/o.png", "objects[0].xy[0]"),
    "caption: missing video": ("caption {d}/none.mp4", "none.mp4: no such video file"),
    "caption: not a video": ("caption {d}/not_a_video.mp4", "not_a_video.mp4"),
    "caption: garbage weights": ("caption {d}/clip.mp4 --weights {d}/garbage.pt", "garbage.pt"),
    "caption: key-less weights": ("caption {d}/clip.mp4 --weights {d}/keyless.pt", "keyless.pt"),
    "caption: ground truth without masks": ("caption {d}/clip.mp4 --masker ground_truth", "clip_first.png"),
    # v2c reproduce
    "reproduce: unknown step": ("reproduce --quick --out {d}/r --stop-after lunch", "--stop-after 'lunch'"),
    "reproduce: out is a file": ("reproduce --out {d}/a_file", "is a file; give a folder"),
    # outputs that cannot be written, found before the work (a virtual file system, a long name)
    "simulate: html under /proc": ("simulate " + GOOD + " --html /proc/x.html", "/proc/x.html: cannot create a file there"),
    "simulate: video under /proc": ("simulate " + GOOD + " --video /proc/x.mp4", "/proc/x.mp4: cannot create a file there"),
    "run: json under /proc": ("run " + GOOD + " --json /proc/x.json", "/proc/x.json: cannot create a file there"),
    "run: json name of 5,000 characters": ("run " + GOOD + " --json {d}/" + "n" * 5000 + ".json", "characters): cannot create a file there (File name too long)"),
    "detect: out under /proc": ("detect " + GOOD + " --out /proc/x.png", "/proc/x.png: cannot create a file there"),
    "eval grasp: json under /proc": ("eval grasp --json /proc/x.json", "/proc/x.json: cannot create a file there"),
    "diagram: out under /proc": ("diagram " + GOOD + " --out /proc/x.svg", "/proc/x.svg: cannot create a file there"),
    "data gnet: out under /proc": ("data gnet --out /proc/x --images 1", "/proc/x: cannot create a file there"),
    "eval gnet: json under /proc": ("eval gnet --data {d}/keyless_set --json /proc/x.json", "/proc/x.json: cannot create a file there"),
    "train gnet: out under /proc": ("train gnet --data {d}/keyless_set --out /proc/x.pt", "/proc/x.pt: cannot create a file there"),
    # model files outside the package, however spelled
    "run: model path with ..": ("run {d}/dotdot_model.yaml", "leads outside the package 'v2c_drake_models' (to /etc/passwd)"),
    "run: absolute model path in a package": ("run {d}/absolute_model.yaml", "leads outside the package 'v2c_drake_models' (to /etc/passwd)"),
    # blocks of one's own in the trials; the standard library is no perception factory
    "eval tasks: standard-library perception": ("eval tasks --perception os:makedirs", "'os:makedirs' is in Python's standard library"),
    "eval grasp: perception that cannot be imported": ("eval grasp --perception no_such_pkg:make --json {d}/g.json", "cannot import 'no_such_pkg'"),
    # counts past their limits; workers past what the machine can run
    "eval grasp: a trillion trials": ("eval grasp --trials 1000000000000 --json {d}/g.json", "--trials: expected at most 100,000"),
    "data gnet: a trillion images": ("data gnet --out {d}/set --images 1000000000000 --workers 1", "--images: expected at most 1,000,000"),
    "data demos: a million clips": ("data demos --out {d}/demos --clips 1000000", "--clips: expected at most 100,000"),
    "eval tasks: a million tasks": ("eval tasks --tasks 1000000", "--tasks: expected at most 100,000"),
    "data demos: a thousand workers": ("data demos --out {d}/demos --clips 2 --workers 1000", "--workers 1000: at most"),
    # found before the work, not after it
    "train gnet: a checkpoint cut short": ("train gnet --data {d}/keyless_set --out {d}/resumed.pt", "resumed.pt.ckpt: unreadable training checkpoint"),
    "eval gnet: an image without its PNGs": ("eval gnet --data {d}/pngless_set --json {d}/e.json", "000000_rgb.png: missing (and 3 more problems"),
    "eval gnet: PNGs without their record": ("eval gnet --data {d}/orphan_set --json {d}/e.json", "000001.json: missing (image 1 is incomplete"),
    "eval detector: PNGs without their record": ("eval detector --detector gnet --data {d}/orphan_set --json {d}/e.json", "000001.json: missing"),
    "eval caption: a broken video": ("eval caption --data {d}/broken_demos --json {d}/c.json", "demo_00000.mp4: 0 frames decoded, the record says 30"),
    "eval caption: a clip without its record": ("eval caption --data {d}/recordless_demos --json {d}/c.json", "demo_00001.json: missing (the clip is annotated"),
    "run: a raw pickle for weights": ("run {d}/raw_weights.yaml", "raw.pickle.pt: not a readable GNet weights file"),
    "run: a picture for a video": ("run {d}/picture_as_video.yaml", "demonstrations[0].video: d/picture.png: not a video file"),
    "caption: a picture": ("caption {d}/picture.png", "picture.png: not a video file; expected an .mp4 or .avi file"),
    "caption: fewer frames than CNet samples": ("caption {d}/short.mp4", "short.mp4: a video of 4 frames; a demonstration needs at least 30"),
    "run: a ten-second time step": ("run {d}/huge_time_step.yaml", "plant_config.time_step: must be"),
    # messages that name the field
    "run: words for a number": ("run {d}/words_for_number.yaml", "simulation_duration: expected a number, got 'five'"),
    "run: words in xy": ("run {d}/words_in_xy.yaml", "objects[0].xy[0]: expected a number, got 'a'"),
    "run: objects as text": ("run {d}/objects_as_text.yaml", "objects: expected a list, got 'lots'"),
    "run: demonstrations as a number": ("run {d}/demos_as_number.yaml", "demonstrations: expected a list, got 3"),
    "run: a GPU this machine lacks": ("run {d}/missing_gpu.yaml", "grasp_detector.device: device 'cuda:7'"),
    "eval grasp: a negative shard": ("eval grasp --shard -1/2 --json {d}/g.json", "i/n: run only the trials whose index % n == i (a value starting with '-' is given as --shard=VALUE)"),
    "eval grasp: a negative shard given whole": ("eval grasp --shard=-1/2 --json {d}/g.json", "part i of the work cut into n parts"),
    "detect: a PNG cut short": ("detect {d}/trunc.png --out {d}/o.png", "trunc.png: not a readable image"),
    "caption: a video that is no video": ("caption {d}/not_a_video.mp4", "not_a_video.mp4: not a readable video"),
    # no such command or flag
    "unknown command": ("fly", "invalid choice: 'fly'"),
    "unknown flag": ("eval grasp --speed 3 --json {d}/g.json", "unrecognized arguments: --speed 3"),
}


def _listing(folder: pathlib.Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_size for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_bad_input_is_one_line_exit_2_and_nothing_written(case, inputs, tmp_path, monkeypatch, capfd):
    command, expected = CASES[case]
    d = tmp_path / "d"
    shutil.copytree(inputs, d)
    monkeypatch.chdir(tmp_path)  # default outputs (out/...) would land here
    before = _listing(tmp_path)
    assert cli.main(command.format(d=d).split()) == 2
    err = capfd.readouterr().err  # file descriptor 2: the C libraries' lines too
    assert err.count("\n") == 1 and err.startswith("v2c"), err
    assert expected.format(d=d) in err, err
    assert _listing(tmp_path) == before, "the command wrote files"


def test_the_corpus_covers_every_command():
    commands = {case.split(":")[0] for case in CASES if ":" in case}
    assert commands == {"run", "simulate", "diagram", "bench", "data gnet", "data demos", "data verify",
                        "train gnet", "train encoder", "train cnet", "train detector", "eval gnet", "eval grasp",
                        "eval detector",
                        "eval caption", "eval tasks", "eval merge", "eval shifts", "detect", "caption", "reproduce"}
    assert len(CASES) >= 60
