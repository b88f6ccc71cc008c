"""The `v2c` command's own plumbing: diagram files, the benchmark's output format."""

import json

import pytest

from v2c_drake.apps import bench, cli, run

RUN_SYSTEMS = ("demo_video", "captioner", "command_interpreter", "gnet", "planner", "station")


@pytest.fixture(scope="module")
def learned_scenario(tmp_path_factory, scenario_yaml):
    """The test scenario with the learned blocks (GNet-RGBD and CNet), as a file."""
    path = tmp_path_factory.mktemp("scenario") / "learned.yaml"
    path.write_text(scenario_yaml(grasp_detector="!GNetGrasps {}", captioner="!CNetCaption {}"))
    return path


@pytest.mark.parametrize("suffix, expand", [(".dot", False), (".dot", True), (".svg", False)])
def test_diagram_is_the_run_diagram_with_the_station_one_box_unless_expanded(
        learned_scenario, tmp_path, monkeypatch, suffix, expand):
    def no_rendering(*args, **kwargs):
        raise AssertionError("drawing the diagram rendered a demonstration")

    monkeypatch.setattr(run, "render_demo", no_rendering)
    out = tmp_path / f"diagram{suffix}"
    argv = ["diagram", str(learned_scenario), "--out", str(out)] + (["--expand"] if expand else [])
    assert cli.main(argv) == 0
    text = out.read_text()
    for name in RUN_SYSTEMS:
        assert name in text, name
    if suffix == ".svg":
        assert text.lstrip().startswith("<?xml") or "<svg" in text[:500]
    else:
        assert ("name=plant" in text) == expand
        assert ("name=ur5_gravity_compensation" in text) == expand


def test_diagram_rejects_other_formats(learned_scenario, tmp_path, capsys):
    assert cli.main(["diagram", str(learned_scenario), "--out", str(tmp_path / "d.png")]) == 2
    assert "expected a .svg or .dot file" in capsys.readouterr().err


def test_bench_writes_a_flat_json_object_of_numbers(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench, "METRICS", {"answer_ms": lambda: 42.0, "other": lambda: 1.5})
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--json", str(out)]) == 0
    assert json.loads(out.read_text()) == {"answer_ms": 42.0, "other": 1.5}
    assert "answer_ms" in capsys.readouterr().out


def test_bench_rejects_an_unknown_metric(capsys):
    assert cli.main(["bench", "--only", "warp_speed"]) == 2
    assert "unknown metric 'warp_speed'; allowed: sim_rtf" in capsys.readouterr().err
