"""`v2c eval grasp`: the paper's grasp trials (see v2c_drake.apps.grasp_trials)."""

from __future__ import annotations

import argparse

from v2c_drake.apps.arguments import (TRIAL_COUNT, add_device_argument, block_name, output_file,
                                      output_folder, positive_int, seed, shift_names)
from v2c_drake.detectors import DETECTORS
from v2c_drake.parallel import check_workers, parse_shard


def _eval_grasp(args: argparse.Namespace) -> None:
    from v2c_drake.apps.grasp_trials import format_table, grasp_detector_for, run_grasp_trials
    from v2c_drake.scenario import on_device
    from v2c_drake.kit.devices import resolve_device

    shard, workers = parse_shard(args.shard), check_workers(args.workers)
    resolve_device(args.device)  # a GPU this machine lacks: one line before the first trial
    detector = on_device(grasp_detector_for(args.perception, args.input, args.weights), args.device)
    summary, results = run_grasp_trials(args.trials, args.seed, detector, args.json,
                                        html_dir=args.html, workers=workers, shard=shard, shifts=args.shift)
    print(format_table(summary))
    for r in results:
        if not r.success:
            print(f"  failed: {r.category} seed {r.seed}: {r.reason}"
                  f"{' (' + r.message + ')' if r.message else ''}, lowest rise {r.rise_m:.3f} m")
    print(f"Wrote {args.json}" + (f"; replays in {args.html}/" if args.html else ""))


def add_commands(data, train, evaluate, commands) -> None:
    """Adds `v2c eval grasp`."""
    grasp = evaluate.add_parser("grasp", help="grasp trials: pick up each graspable category "
                                              "and hold it (the paper's protocol)")
    grasp.add_argument("--trials", type=TRIAL_COUNT, default=120, help="number of trials, spread evenly "
                       "over the 12 graspable categories (default 120)")
    grasp.add_argument("--seed", type=seed, default=0, help="trial i uses seed SEED + i")
    grasp.add_argument("--perception", default="oracle", type=block_name("oracle", "gnet", *DETECTORS),
                       help="ground-truth grasps, the learned GNet, a competing detector told where "
                            "the object is by its true mask (oracle localisation; default oracle), or "
                            "module:name, a factory of your own (a !PythonGrasps block)")
    grasp.add_argument("--input", default="rgbd", choices=("rgbd", "rgb"),
                       help="GNet's input images (default rgbd)")
    grasp.add_argument("--weights", help="GNet's or the detector's weights (default models/weights/"
                                         "gnet_<input>.pt, or models/weights/<detector>.pt)")
    grasp.add_argument("--json", type=output_file(".json"), required=True, help="write the results here")
    grasp.add_argument("--html", type=output_folder, help="write each trial's Meshcat replay into this folder")
    grasp.add_argument("--workers", type=positive_int, help="processes running trials at once "
                                                   "(default: one per core)")
    grasp.add_argument("--shard", help="i/n: run only the trials whose index %% n == i")
    add_device_argument(grasp, "the grasp network", note="the simulation: the CPU")
    grasp.add_argument("--shift", type=shift_names("grasp"), default=(),
                       help="NAME[,NAME]: held-out shifts of every trial's scene (camera, lighting, clutter; "
                            "v2c_drake/shifts.py)")
    grasp.set_defaults(func=_eval_grasp)
