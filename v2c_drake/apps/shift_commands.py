"""`v2c eval shifts`: the figures under held-out distribution shifts (see v2c_drake.apps.shift_eval)."""

from __future__ import annotations

import argparse

from v2c_drake.apps.arguments import (CLIP_COUNT, IMAGE_COUNT, TRIAL_COUNT, add_device_argument, output_file,
                                      output_folder, positive_int, seed, shift_names)
from v2c_drake.parallel import check_workers, parse_shard

# Measured at the default sizes on the reference machine's 2 cores (docs/design.md, "Distribution
# shifts"): the 26 steps took 36 minutes.
TIME_HELP = "at the default sizes the suite takes about 40 minutes on 2 cores (--workers 2)"


def _eval_shifts(args: argparse.Namespace) -> None:
    from v2c_drake.apps.shift_eval import SuiteSize, SuiteWeights, format_table, run_suite
    from v2c_drake.shifts import SHIFT_NAMES
    from v2c_drake.kit.devices import resolve_device

    shard, workers = parse_shard(args.shard), check_workers(args.workers)
    size = SuiteSize(images=args.images, grasp_trials=args.grasp_trials, clips=args.clips,
                     tasks=args.tasks, seed=args.seed)
    weights = SuiteWeights(gnet=args.gnet_weights, cnet=args.cnet_weights, v2c=args.v2c_weights,
                           encoder=args.encoder, masker=args.masker_weights)
    resolve_device(args.device)  # a GPU this machine lacks: one line before the first step
    report = run_suite(args.json, size, args.shift or SHIFT_NAMES, work=args.work, workers=workers,
                       shard=shard, weights=weights, device=args.device)
    print(format_table(report))
    print(f"Wrote {args.json} (steps' results in {report['work']})")


def add_commands(data, train, evaluate, commands) -> None:
    """Adds `v2c eval shifts`."""
    from v2c_drake.apps.shift_eval import SuiteSize

    default = SuiteSize()
    p = evaluate.add_parser("shifts", help="every figure under each held-out shift, beside nominal "
                                           "(GNet, grasp trials, captions, imitation)",
                            description=f"For nominal and each shift: GNet-RGBD rectangle and class "
                                        f"accuracy, grasp trials, CNet/V2C caption exact and BLEU_4, "
                                        f"imitation trials; resumable. {TIME_HELP}.")
    p.add_argument("--json", type=output_file(".json"), required=True, help="the report to write")
    p.add_argument("--grasp-trials", type=TRIAL_COUNT, default=default.grasp_trials,
                   help=f"grasp trials per condition (default {default.grasp_trials})")
    p.add_argument("--tasks", type=TRIAL_COUNT, default=default.tasks,
                   help=f"imitation tasks per condition (default {default.tasks})")
    p.add_argument("--clips", type=CLIP_COUNT, default=default.clips,
                   help=f"demonstration clips per condition (default {default.clips})")
    p.add_argument("--images", type=IMAGE_COUNT, default=default.images,
                   help=f"GNet images per condition (default {default.images})")
    p.add_argument("--seed", type=seed, default=default.seed,
                   help="trials use SEED + i; the data sets seed 1000 + SEED (default 0)")
    p.add_argument("--shift", type=shift_names(None), help="NAME[,NAME]: only these shifts (default: all)")
    p.add_argument("--work", type=output_folder,
                   help="folder for the data sets and each step's result (default: <json>_work beside --json)")
    p.add_argument("--shard", help="i/n: run only steps i, i+n, ... (the shards share --work)")
    p.add_argument("--workers", type=positive_int, help="processes at once (default: one per core)")
    p.add_argument("--gnet-weights", help="GNet-RGBD weights (default: the shipped ones)")
    p.add_argument("--cnet-weights", help="CNet weights (default: the shipped ones)")
    p.add_argument("--v2c-weights", help="V2C weights (default: the shipped ones)")
    p.add_argument("--encoder", help="the caption models' frame encoder (default: the shipped one)")
    p.add_argument("--masker-weights", help="the caption models' GNet-RGB masker (default: the shipped one)")
    add_device_argument(p, "the networks", note="the simulation: the CPU")
    p.set_defaults(func=_eval_shifts)
