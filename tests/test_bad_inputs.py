"""The bad-input promise, over every `v2c` command: one line on stderr naming the file or field
and what is allowed, exit status 2, no traceback, and nothing written.

Each case is a command line whose ``{d}`` is a folder of prepared inputs (good and bad files:
``fixture`` below); after the command the folder must hold exactly what it held before.
"""

from __future__ import annotations

import json
import pathlib
import shutil

import numpy as np
import pytest
import torch

from v2c_drake.apps import cli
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
    "caption: garbage weights": ("caption {d}/short.mp4 --weights {d}/garbage.pt", "garbage.pt"),
    "caption: key-less weights": ("caption {d}/short.mp4 --weights {d}/keyless.pt", "keyless.pt"),
    "caption: ground truth without masks": ("caption {d}/short.mp4 --masker ground_truth", "short_first.png"),
    # v2c reproduce
    "reproduce: unknown step": ("reproduce --quick --out {d}/r --stop-after lunch", "--stop-after 'lunch'"),
    "reproduce: out is a file": ("reproduce --out {d}/a_file", "is a file; give a folder"),
    # no such command or flag
    "unknown command": ("fly", "invalid choice: 'fly'"),
    "unknown flag": ("eval grasp --speed 3 --json {d}/g.json", "unrecognized arguments: --speed 3"),
}


def _listing(folder: pathlib.Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_size for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_bad_input_is_one_line_exit_2_and_nothing_written(case, inputs, tmp_path, monkeypatch, capsys):
    command, expected = CASES[case]
    d = tmp_path / "d"
    shutil.copytree(inputs, d)
    monkeypatch.chdir(tmp_path)  # default outputs (out/...) would land here
    before = _listing(tmp_path)
    assert cli.main(command.format(d=d).split()) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("v2c"), err
    assert expected in err, err
    assert _listing(tmp_path) == before, "the command wrote files"


def test_the_corpus_covers_every_command():
    commands = {case.split(":")[0] for case in CASES if ":" in case}
    assert commands == {"run", "simulate", "diagram", "bench", "data gnet", "data demos", "data verify",
                        "train gnet", "train encoder", "train cnet", "train detector", "eval gnet", "eval grasp",
                        "eval detector",
                        "eval caption", "eval tasks", "eval merge", "eval shifts", "detect", "caption", "reproduce"}
    assert len(CASES) >= 60
