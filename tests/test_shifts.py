"""The held-out shifts (v2c_drake.shifts): each changes what it names and nothing else, training
never draws a held-out value, shifted sets are recorded and refused by training, and
`v2c eval shifts` writes its report and resumes."""

from __future__ import annotations

import copy
import dataclasses
import json
import math

import numpy as np
import pytest
import torch
from pydrake.math import RollPitchYaw

from v2c_drake import shifts as S
from v2c_drake.apps import cli, demo_data, gnet_data, shift_eval
from v2c_drake.apps.diagrams import read_scenario
from v2c_drake.errors import InputError
from v2c_drake.cnet.maskers import ROBOT_IMAGE, dataset_scale
from v2c_drake.gnet.augment import blur_draws, colour_gains, held_out_table_colours, repaint_draws
from v2c_drake.gnet.model import GNetConfig
from v2c_drake.planning.grasp_pose import CameraModel, depth_for_height, pixel_to_world, world_to_pixel
from v2c_drake.scenario import load_scenario_text, resolve_placements
from v2c_drake.synth import demos, gnet_scenes
from v2c_drake.synth.hand import skin_tone, training_glove

T = S.TRAINING
DRAWS = 2000


def _camera_offsets(rng, shift):
    """(max |horizontal translation component| m, |z| m, max |roll or pitch| deg) of draws."""
    out = []
    for _ in range(200):
        X = S.moved_camera(rng, gnet_scenes.RigidTransform(), shift)
        rpy = np.degrees(RollPitchYaw(X.rotation()).vector())
        out.append((np.abs(X.translation()[:2]).max(), abs(X.translation()[2]), np.abs(rpy[:2]).max()))
    return np.array(out)


@pytest.mark.parametrize("T", list(S.DEMO_RANGES.values()), ids=list(S.DEMO_RANGES))
def test_training_never_draws_a_held_out_value(T):
    rng = np.random.default_rng(0)
    # camera: the held-out move leaves the training jitter box on some axis, every draw
    robot = _camera_offsets(rng, S.CameraShift())
    assert (robot[:, 0] > T.robot_camera_jitter_m).all() and (robot[:, 2] > T.robot_camera_jitter_deg).all()
    demo = _camera_offsets(rng, S.DemoCameraShift())
    assert (demo[:, 0] > T.demo_camera_jitter_m).all() and (demo[:, 1] > T.demo_camera_jitter_m).all()
    assert (demo[:, 2] > T.demo_camera_jitter_deg).all()
    # lighting: intensity factors outside both training ranges (as factors of their middles),
    # colours far below the training minimum, elevations below any training light's
    factors = np.array([S.intensity_factor(rng) for _ in range(DRAWS)])
    for low, high in (T.gnet_headlight_intensity, T.demo_light_intensity):
        middle = (low + high) / 2
        assert not ((factors * middle >= low) & (factors * middle <= high)).any()
    lighting = S.LightingShift()
    assert max(min(c) for c in lighting.colours) < min(T.gnet_light_colour_min, 1 - T.demo_light_tint)
    # GNet's relighting (gnet.augment.colour_gains): the headlight times its brightness stays
    # inside the held-out gap; a colour balance keeps every channel far above the coloured lights'
    headlight = T.gnet_headlight_intensity
    middle = sum(headlight) / 2
    assert headlight[0] * T.gnet_brightness[0] > lighting.dim[1] * middle
    assert headlight[1] * T.gnet_brightness[1] < lighting.bright[0] * middle
    balance = T.gnet_colour_balance
    assert T.gnet_light_colour_min * (1 - balance) / (1 + balance) > max(min(c) for c in lighting.colours)
    gains = colour_gains(DRAWS, torch.Generator().manual_seed(0))
    assert gains.min() >= T.gnet_brightness[0] * (1 - balance) and gains.max() <= T.gnet_brightness[1] * (1 + balance)
    n = rng.normal(0, T.gnet_world_light_slope_sigma, (DRAWS, 2))
    gnet_elevation = np.degrees(np.arctan2(1.0, np.hypot(n[:, 0], n[:, 1])))
    demo_elevation = math.degrees(math.atan2(1.0, math.hypot(T.demo_light_slope, T.demo_light_slope)))
    assert gnet_elevation.min() > lighting.elevation_deg[1] and demo_elevation > lighting.elevation_deg[1]
    # table, scale, clutter, noise, speed: outside the ranges as written
    assert not set(S.TableShift().textures) & set(T.table_textures)
    repainted = repaint_draws(DRAWS, torch.Generator().manual_seed(0)).colours.reshape(-1, 3)
    distance = (repainted[:, None] - held_out_table_colours()[None]).abs().amax(-1).amin(-1)
    assert distance.min() >= T.gnet_repaint_colour_margin
    assert all(not T.object_scale[0] <= f <= T.object_scale[1] for f in S.ScaleShift().factors)
    assert S.ClutterShift().objects[0] > T.objects_per_image[1]
    noise = S.NoiseShift()
    assert noise.rgb_noise_sigma[0] > T.rgb_noise_sigma[1] and noise.band_dropout > T.depth_band_dropout
    assert noise.extra_holes[0] > T.depth_holes[1] and noise.depth_sigma_factor > 1
    assert noise.motion_blur_px[0] > T.demo_motion_blur_px[1]
    # GNet's smear (gnet.augment.blur), at the network's resolution, on a demonstration frame
    # GNet-RGB masks: frame pixels = network pixels x camera / network size / dataset_scale
    smear = blur_draws(DRAWS, torch.Generator().manual_seed(0)).length.max()
    frame_px = smear * ROBOT_IMAGE[0] / GNetConfig().resolution[0] / dataset_scale()
    assert smear <= T.gnet_motion_blur_px[1] and frame_px < noise.motion_blur_px[0]
    durations = rng.uniform(*T.demo_duration_s, DRAWS)
    for factor in S.SpeedShift().factors:
        assert not ((durations * factor >= T.demo_duration_s[0]) & (durations * factor <= T.demo_duration_s[1])).any()
    # hand: every held-out glove far from every training skin tone and training glove
    skins = np.array([skin_tone(rng)[:3] for _ in range(DRAWS)])
    training_gloves = np.array([training_glove(rng)[:3] for _ in range(DRAWS)])
    gloves = np.array(S.HandShift().colours)
    assert np.linalg.norm(skins[:, None] - gloves[None], axis=2).min() > 0.25
    assert np.linalg.norm(training_gloves[:, None] - gloves[None], axis=2).min() >= T.glove_margin
    assert np.ptp(training_gloves, axis=0).min() > 0.9  # any other colour: the gloves span the cube


@pytest.fixture(scope="module")
def small_camera():
    camera = copy.deepcopy(gnet_scenes.robot_camera_config())
    camera.width, camera.height = 160, 120
    return camera


def _render(small_camera, names=()):
    batch = gnet_data.SceneBatch(gnet_scenes.batch_rng(0, 0), small_camera,
                                   shifted=S.shift_streams(0, names, 0, 0))
    return batch, batch.render(gnet_scenes.image_rng(0, 1), S.shift_streams(0, names, 1, 1))


@pytest.fixture(scope="module")
def nominal(small_camera):
    return _render(small_camera)


SAME = {  # what each GNet shift leaves alone: objects, camera pose, depth, labels
    "camera": ("objects",),
    "lighting": ("objects", "X_WC", "depth", "instances"),
    "table": ("objects", "X_WC", "depth", "instances"),
    "noise": ("objects", "X_WC", "instances"),
}


@pytest.mark.parametrize("name", list(SAME))
def test_each_gnet_shift_changes_what_it_names_and_nothing_else(name, small_camera, nominal):
    _, base = nominal
    _, shifted = _render(small_camera, (name,))
    same = SAME[name]
    assert (shifted.objects == base.objects) == ("objects" in same)
    if "X_WC" in same:
        assert np.array_equal(shifted.X_WC.GetAsMatrix4(), base.X_WC.GetAsMatrix4())
    else:
        assert not np.allclose(shifted.X_WC.GetAsMatrix4(), base.X_WC.GetAsMatrix4())
    for image in ("depth", "instances"):
        if image in same:
            assert np.array_equal(getattr(shifted, image), getattr(base, image)), image
    assert not np.array_equal(shifted.rgb, base.rgb)
    if name == "noise":
        assert (shifted.depth == 0).sum() > (base.depth == 0).sum()


def test_clutter_adds_to_the_nominal_arrangement_and_scale_resizes(small_camera, nominal):
    batch, base = nominal
    _, cluttered = _render(small_camera, ("clutter",))
    low, high = S.ClutterShift().objects
    assert cluttered.objects[:len(base.objects)] == base.objects
    assert low <= len(cluttered.objects) <= high
    assert np.array_equal(cluttered.X_WC.GetAsMatrix4(), base.X_WC.GetAsMatrix4())
    scaled, _ = _render(small_camera, ("scale",))
    assert scaled.pool.categories == batch.pool.categories and set(scaled.pool.scales) <= set(S.ScaleShift().factors)


def test_the_moved_demo_camera_turns_back_to_the_table_it_filmed():
    """demo_camera's oblique view still films the workspace: the table point at the nominal
    image centre stays in the moved camera's image (a random tilt axis loses it often)."""
    camera = CameraModel.from_config(demos.demo_camera())
    X_WB = camera.X_WC
    p_WCentre = pixel_to_world(camera.cx, camera.cy, depth_for_height(camera.cx, camera.cy, 0.0, camera), camera)
    rng = np.random.default_rng(0)
    for _ in range(200):
        X_WC = S.moved_camera(rng, X_WB, S.DemoCameraShift())
        tilt = np.degrees(np.arccos(np.clip(X_WC.rotation().matrix()[:, 2] @ X_WB.rotation().matrix()[:, 2], -1, 1)))
        assert 10.0 - 1e-6 <= tilt <= 20.0 + 1e-6
        u, v, depth = world_to_pixel(p_WCentre, dataclasses.replace(camera, X_WC=X_WC))
        assert depth > 0 and 0.15 * camera.width < u < 0.85 * camera.width and 0.15 * camera.height < v < 0.85 * camera.height


def test_each_demo_shift_changes_what_it_names_and_nothing_else():
    camera = demos.demo_camera()
    base = demos.sample_demo(0, 3, camera)
    changed = {"speed": "num_frames", "demo_camera": "X_WC", "lighting": "lights", "hand": "skin_rgba"}
    for name, field in changed.items():
        spec = demos.sample_demo(0, 3, camera, (name,))
        for f in ("command", "placements", "moved", "target", "num_frames", "skin_rgba", "lights",
                  "place_offset", "place_yaw", "hover", "table_seed", "blur"):
            a, b = getattr(spec, f), getattr(base, f)
            assert (a == b) == (f != field), (name, f)
        assert spec.shifts == (name,)
    both = demos.sample_demo(0, 3, camera, ("hand", "speed"))  # combined: each draws what it draws alone
    assert both.skin_rgba == demos.sample_demo(0, 3, camera, ("hand",)).skin_rgba
    assert both.num_frames == demos.sample_demo(0, 3, camera, ("speed",)).num_frames


# the wide demonstration ranges (`v2c data demos --ranges wide`): every look the generator can draw
WIDE = S.WIDE_DEMOS


SKINS = np.array([skin_tone(np.random.default_rng(i))[:3] for i in range(DRAWS)])


def _gloved(spec) -> bool:
    """Whether a clip's hand is far from every training skin tone (a glove)."""
    return np.linalg.norm(SKINS - spec.skin_rgba[:3], axis=1).min() > 0.1


def test_the_station_s_demonstrations_draw_no_glove_training_table_or_blur():
    camera = demos.demo_camera()
    specs = [demos.sample_demo(0, i, camera) for i in range(100)]
    assert not any(_gloved(s) or s.table_seed is not None or s.blur is not None for s in specs)


def test_the_wide_ranges_draw_every_variation_inside_its_range_and_the_rest_unchanged():
    camera = demos.demo_camera()
    station = [demos.sample_demo(0, i, camera) for i in range(400)]
    specs = [demos.sample_demo(0, i, camera, ranges="wide") for i in range(400)]
    for s, w in zip(station, specs):  # the same scene, command, timing and hand motion
        assert (s.command, s.placements, s.moved, s.target, s.num_frames, s.place_offset, s.hover) == \
            (w.command, w.placements, w.moved, w.target, w.num_frames, w.place_offset, w.hover)
        assert len(s.lights) == len(w.lights) and (s.ranges, w.ranges) == ("station", "wide")
    assert 0.4 < np.mean([_gloved(s) for s in specs]) < 0.6  # glove_probability 0.5
    assert 0.5 < np.mean([s.table_seed is not None for s in specs]) < 0.7  # 0.6
    blurs = [s.blur for s in specs if s.blur is not None]
    assert 0.4 < len(blurs) / len(specs) < 0.6  # 0.5
    assert {length for length, _ in blurs} == set(range(WIDE.demo_motion_blur_px[0], WIDE.demo_motion_blur_px[1] + 1))
    X_WB = camera.X_PB.GetDeterministicValue()
    offsets = np.array([s.X_WC.translation() - X_WB.translation() for s in specs])
    assert np.abs(offsets).max() <= WIDE.demo_camera_jitter_m and np.abs(offsets).max() > 0.8 * WIDE.demo_camera_jitter_m
    slopes = np.array([np.abs(d[:2]) / -d[2] for s in specs for d, _, _ in s.lights])
    assert slopes.max() <= WIDE.demo_light_slope and slopes.max() > 0.9 * WIDE.demo_light_slope
    intensities = np.array([i for s in specs for _, i, _ in s.lights])
    low, high = WIDE.demo_light_intensity
    assert intensities.min() >= low and intensities.max() <= high and np.ptp(intensities) > 0.9 * (high - low)


def test_demo_training_table_and_blur_change_the_pixels_not_the_masks():
    camera = copy.deepcopy(demos.demo_camera())
    camera.width = camera.height = 48
    spec = demos.dataclasses.replace(demos.sample_demo(0, 3, camera), num_frames=4, table_seed=None, blur=None)
    base = demo_data.render_demo(spec, camera)
    for change in ({"table_seed": 5}, {"blur": (3, 30.0)}):
        varied = demo_data.render_demo(demos.dataclasses.replace(spec, **change), camera)
        assert np.array_equal(base.first_instances, varied.first_instances), change
        assert np.array_equal(base.last_instances, varied.last_instances), change
        assert not np.array_equal(base.frames, varied.frames), change


def test_demo_renderer_shifts_change_the_pixels_not_the_masks():
    camera = copy.deepcopy(demos.demo_camera())
    camera.width = camera.height = 48
    spec = demos.sample_demo(0, 3, camera)
    spec = demos.dataclasses.replace(spec, num_frames=4)
    base = demo_data.render_demo(spec, camera)
    shifted = demo_data.render_demo(demos.dataclasses.replace(spec, shifts=("table", "noise")), camera)
    assert np.array_equal(base.first_instances, shifted.first_instances)
    assert np.array_equal(base.last_instances, shifted.last_instances)
    assert not np.array_equal(base.frames, shifted.frames)


def test_scenario_shifts_move_the_robot_camera_light_it_and_add_clutter(make_scenario, scenario_yaml):
    base = make_scenario()
    X = lambda s: s.cameras["robot_camera"].X_PB.GetDeterministicValue().GetAsMatrix4()
    moved = S.shifted_scenario(base, ("camera",))
    assert moved.objects == base.objects and not np.allclose(X(moved), X(base))
    assert np.allclose(X(base), X(make_scenario()))  # the base is left alone
    lit = S.shifted_scenario(base, ("lighting",))
    assert np.array_equal(X(lit), X(base)) and len(lit.cameras["robot_camera"].renderer_class.lights) == 2
    cluttered = S.shifted_scenario(base, ("clutter",))
    placements = resolve_placements(cluttered)
    assert placements[:len(base.objects)] == resolve_placements(base)
    assert S.ClutterShift().objects[0] <= len(placements) <= S.ClutterShift().objects[1]



def test_a_scenario_file_s_shifts_are_checked_and_applied_as_it_runs(scenario_yaml, tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(scenario_yaml() + "shifts: [clutter, camera]\n")
    written = load_scenario_text(path.read_text())  # the schema reads the names only
    assert written.shifts == ["clutter", "camera"] and written.objects == load_scenario_text(scenario_yaml()).objects
    running = read_scenario(path)
    shifted = S.shifted_scenario(dataclasses.replace(written, shifts=[]), ("camera", "clutter"))
    assert running.shifts == shifted.shifts == ["camera", "clutter"]  # in SHIFTS order
    assert running.objects == shifted.objects and len(running.objects) > len(written.objects)
    X = lambda s: s.cameras["robot_camera"].X_PB.GetDeterministicValue().GetAsMatrix4()
    assert np.array_equal(X(running), X(shifted)) and not np.array_equal(X(running), X(written))
    for bad, message in (("[weather]", "shifts[0]: unknown shift 'weather'; allowed: camera"),
                         ("[camera, table]", "shifts[1]: 'table' does not change the imitation trials")):
        path.write_text(scenario_yaml() + f"shifts: {bad}\n")
        with pytest.raises(InputError, match=f"{path}: " + message.replace("[", r"\[").replace("]", r"\]")):
            read_scenario(path)


def test_a_shifted_set_records_its_shifts_and_training_refuses_it(tmp_path, capsys):
    gnet_data.generate_dataset(tmp_path / "g", 1, seed=3, progress=False, shifts=("noise",))
    assert json.loads((tmp_path / "g" / "000000.json").read_text())["shifts"] == ["noise"]
    with pytest.raises(InputError, match="holds a set rendered with shifts noise"):
        gnet_data.generate_dataset(tmp_path / "g", 2, seed=3, progress=False)
    (tmp_path / "d" / "clips").mkdir(parents=True)
    (tmp_path / "d" / "clips" / "demo_00000.json").write_text(json.dumps({"shifts": ["hand"]}))
    for command in (f"train gnet --data {tmp_path}/g", f"train cnet --data {tmp_path}/d",
                    f"train detector --detector hybrid --data {tmp_path}/g --out {tmp_path}/h.pt",
                    f"train encoder --data {tmp_path}/d", "data gnet --out x --images 1 --shift hand",
                    "eval tasks --shift scale", "eval shifts --json s.json --shift nowhere"):
        assert cli.main(command.split()) == 2, command
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and ("shift" in err), err


def test_eval_shifts_writes_its_report_and_resumes(tmp_path, monkeypatch, capsys):
    calls = []
    real = shift_eval.run_step

    def run_step(condition, figure, size, work, workers, progress, weights, device):
        calls.append((condition, figure))
        if figure == "gnet":  # the real step: render and evaluate
            return real(condition, figure, size, work, workers, progress, weights, device)
        return {"grasp": {"success_rate": 0.5}, "imitation": {"success_rate": 1.0},
                "caption": {"cnet_exact": 0.9, "cnet_bleu4": 0.8, "v2c_exact": 0.2, "v2c_bleu4": 0.1}}[figure]

    monkeypatch.setattr(shift_eval, "run_step", run_step)
    command = (f"eval shifts --json {tmp_path}/r.json --images 1 --grasp-trials 1 --tasks 1 --clips 2 "
               f"--shift scale,hand --workers 1").split()
    assert cli.main(command) == 0
    assert calls == [("nominal", f) for f in S.FIGURES] + [("scale", "gnet"), ("hand", "caption"),
                                                             ("hand", "imitation")]
    report = json.loads((tmp_path / "r.json").read_text())
    assert set(report) == {"size", "figures", "drops", "applies", "work"}
    assert list(report["figures"]) == ["nominal", "scale", "hand"]
    assert report["figures"]["scale"]["grasp.success_rate"] is None  # scale does not reach it
    assert report["drops"]["hand"]["caption.cnet_exact"] == 0.0
    assert report["figures"]["nominal"]["gnet.rectangle_accuracy"] is not None
    out = capsys.readouterr().out
    assert "imitation" in out and "hand" in out
    calls.clear()
    assert cli.main(command) == 0
    assert calls == []  # every step was done already
    assert capsys.readouterr().out.count("done already") == 7
    # results measured with the shipped weights are not reused for others
    assert cli.main([*command, "--cnet-weights", str(tmp_path / "other_cnet.pt")]) == 2
    assert "measured with other weights" in capsys.readouterr().err


def test_shards_of_the_shift_suite_merge_into_the_report_of_one_run(tmp_path, monkeypatch, capsys):
    def run_step(condition, figure, size, work, workers, progress, weights, device):  # a figure per step
        value = 0.5 if condition == "nominal" else 0.25
        return {"gnet": {"rectangle_accuracy": value, "class_accuracy": value}, "grasp": {"success_rate": value},
                "imitation": {"success_rate": value},
                "caption": {"cnet_exact": value, "cnet_bleu4": value, "v2c_exact": value, "v2c_bleu4": value}}[figure]

    monkeypatch.setattr(shift_eval, "run_step", run_step)
    base = "eval shifts --images 1 --grasp-trials 1 --tasks 1 --clips 1 --shift camera,hand --workers 1".split()
    assert cli.main([*base, "--json", str(tmp_path / "whole.json")]) == 0
    for i in range(2):  # each shard on a machine of its own: its own work folder
        assert cli.main([*base, "--json", str(tmp_path / f"s{i}.json"), "--shard", f"{i}/2"]) == 0
    assert cli.main(["eval", "merge", "--out", str(tmp_path / "merged.json"),
                     str(tmp_path / "s0.json"), str(tmp_path / "s1.json")]) == 0
    whole, merged = (json.loads((tmp_path / f"{name}.json").read_text()) for name in ("whole", "merged"))
    assert merged["figures"] == whole["figures"] and merged["drops"] == whole["drops"]
    assert merged["drops"]["camera"]["grasp.success_rate"] == 25.0
    assert "Merged 2 shards of the shift suite" in capsys.readouterr().out
