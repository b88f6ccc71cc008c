"""GNet's `v2c` subcommands: `data gnet`, `train gnet`, `eval gnet` and `detect`."""

from __future__ import annotations

import argparse
import json

from v2c_drake.apps.arguments import (IMAGE_COUNT, add_device_argument, checked_output, nonnegative_int,
                                      output_file, output_folder, positive_int, seed, shift_names)
from v2c_drake.paths import CONFIGS_DIR, gnet_weights, resolve

# `train gnet`'s choices: gnet.train's INPUT_CHANNELS, ARCHS and OPTIMIZER_DEFAULTS (which import torch)
GNET_INPUTS, GNET_ARCHS, GNET_OPTIMIZERS = ("rgbd", "rgb"), ("slim", "paper"), ("adam", "sgd")



def _data(args: argparse.Namespace) -> None:
    from v2c_drake.parallel import check_workers, parse_shard
    from v2c_drake.apps.gnet_data import generate_dataset

    shard, workers = parse_shard(args.shard), check_workers(args.workers)
    rendered, skipped = generate_dataset(args.out, args.images, args.seed, shard, workers=workers,
                                         shifts=args.shift)
    print(f"Wrote {rendered} images to {args.out} (skipped {skipped} already complete; "
          f"shard {shard[0]}/{shard[1]} of {args.images}, seed {args.seed}"
          + (f"; held-out shifts {', '.join(args.shift)}" if args.shift else "") + ")")


def _train(args: argparse.Namespace) -> None:
    import torch

    from v2c_drake.gnet.train import GNetRecipe, override, train
    from v2c_drake.shifts import refuse_shifted
    from v2c_drake.kit.distributed import is_main_process
    from v2c_drake.kit.recipes import load_recipe

    refuse_shifted(args.data)
    default = CONFIGS_DIR / f"gnet_{args.input or 'rgbd'}.yaml"  # the shipped network's
    config = resolve(args.config) if args.config else default
    recipe = override(load_recipe(config, GNetRecipe), input=args.input, arch=args.arch, epochs=args.epochs,
                      classifier_epochs=args.classifier_epochs, batch_size=args.batch_size, seed=args.seed,
                      optimizer=args.optimizer, init=args.init, split_by_category=args.split_by_category)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    out = args.out or checked_output(f"out/gnet_{recipe.model.input}.pt", ".pt")
    history = train(args.data, out, recipe, device=args.device, loader_workers=args.loader_workers)
    if not is_main_process():
        return
    joint = [h for h in history if h["phase"] == "joint"][-1]
    stage = [h for h in history if h["phase"] == "classifier"]
    tail = f", val crop accuracy {stage[-1]['crop_accuracy']:.4f}" if stage else ""
    print(f"Saved GNet-{recipe.model.input.upper()} to {out} after {joint['epoch']} epochs"
          f"{f' + {len(stage)} classifier epochs' if stage else ''}: loss {joint['loss']:.4f}, "
          f"val foreground IoU {joint['val_foreground_iou']:.4f}{tail}, "
          f"{sum(h['seconds'] for h in history) / 60:.1f} min training (recipe {config})")


def _eval(args: argparse.Namespace) -> None:
    from v2c_drake.apps.gnet_eval import evaluate, format_table
    from v2c_drake.data.verify import check_gnet_split
    from v2c_drake.gnet.model import GNet
    from v2c_drake.io import write_text_atomic
    from v2c_drake.kit.devices import resolve_device

    device = resolve_device(args.device)
    check_gnet_split(args.data, args.split, progress=False)  # a missing or broken set or split: before any work
    weights = resolve(args.weights) if args.weights else gnet_weights(args.input)
    model = GNet.load(weights).to(device)
    result = evaluate(model, args.data, args.split)
    print(format_table(result))
    write_text_atomic(args.json, json.dumps(result, indent=2) + "\n")
    print(f"Wrote {args.json}")


def _detect(args: argparse.Namespace) -> None:
    from v2c_drake.apps.detect import detect_and_draw

    weights = resolve(args.weights) if args.weights else gnet_weights(args.input)
    grasps = detect_and_draw(args.source, args.out, weights, args.device)
    for g in grasps:
        print(f"  {g.label:<14} score {g.score:.2f}  centre ({g.x:6.1f}, {g.y:6.1f}) px  "
              f"theta {g.theta:+.2f} rad  {g.width:5.1f} x {g.height:5.1f} px")
    print(f"Found {len(grasps)} objects; wrote {args.out}")


def add_commands(data, train, evaluate, commands) -> None:
    """Adds `data gnet`, `train gnet`, `eval gnet` and `detect` to the `v2c` parser."""
    p = data.add_parser("gnet", help="synthetic RGBD table scenes with labels for GNet")
    p.add_argument("--out", type=output_folder, required=True, help="directory to write (resumes if it exists)")
    p.add_argument("--images", type=IMAGE_COUNT, required=True, help="number of images in the set")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--shard", help="i/n: render only images i, i+n, i+2n, ... (same files as one run)")
    p.add_argument("--workers", type=positive_int, help="processes rendering at once (default: one per core)")
    p.add_argument("--shift", type=shift_names("gnet"), default=(),
                   help="NAME[,NAME]: render under held-out shifts (camera, lighting, table, scale, clutter, "
                        "noise; v2c_drake/shifts.py), for evaluation only (training refuses the set)")
    p.set_defaults(func=_data)

    p = train.add_parser("gnet", help="train GNet (SegNet + classifier) on a `v2c data gnet` set by a recipe")
    p.add_argument("--config", help="recipe file (default: configs/gnet_<input>.yaml, the shipped "
                                    "network's); the flags below override its values")
    p.add_argument("--data", required=True, help="data set directory")
    p.add_argument("--out", type=output_file(".pt"),
                   help="weights file to write (default out/gnet_<input>.pt; checkpoint: OUT.ckpt)")
    p.add_argument("--input", choices=GNET_INPUTS, help="rgbd (default) or rgb")
    p.add_argument("--arch", choices=GNET_ARCHS,
                   help="SegNet's widths: slim (the shipped networks', for CPUs) or paper (VGG16's, for a "
                        "GPU); default: the recipe's")
    p.add_argument("--epochs", type=positive_int, help="joint epochs of every stage")
    p.add_argument("--classifier-epochs", type=nonnegative_int,
                   help="classifier epochs (the classifier alone on the SegNet's own clusters) of every stage")
    p.add_argument("--batch-size", type=positive_int)
    p.add_argument("--seed", type=seed)
    p.add_argument("--optimizer", choices=GNET_OPTIMIZERS,
                   help="adam (the shipped weights: AdamW, lr 2e-3) or sgd (the paper's: "
                        "lr 0.05, momentum 0.9, weight decay 5e-4)")
    p.add_argument("--init", help="GNet weights to start from (fine-tuning) instead of random weights")
    p.add_argument("--split-by-category", action=argparse.BooleanOptionalAction,
                   help="take clusters per predicted category (touching objects stay apart)")
    p.add_argument("--threads", type=positive_int, help="torch CPU threads (default: torch's)")
    add_device_argument(p, "the training", torchrun=True)
    p.add_argument("--loader-workers", type=nonnegative_int, default=0,
                   help="DataLoader worker processes reading the training images (default 0: this process, "
                        "keeping them in memory; more read them again each epoch, in the same batches)")
    p.set_defaults(func=_train)

    p = evaluate.add_parser("gnet", help="foreground IoU, class and rectangle accuracy of GNet")
    p.add_argument("--data", required=True, help="data set directory")
    p.add_argument("--weights", help="GNet weights (default: models/weights/gnet_<input>.pt)")
    p.add_argument("--input", default="rgbd", choices=("rgbd", "rgb"),
                   help="which shipped weights when --weights is left out")
    p.add_argument("--split", default="test", choices=("test", "val", "all"),
                   help="test (default: the held-out figures), val (for choosing) or all")
    p.add_argument("--json", type=output_file(".json"), required=True, help="metrics file to write")
    add_device_argument(p, "the networks")
    p.set_defaults(func=_eval)

    p = commands.add_parser("detect", help="draw GNet's grasp rectangles and labels on an image")
    p.add_argument("source", help="scenario YAML (renders its robot camera) or an RGB PNG "
                                  "(with NAME_depth.png beside it for rgbd, if present)")
    p.add_argument("--out", type=output_file(".png"), required=True, help="PNG to write")
    p.add_argument("--weights", help="GNet weights (default: models/weights/gnet_<input>.pt)")
    p.add_argument("--input", default="rgbd", choices=("rgbd", "rgb"),
                   help="which shipped weights when --weights is left out")
    add_device_argument(p, "the networks")
    p.set_defaults(func=_detect)
