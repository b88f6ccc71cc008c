"""The `v2c` command. Each subcommand parses its arguments and calls one library function.

Bad input (a missing file, a malformed scenario, an unknown value) is reported as one line on
stderr with exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys

from v2c_drake.apps import (calibration_commands, caption_commands, data_commands, detector_commands,
                            gnet_commands, grasp_commands, shift_commands, task_commands)
from v2c_drake.apps.arguments import (OneLineParser, add_device_argument, checked_output, device, output_file,
                                      output_folder, positive_seconds)
from v2c_drake.errors import InputError
from v2c_drake.io import remove_unfinished


def _simulate(args: argparse.Namespace) -> None:
    from pydrake.geometry import Meshcat

    from v2c_drake.apps.diagrams import read_scenario
    from v2c_drake.apps.simulate import simulate

    scenario = read_scenario(args.scenario)
    meshcat = None
    if args.meshcat:
        meshcat = Meshcat()
        print(f"Meshcat is live at {meshcat.web_url()}")
    html = args.html or checked_output(f"out/{pathlib.Path(args.scenario).stem}_replay.html", ".html")
    result = simulate(scenario, duration=args.duration, html=html, meshcat=meshcat, video=args.video,
                      realtime=args.meshcat)
    print(f"Simulated {args.scenario} for {result.simulated_s:.1f} s in {result.wall_s:.1f} s "
          f"(real-time factor {result.real_time_factor:.2f}).")
    print(f"  the arm held its home pose: tool0 drifted {result.tool0_drift * 1000:.2f} mm")
    for name, moved in result.displacements.items():
        print(f"  {name:<16} moved {moved * 1000:6.1f} mm")
    print(f"Replay: {result.html}")
    if args.video:
        print(f"Robot camera video ({result.frames} frames): {args.video}")


def _run(args: argparse.Namespace) -> None:
    from pydrake.geometry import Meshcat

    from v2c_drake.apps.diagrams import check_perception, read_scenario
    from v2c_drake.apps.run import run_scenario, write_report
    from v2c_drake.scenario import with_device

    scenario = read_scenario(args.scenario)
    if not scenario.demonstrations:
        raise InputError(f"{args.scenario}: demonstrations: the scenario has none to imitate")
    if args.device is not None:
        from v2c_drake.kit.devices import resolve_device

        resolve_device(args.device)  # a GPU this machine lacks: one line before the run
        scenario = with_device(scenario, args.device)
    check_perception(scenario, args.scenario)  # unreadable weights, a missing GPU: before the demo
    stem = pathlib.Path(args.scenario).stem
    html = args.html or checked_output(f"out/{stem}_run.html", ".html")
    sheet = args.sheet or checked_output(f"out/{stem}_sheet.png", ".png")
    meshcat = None
    if args.meshcat:
        meshcat = Meshcat()
        print(f"Meshcat is live at {meshcat.web_url()}")
    report = run_scenario(scenario, args.scenario, html=html, sheet=sheet, meshcat=meshcat)
    verdict = "SUCCESS" if report.success else "FAILURE"
    print(f"{verdict}: {report.reason} ({report.wall_s:.1f} s wall, "
          f"{report.simulated_s:.1f} s simulated)")
    print(f"Replay: {report.html}\nContact sheet: {report.sheet}")
    if args.json:
        write_report(args.json, report)
        print(f"Wrote {args.json}")


def _diagram(args: argparse.Namespace) -> None:
    import shutil
    import subprocess

    from v2c_drake.apps.diagrams import imitation_graphviz, read_scenario
    from v2c_drake.io import atomic_path, write_text_atomic

    out = pathlib.Path(args.out)
    if out.suffix == ".svg" and shutil.which("dot") is None:
        raise InputError(f"--out {args.out}: .svg needs Graphviz's `dot` (apt-get install "
                         f"graphviz); .dot needs nothing")
    dot = imitation_graphviz(read_scenario(args.scenario), expand=args.expand)
    if out.suffix == ".dot":
        write_text_atomic(out, dot)
    else:
        with atomic_path(out) as tmp:
            subprocess.run(["dot", "-Tsvg", "-o", str(tmp)], input=dot, text=True, check=True)
    print(f"Wrote the system diagram of {args.scenario} to {out}")


def _bench(args: argparse.Namespace) -> None:
    from v2c_drake.apps.bench import METRICS, run_benchmarks

    only = args.only.split(",") if args.only else list(METRICS)
    unknown = [name for name in only if name not in METRICS]
    if unknown:
        raise InputError(f"--only: unknown metric {unknown[0]!r}; allowed: {', '.join(METRICS)}")
    results = run_benchmarks(only)
    print(f"{'metric':<24} {'value':>10}")
    for name, value in results.items():
        print(f"{name:<24} {value:>10.3f}")
    if args.json:
        from v2c_drake.io import write_text_atomic

        write_text_atomic(args.json, json.dumps(results, indent=2) + "\n")
        print(f"Wrote {args.json}")


def _reproduce(args: argparse.Namespace) -> None:
    from v2c_drake.apps.reproduce import run
    from v2c_drake.kit.devices import resolve_device

    resolve_device(args.device)  # a device this machine lacks: refused before the first step
    record = run(args.out, args.quick, main, stop_after=args.stop_after, device=args.device)
    ran = [name for name, state in record.items() if state != "done"]
    print(f"Reproduced into {args.out}: {len(ran)} steps ran, {len(record) - len(ran)} were done "
          f"already" + ("" if args.stop_after else f"; tables in {args.out}/results.md"))


def make_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="v2c", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)

    simulate = commands.add_parser("simulate", help="simulate a scenario and write a Meshcat replay")
    simulate.add_argument("scenario", help="scenario YAML file")
    simulate.add_argument("--duration", type=positive_seconds, help="simulated seconds (default: the scenario's)")
    simulate.add_argument("--html", type=output_file(".html"), help="replay page to write (default: out/<scenario>_replay.html)")
    simulate.add_argument("--meshcat", action="store_true", help="serve live Meshcat on localhost")
    simulate.add_argument("--video", type=output_file(".mp4", ".avi"), help="also write the robot camera's frames to this .mp4")
    simulate.set_defaults(func=_simulate)

    run = commands.add_parser("run", help="watch the scenario's demonstrations, caption them and "
                                          "have the robot imitate them")
    run.add_argument("scenario", help="scenario YAML file")
    run.add_argument("--json", type=output_file(".json"), help="write the report here")
    run.add_argument("--html", type=output_file(".html"), help="replay page to write (default: out/<scenario>_run.html)")
    run.add_argument("--sheet", type=output_file(".png"), help="contact sheet PNG (default: out/<scenario>_sheet.png)")
    run.add_argument("--meshcat", action="store_true", help="serve live Meshcat on localhost")
    run.add_argument("--device", type=device, help="where GNet and CNet run (auto, cpu, cuda or cuda:N; "
                                                   "default: the scenario's grasp_detector.device and captioner.device)")
    run.set_defaults(func=_run)

    diagram = commands.add_parser("diagram", help="write the system diagram `v2c run` builds for "
                                                  "a scenario")
    diagram.add_argument("scenario", help="scenario YAML file")
    diagram.add_argument("--out", type=output_file(".svg", ".dot"), required=True, help="FILE.svg or FILE.dot")
    diagram.add_argument("--expand", action="store_true",
                         help="draw the systems inside the station too (default: one box)")
    diagram.set_defaults(func=_diagram)

    bench = commands.add_parser("bench", help="run the speed benchmark")
    bench.add_argument("--json", type=output_file(".json"), help="write the metrics here as a flat JSON object")
    bench.add_argument("--only", help="comma-separated metric names (default: all)")
    bench.set_defaults(func=_bench)

    reproduce = commands.add_parser("reproduce", help="render the data, train every shipped "
                                    "network from its recipe, evaluate, write every table")
    reproduce.add_argument("--out", type=output_folder, required=True,
                           help="folder for the data, weights and results (resumes if it exists)")
    reproduce.add_argument("--quick", action="store_true",
                           help="tiny sizes: a test of the pipeline (about 15 minutes on 2 cores)")
    reproduce.add_argument("--stop-after", help="stop after this step (e.g. data_demos)")
    add_device_argument(reproduce, "the networks' training and evaluation")
    reproduce.set_defaults(func=_reproduce)

    # Groups of subcommands, one per capability: `v2c data X`, `v2c train X`, `v2c eval X`.
    data = commands.add_parser("data", help="make a synthetic data set").add_subparsers(
        dest="data_command", required=True)
    train = commands.add_parser("train", help="train a network").add_subparsers(
        dest="train_command", required=True)
    evaluate = commands.add_parser("eval", help="evaluate a capability").add_subparsers(
        dest="eval_command", required=True)
    for capability in (grasp_commands, gnet_commands, detector_commands, caption_commands, task_commands,
                       shift_commands, calibration_commands, data_commands):
        capability.add_commands(data, train, evaluate, commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Runs one `v2c` command; returns its exit status (2 for bad input, found by the parser or
    by the command before its work starts)."""
    try:
        args = make_parser().parse_args(argv)
    except SystemExit as stop:  # a bad argument (one line printed), or --help
        return int(stop.code or 0)
    try:
        status = args.func(args)
    except InputError as error:
        if os.environ.get("RANK", "0") == "0":  # under torchrun every process finds it; one says it
            print(f"v2c {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        remove_unfinished()  # a Ctrl-C inside a write's cleanup skips it (io.atomic_path)
        print(f"v2c {args.command}: interrupted", file=sys.stderr)
        return 130
    return status or 0  # a command may return its own status (`data verify`: 1 for problems)


if __name__ == "__main__":
    sys.exit(main())
