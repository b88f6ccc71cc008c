"""`v2c eval tasks`: the imitation trials (see v2c_drake.apps.task_trials)."""

from __future__ import annotations

import argparse

from v2c_drake.apps.arguments import (TRIAL_COUNT, add_device_argument, block_name, output_file,
                                      positive_int, seed, shift_names)
from v2c_drake.detectors import DETECTORS
from v2c_drake.parallel import check_workers, parse_shard


def _eval_tasks(args: argparse.Namespace) -> None:
    from v2c_drake.apps.task_trials import CaptionWeights, run_task_trials

    caption = CaptionWeights(args.caption_weights, args.encoder, args.masker_weights)
    summary = run_task_trials(args.tasks, args.seed, args.captioner, args.perception, args.json,
                              args.input, workers=check_workers(args.workers),
                              shard=parse_shard(args.shard), grasp_weights=args.grasp_weights,
                              caption_weights=caption, shifts=args.shift, device=args.device)
    print(f"{args.captioner} + {args.perception}: {summary['successes']}/{summary['tasks']} "
          f"imitations succeeded ({summary['success_rate']:.0%})")
    for failure in summary["failures"]:
        print(f"  seed {failure['seed']}: {failure['stage']}: {failure['reason']}")
    if args.json:
        print(f"Wrote {args.json}")


def _merge(args: argparse.Namespace) -> None:
    from v2c_drake.apps.merge import merge

    merged = merge(args.out, args.shards)
    if "figures" in merged:
        from v2c_drake.apps.shift_eval import format_table

        print(format_table(merged))
        print(f"Merged {len(args.shards)} shards of the shift suite; wrote {args.out}")
        return
    what = "trials" if "trials" in merged else "tasks"
    print(f"Merged {len(args.shards)} shards: {merged['successes']}/{merged[what]} {what} "
          f"succeeded; wrote {args.out}")


def add_commands(data, train, evaluate, commands) -> None:
    """Adds `v2c eval tasks` and `v2c eval merge` (the shards of eval tasks or eval grasp)."""
    tasks = evaluate.add_parser("tasks", help="imitation trials: demonstrate, caption, execute")
    tasks.add_argument("--tasks", type=TRIAL_COUNT, default=20, help="number of tasks (default 20)")
    tasks.add_argument("--seed", type=seed, default=0, help="task i uses seed SEED + i")
    tasks.add_argument("--captioner", default="cnet", type=block_name("cnet", "v2c", "oracle"),
                       help="the captions: cnet (default), v2c, oracle, or module:name, a factory of your "
                            "own (a !PythonCaption block)")
    tasks.add_argument("--perception", default="gnet", type=block_name("gnet", "oracle", *DETECTORS),
                       help="the grasps: gnet (default), oracle, a competing detector (oracle localisation), "
                            "or module:name, a factory of your own (a !PythonGrasps block)")
    tasks.add_argument("--input", default="rgbd", choices=("rgbd", "rgb"),
                       help="GNet's input images (default rgbd)")
    tasks.add_argument("--json", type=output_file(".json"), help="write the results here")
    tasks.add_argument("--grasp-weights", help="weights of the --perception network (default: GNet's shipped "
                                               "ones for --input; a detector's models/weights/<name>.pt)")
    tasks.add_argument("--caption-weights",
                       help="CNet or V2C weights (default: the shipped ones for --captioner)")
    tasks.add_argument("--encoder", help="the frame encoder the caption model was trained with (default: "
                                         "the shipped models/weights/frame_encoder.pt)")
    tasks.add_argument("--masker-weights", help="the GNet-RGB whose masks the caption model was trained on "
                                                "(default: the shipped models/weights/gnet_rgb.pt)")
    tasks.add_argument("--workers", type=positive_int,
                       help="processes running tasks at once (default: one per core)")
    tasks.add_argument("--shard", help="i/n: run only the tasks whose index %% n == i")
    add_device_argument(tasks, "the networks", note="the simulation: the CPU")
    tasks.add_argument("--shift", type=shift_names("imitation"), default=(),
                       help="NAME[,NAME]: held-out shifts of every task's scene and demonstration (camera, "
                            "demo_camera, lighting, clutter, noise, speed, hand; v2c_drake/shifts.py)")
    tasks.set_defaults(func=_eval_tasks)

    merge = evaluate.add_parser("merge", help="join the shard reports of `eval grasp`, `eval tasks` or "
                                              "`eval shifts` into the report one run would write")
    merge.add_argument("--out", type=output_file(".json"), required=True, help="the merged report")
    merge.add_argument("shards", nargs="+", help="every shard's --json report")
    merge.set_defaults(func=_merge)
