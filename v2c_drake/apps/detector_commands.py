"""The competing grasp detectors' `v2c` subcommands: `train detector` and `eval detector`.

`v2c train detector --detector grconvnet|multimodal|hybrid|multiobject --data DIR --out FILE`
trains one from scratch by its recipe (``configs/<detector>.yaml``, or ``--config``; see
``v2c_drake.detectors.train``); `v2c eval detector --detector gnet|... --data DIR --json OUT`
scores its rectangles (``v2c_drake.apps.detector_eval``). The arm trials take the same names:
`v2c eval grasp --perception <detector> --weights FILE`.
"""

from __future__ import annotations

import argparse
import json

from v2c_drake.apps.arguments import add_device_argument, nonnegative_int, output_file, positive_int, seed
from v2c_drake.detectors import DETECTORS, TITLES
from v2c_drake.paths import CONFIGS_DIR, resolve


def _train(args: argparse.Namespace) -> None:
    import torch

    from v2c_drake.detectors.train import RECIPES, override, train
    from v2c_drake.shifts import refuse_shifted
    from v2c_drake.kit.distributed import is_main_process
    from v2c_drake.kit.recipes import load_recipe

    refuse_shifted(args.data)
    config = resolve(args.config) if args.config else CONFIGS_DIR / f"{args.detector}.yaml"
    recipe = override(load_recipe(config, RECIPES[args.detector]), epochs=args.epochs, seed=args.seed,
                      batch_size=args.batch_size)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    history = train(args.detector, args.data, args.out, recipe, device=args.device,
                    loader_workers=args.loader_workers)
    if not is_main_process():
        return
    last = history[-1]
    val = "-" if last["val_loss"] is None else f"{last['val_loss']:.4f}"
    print(f"Saved {TITLES[args.detector]} to {args.out} after {last['epoch']} epochs: loss {last['loss']:.4f}, "
          f"val loss {val}, {sum(h['seconds'] for h in history) / 60:.1f} min training (recipe {config})")


def _eval(args: argparse.Namespace) -> None:
    from v2c_drake.apps.detector_eval import detector_for, evaluate, format_table
    from v2c_drake.data.verify import check_gnet_split
    from v2c_drake.io import write_text_atomic
    from v2c_drake.kit.devices import resolve_device

    device = resolve_device(args.device)
    detect = detector_for(args.detector, args.weights, args.input, device)  # missing weights: before reading the set
    check_gnet_split(args.data, args.split, progress=False)  # a missing or broken set or split: before any work
    result = evaluate(args.detector, detect, args.data, args.split)
    print(format_table(result))
    write_text_atomic(args.json, json.dumps(result, indent=2) + "\n")
    print(f"Wrote {args.json}")


def add_commands(data, train, evaluate, commands) -> None:
    """Adds `train detector` and `eval detector` to the `v2c` parser."""
    p = train.add_parser("detector", help="train a competing grasp detector (GR-ConvNet, Multi-Modal, Hybrid, "
                                          "Multi-Object Grasp) from scratch on a `v2c data gnet` set")
    p.add_argument("--detector", required=True, choices=DETECTORS)
    p.add_argument("--data", required=True, help="data set directory")
    p.add_argument("--out", type=output_file(".pt"), required=True, help="weights file to write (checkpoint: OUT.ckpt)")
    p.add_argument("--config", help="recipe file (default: configs/<detector>.yaml); the flags below override it")
    p.add_argument("--epochs", type=positive_int)
    p.add_argument("--batch-size", type=positive_int, help="examples per step (images; Multi-Modal: crops)")
    p.add_argument("--seed", type=seed)
    p.add_argument("--threads", type=positive_int, help="torch CPU threads (default: torch's)")
    add_device_argument(p, "the training", torchrun=True)
    p.add_argument("--loader-workers", type=nonnegative_int, default=0,
                   help="processes reading the training examples (default 0: this one, keeping them in memory)")
    p.set_defaults(func=_train)

    p = evaluate.add_parser("detector", help="rectangle accuracy of GNet or a competing detector (the latter "
                                             "told where each object is by its true instance mask)")
    p.add_argument("--detector", required=True, choices=("gnet", *DETECTORS))
    p.add_argument("--data", required=True, help="data set directory")
    p.add_argument("--split", default="test", choices=("test", "val", "all"),
                   help="test (default: the held-out figures), val (for choosing) or all")
    p.add_argument("--weights", help="the detector's weights (default: models/weights/<detector>.pt; for gnet "
                                     "the shipped models/weights/gnet_<input>.pt)")
    p.add_argument("--input", default="rgbd", choices=("rgbd", "rgb"),
                   help="gnet only: which shipped GNet when --weights is left out")
    p.add_argument("--json", type=output_file(".json"), required=True, help="metrics file to write")
    add_device_argument(p, "the network", note="decoding: the CPU")
    p.set_defaults(func=_eval)
