"""`v2c reproduce`: every step is a real `v2c` command line, the first steps run and are skipped
when run again, and the tables are written from the reports."""

from __future__ import annotations

import json

import pytest

from v2c_drake.apps import cli, reproduce, shift_eval


def test_every_step_is_a_v2c_command_line(tmp_path):
    for sizes in (reproduce.Sizes(), reproduce.QUICK):
        plan = reproduce.steps(tmp_path, sizes)
        assert [s.name for s in plan][:3] == ["data_gnet", "data_demos", "data_demos_wide"]
        assert [s.name for s in plan][-2:] == ["eval_tasks", "eval_shifts"]
        for step in plan:
            args = cli.make_parser().parse_args(step.argv)
            assert callable(args.func), step.name


def test_the_networks_train_and_evaluate_on_the_device_asked_for(tmp_path):
    plan = reproduce.steps(tmp_path, reproduce.QUICK, device="cuda:1")
    networks = [s for s in plan if s.argv[0] != "data"]
    assert len(networks) == 26  # 9 trainings, 17 evaluations
    for step in networks:
        args = cli.make_parser().parse_args(step.argv)
        assert args.device == "cuda:1", step.name
    # the caption networks' masks come from the GNet-RGB the reproduction trains, not the shipped one
    for name in ("train_encoder", "train_cnet", "train_v2c", "eval_caption"):
        argv = next(s.argv for s in plan if s.name == name)
        assert argv[argv.index("--masker-weights") + 1] == str(tmp_path / "weights" / "gnet_rgb.pt")
    # they train on the station's clips and the wide ones, and are evaluated on the station's
    data = tmp_path / "data"
    for name in ("train_encoder", "train_cnet", "train_v2c"):
        argv = next(s.argv for s in plan if s.name == name)
        assert argv[argv.index("--data") + 1:argv.index("--data") + 3] == [str(data / "demos"), str(data / "demos_wide")]
    argv = next(s.argv for s in plan if s.name == "eval_caption")
    assert argv[argv.index("--data") + 1] == str(data / "demos")


def test_the_first_steps_run_and_are_not_run_twice(tmp_path, capsys):
    out = tmp_path / "repro"
    assert cli.main(["reproduce", "--quick", "--out", str(out), "--stop-after", "data_gnet"]) == 0
    assert len(list((out / "data" / "gnet").glob("[0-9]*.json"))) == reproduce.QUICK.images
    assert "1 steps ran" in capsys.readouterr().out
    assert cli.main(["reproduce", "--quick", "--out", str(out), "--stop-after", "data_gnet"]) == 0
    assert "0 steps ran, 1 were done already" in capsys.readouterr().out


def test_the_tables_come_from_the_reports(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    (results / "grasp_oracle.json").write_text('{"trials": 12, "successes": 11}')
    (results / "tasks_cnet_gnet.json").write_text('{"tasks": 2, "successes": 2}')
    (results / "gnet_rgbd.json").write_text(  # a network that found nothing has no class accuracy
        '{"foreground_iou": 0.06, "rectangle_accuracy": 0.0, "rectangle_accuracy_strict": 0.0, '
        '"class_accuracy": null}')
    (results / "shifts.json").write_text(json.dumps({
        "figures": {"nominal": {"grasp.success_rate": 1.0}, "camera": {"grasp.success_rate": 0.75}},
        "drops": {"camera": {"grasp.success_rate": 25.0}}}))
    reproduce.write_tables(tmp_path)
    table = (tmp_path / "results.md").read_text()
    assert "| camera | 0.750 (-25) |" in table
    assert "| oracle | 11/12 |" in table and "| CNet + GNet-RGBD | 2/2 |" in table
    assert "| class_accuracy | - |" in table and "| foreground_iou | 0.060 |" in table
    assert set(json.loads((tmp_path / "results.json").read_text())) == {
        "grasp_oracle", "tasks_cnet_gnet", "gnet_rgbd", "shifts"}


def test_an_unknown_step_is_one_line(tmp_path, capsys):
    assert cli.main(["reproduce", "--out", str(tmp_path / "r"), "--stop-after", "lunch"]) == 2
    assert "--stop-after 'lunch': allowed data_gnet" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.fixture(scope="module")
def real_reports(tmp_path_factory):
    """The results folder of a reproduction at the smallest sizes: each evaluation's report as
    its own `v2c eval ...` command writes it (the shipped weights; the shift suite's steps
    stubbed, its report written by the suite itself)."""
    root = tmp_path_factory.mktemp("reports")
    gnet, demos, results = root / "gnet", root / "demos", root / "results"
    commands = [
        f"data gnet --out {gnet} --images 2 --workers 1",
        f"eval gnet --data {gnet} --split all --json {results}/gnet_rgbd.json",
        f"eval detector --detector gnet --data {gnet} --split all --json {results}/detector_gnet.json",
        f"eval detector --detector hybrid --data {gnet} --split all --json {results}/detector_hybrid.json",
        f"eval grasp --trials 1 --workers 1 --json {results}/grasp_oracle.json",
        f"data demos --out {demos} --clips 2 --workers 1",
        f"eval caption --data {demos} --split all --json {results}/captions.json",
        f"eval tasks --tasks 1 --workers 1 --captioner oracle --perception oracle --json {results}/tasks_cnet_gnet.json",
    ]
    for command in commands:
        assert cli.main(command.split()) == 0, command
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(shift_eval, "run_step", lambda condition, figure, *_: {
            "gnet": {"rectangle_accuracy": 0.5, "class_accuracy": 0.5}, "grasp": {"success_rate": 1.0},
            "imitation": {"success_rate": 1.0},
            "caption": {"cnet_exact": 0.9, "cnet_bleu4": 0.8, "v2c_exact": 0.2, "v2c_bleu4": 0.1}}[figure])
        assert cli.main(f"eval shifts --json {results}/shifts.json --images 1 --grasp-trials 1 --tasks 1 "
                        f"--clips 1 --shift camera --workers 1".split()) == 0
    return root


def test_the_tables_are_written_from_every_evaluation_s_real_report(real_reports):
    reproduce.write_tables(real_reports)
    table = (real_reports / "results.md").read_text()
    for section in ("## GNet, held-out images", "## Grasp trials", "## Table I: grasp detectors",
                    "## Captions (2 all clips)", "## Imitation", "## Shift suite"):
        assert section in table, section
    assert "| model |" not in table  # the caption report's model names are no figure
    assert "| Bleu_4 |" in table and "| exact |" in table
    assert "| Hybrid Grasp |" in table and "| GNet-RGBD |" in table
