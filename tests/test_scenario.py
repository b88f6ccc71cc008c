"""Scenario files: the shipped ones load, and every kind of bad input is one line and exit 2."""

import pathlib
import subprocess
import sys

import pytest

from v2c_drake.apps import cli
from v2c_drake.errors import InputError
from v2c_drake.paths import REPO_ROOT
from v2c_drake.scenario import load_scenario, load_scenario_text, resolve_placements

SCENARIOS = sorted((REPO_ROOT / "scenarios").glob("*.yaml"))
CAMERA = """\
cameras:
  robot_camera:
    width: 480
    height: 360
    focal: !FovDegrees {y: 45}
    z_near: 0.1
    z_far: 2.0
    fps: 10
    X_PB:
      base_frame: world
      translation: [0.52, 0.0, 0.85]
      rotation: !Rpy {deg: [180, 0, -90]}
"""
DIRECTIVES = "directives:\n- add_directives: {file: package://v2c_drake_models/station.dmd.yaml}\n"
STATION = DIRECTIVES + CAMERA


def test_the_three_required_scenarios_exist():
    names = {path.stem for path in SCENARIOS}
    assert {"stack_blocks", "fruit_to_container", "cluttered_table"} <= names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_shipped_scenario_loads(path):
    scenario = load_scenario(path)
    assert scenario.objects and scenario.demonstrations
    assert "robot_camera" in scenario.cameras


def test_cluttered_table_has_six_or_more_objects_placed_reproducibly():
    scenario = load_scenario(REPO_ROOT / "scenarios" / "cluttered_table.yaml")
    first = resolve_placements(scenario)
    assert len(first) >= 6
    assert first == resolve_placements(scenario)
    scenario.random_seed += 1
    assert first != resolve_placements(scenario)


def test_repeated_category_gets_numbered_names():
    scenario = load_scenario_text(STATION + "objects:\n"
                                  "- {category: red_block, xy: [0.4, 0.0]}\n"
                                  "- {category: red_block, xy: [0.5, 0.0]}\n")
    assert [p.name for p in resolve_placements(scenario)] == ["red_block_1", "red_block_2"]


BAD_INPUTS = {
    "malformed_yaml": ("objects: [ {category: red_block", "malformed scenario"),
    "unknown_field": ("objcts: []\n", "objcts"),
    "wrong_type": ("simulation_duration: fast\n", "malformed scenario"),
    "empty": ("\n  \n", "the scenario is empty"),
    "unknown_category": (STATION + "objects:\n- {category: banana, xy: [0.5, 0.0]}\n",
                         "objects[0].category: unknown category 'banana'; allowed: pink_block"),
    "overlap": (STATION + "objects:\n- {category: red_block, xy: [0.5, 0.0]}\n"
                "- {category: blue_block, xy: [0.52, 0.01]}\n", "objects[1].xy: blue_block"),
    "off_table": (STATION + "objects:\n- {category: apple, xy: [1.5, 0.0]}\n",
                  "objects[0].xy: apple at (1.500, 0.000) is off the table"),
    "no_position": (STATION + "objects:\n- {category: apple}\n", "objects[0]: give either xy"),
    "nan_position": (STATION + "objects:\n- {category: apple, xy: [0.5, 0.0]}\n"
                     "- {category: pear, xy: [.nan, 0.2]}\n", "objects[1].xy[0]: must be a finite"),
    "infinite_duration": (STATION + "simulation_duration: .inf\n", "simulation_duration: must be a finite"),
    "zero_duration": (STATION + "simulation_duration: 0\n", "simulation_duration: must be > 0"),
    "negative_seed": (STATION + "random_seed: -3\n", "random_seed: must be >= 0"),
    "zero_time_step": (STATION + "plant_config: {time_step: 0.0}\n", "plant_config.time_step"),
    "no_robot_camera": (DIRECTIVES,
                        "cameras.robot_camera: missing"),
    "huge_camera": (STATION.replace("width: 480", "width: 20000"),
                    "cameras.robot_camera.width: must be 1 to 2048 pixels"),
    "zero_height": (STATION.replace("height: 360", "height: 0"), "cameras.robot_camera.height"),
    "camera_nan": (STATION.replace("[0.52, 0.0, 0.85]", "[0.52, .nan, 0.85]"),
                   "cameras.robot_camera.X_PB.translation: must be a finite"),
    "bad_clipping": (STATION.replace("z_far: 2.0", "z_far: 0.05"), "cameras.robot_camera.z_near, z_far"),
    "missing_model": (DIRECTIVES + "- add_model: {name: x, file: package://v2c_drake_models/nope.sdf}\n" + CAMERA,
                      "directives[1].add_model.file: model file"),
    "drake_models": (DIRECTIVES + "- add_model: {name: x, file: package://drake_models/ur/ur5.urdf}\n" + CAMERA,
                     "downloaded at run time"),
    "file_outside_packages": (DIRECTIVES + "- add_model: {name: x, file: /etc/passwd}\n" + CAMERA,
                              "directives[1].add_model.file: '/etc/passwd' is outside the model packages"),
    "bad_tag": ("grasp_detector: !Magic {}\n", "malformed scenario"),
    "bad_gnet_input": (STATION + "grasp_detector: !GNetGrasps {input: depth}\n", "grasp_detector.input"),
    "bad_gnet_device": (STATION + "grasp_detector: !GNetGrasps {device: gpu}\n",
                        "grasp_detector.device: 'gpu'; allowed: auto, cpu, cuda, cuda:N"),
    "bad_cnet_device": (STATION + "captioner: !CNetCaption {device: tpu}\n", "captioner.device: 'tpu'"),
    "bad_second_command": (STATION + "demonstrations:\n- command: righthand wait\n"
                           "- command: righthand juggle apple\n", "demonstrations[1].command"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_scenario_is_one_line_error_with_exit_2(case, tmp_path, capsys):
    text, expected = BAD_INPUTS[case]
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    assert cli.main(["simulate", str(path), "--html", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert str(path) in err and expected in err
    assert not (tmp_path / "r.html").exists()


def test_missing_scenario_file(tmp_path, capsys):
    assert cli.main(["diagram", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "d.svg")]) == 2
    assert "no such scenario file" in capsys.readouterr().err


def test_exit_code_and_no_traceback_from_the_real_command(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(STATION + "objects:\n- {category: banana, xy: [0.5, 0.0]}\n")
    done = subprocess.run([sys.executable, "-m", "v2c_drake.apps.cli", "simulate", str(path)],
                          capture_output=True, text=True, cwd=REPO_ROOT)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and done.stderr.count("\n") == 1
    assert done.stdout == ""


def test_load_scenario_raises_input_error_for_library_callers(tmp_path):
    with pytest.raises(InputError, match="no such scenario file"):
        load_scenario(pathlib.Path(tmp_path) / "missing.yaml")


def test_with_device_puts_the_networks_there_and_leaves_the_oracles(tmp_path, capsys):
    from v2c_drake.scenario import CNetCaption, GNetGrasps, OracleGrasps, on_device, with_device

    scenario = load_scenario_text(STATION + "grasp_detector: !GNetGrasps {}\ncaptioner: !CNetCaption {}\n")
    moved = with_device(scenario, "cuda:1")
    assert isinstance(moved.grasp_detector, GNetGrasps) and moved.grasp_detector.device == "cuda:1"
    assert isinstance(moved.captioner, CNetCaption) and moved.captioner.device == "cuda:1"
    assert scenario.grasp_detector.device == "cpu"  # the scenario itself is not changed
    assert on_device(OracleGrasps(), "cuda") == OracleGrasps()


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this machine has a GPU")
def test_run_on_a_gpu_this_machine_lacks_is_one_line(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    path.write_text(STATION + "demonstrations:\n- command: righthand wait\n")
    assert cli.main(["run", str(path), "--device", "cuda", "--json", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no CUDA device here" in err
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("name, url", [
    ("dotdot", "package://v2c_drake_models/../../../../../etc/passwd"),
    ("absolute", "package://v2c_drake_models//etc/passwd"),
    ("symlink", "package://v2c_drake_models/evil.dmd.yaml"),
    ("symlinked folder", "package://v2c_drake_models/linked/passwd"),
])
def test_a_model_path_leading_out_of_its_package_is_refused(name, url, tmp_path, monkeypatch):
    from pydrake.multibody.parsing import PackageMap

    from v2c_drake import scenario

    package = tmp_path / "package"  # a package like models/, with links out of it
    package.mkdir()
    (package / "package.xml").write_text(
        '<?xml version="1.0"?>\n<package format="2"><name>v2c_drake_models</name></package>\n')
    (package / "station.dmd.yaml").write_text("directives: []\n")
    (package / "evil.dmd.yaml").symlink_to("/etc/passwd")
    (package / "linked").symlink_to("/etc")

    def package_map() -> PackageMap:
        packages = PackageMap()
        packages.AddPackageXml(str(package / "package.xml"))
        return packages

    monkeypatch.setattr(scenario, "package_map", package_map)
    load_scenario_text(STATION)  # a file inside the package passes
    with pytest.raises(InputError, match=r"directives\[0\]\.add_directives\.file: .* leads outside the "
                                         r"package 'v2c_drake_models' \(to /etc/passwd\)"):
        load_scenario_text(STATION.replace("package://v2c_drake_models/station.dmd.yaml", url))
