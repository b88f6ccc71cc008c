"""The captioning capability's subcommands: `v2c data demos`, `v2c train encoder|cnet`,
`v2c eval caption` and `v2c caption VIDEO`."""

from __future__ import annotations

import argparse
import json

from v2c_drake.apps.arguments import (CLIP_COUNT, add_device_argument, checked_output, output_file,
                                      output_folder, positive_int, seed, shift_names)
from v2c_drake.cnet.maskers import MASKERS
from v2c_drake.paths import CONFIGS_DIR, SHIPPED_WEIGHTS, resolve

DEFAULT_ENCODER = str(SHIPPED_WEIGHTS["frame_encoder"])
BACKBONE_NAMES = ("ours", "vgg16", "inception_v3")  # cnet.backbones.BACKBONES (which imports torch)
MODEL_NAMES = ("cnet", "cnet_map", "v2c")  # cnet.model.MODELS
RANGE_NAMES = ("station", "wide")  # shifts.DEMO_RANGES (which imports pydrake)
RECTIFY = ("none", "recorded", "board")  # caption_eval.RECTIFY (which imports torch)


def _demos(args: argparse.Namespace) -> None:
    from v2c_drake.parallel import check_workers, parse_shard
    from v2c_drake.apps.demo_data import generate_demos

    shard, workers = parse_shard(args.shard), check_workers(args.workers)
    summary = generate_demos(args.out, args.clips, args.seed, shard, workers=workers, shifts=args.shift,
                             ranges=args.ranges)
    print(f"Rendered {summary.rendered} clips ({summary.skipped} already done) in "
          f"{summary.wall_s:.1f} s ({summary.clips_per_s:.2f} clips/s); "
          f"{args.out}: " + ", ".join(f"{name} {count}" for name, count in summary.splits.items()) + " clips")


def _train_encoder(args: argparse.Namespace) -> None:
    from v2c_drake.cnet.train import EncoderRecipe, train_encoder
    from v2c_drake.shifts import refuse_shifted
    from v2c_drake.kit.distributed import is_main_process
    from v2c_drake.kit.recipes import load_recipe, with_flags

    for folder in args.data:
        refuse_shifted(folder)
    config = resolve(args.config) if args.config else CONFIGS_DIR / "frame_encoder.yaml"
    recipe = with_flags(load_recipe(config, EncoderRecipe), epochs=args.epochs, seed=args.seed,
                        masker=args.masker, masker_weights=args.masker_weights)
    result = train_encoder(args.data, args.out, recipe, device=args.device)
    if not is_main_process():
        return
    print(f"Frame encoder: {result['samples']} samples, {result['epochs']} epochs, final loss "
          f"{result['loss']:.4f}, {result['wall_s']:.0f} s; masks: {result['masker']}; "
          f"wrote {args.out} (recipe {config})")


def _train_cnet(args: argparse.Namespace) -> None:
    from v2c_drake.cnet.model import with_backbone, with_model
    from v2c_drake.cnet.train import CaptionRecipe, train_caption_model
    from v2c_drake.shifts import refuse_shifted
    from v2c_drake.kit.distributed import is_main_process
    from v2c_drake.kit.recipes import load_recipe, with_flags

    for folder in args.data:
        refuse_shifted(folder)
    config = resolve(args.config) if args.config else CONFIGS_DIR / f"{args.model or 'cnet'}.yaml"
    recipe = load_recipe(config, CaptionRecipe)
    model = recipe.model if args.model is None else with_model(recipe.model, args.model)
    if args.backbone is not None:
        model = with_backbone(model, args.backbone)
    recipe = with_flags(recipe, model=model, epochs=args.epochs, seed=args.seed, encoder=args.encoder,
                        backbone_weights=args.backbone_weights, masker=args.masker,
                        masker_weights=args.masker_weights)
    out = args.out or checked_output(f"out/{recipe.name}.pt", ".pt")
    result = train_caption_model(args.data, out, recipe, device=args.device)
    if not is_main_process():
        return
    print(f"{recipe.name}: {result['clips']} training clips, {result['epochs']} epochs, final loss "
          f"{result['loss']:.4f}, {result['wall_s']:.0f} s; masks: {result['masker']}; wrote {out} "
          f"(recipe {config})")


def _eval_caption(args: argparse.Namespace) -> None:
    from v2c_drake.apps.caption_eval import evaluate_captions, format_table
    from v2c_drake.data.verify import check_demo_split
    from v2c_drake.kit.devices import resolve_device

    device = resolve_device(args.device)
    check_demo_split(args.data, args.split, progress=False)  # a missing or broken clip: before any work
    results = evaluate_captions(args.data, split=args.split, cnet_weights=args.cnet_weights,
                                v2c_weights=args.v2c_weights, encoder_weights=args.encoder,
                                masker=args.masker, device=device, backbone_weights=args.backbone_weights,
                                masker_weights=args.masker_weights, rectify=args.rectify)
    print(format_table(results))
    if args.json:
        from v2c_drake.io import write_text_atomic

        write_text_atomic(args.json, json.dumps(results, indent=2) + "\n")
        print(f"Wrote {args.json}")


def _caption(args: argparse.Namespace) -> None:
    from v2c_drake.cnet.inference import caption_video
    from v2c_drake.kit.devices import resolve_device

    device = resolve_device(args.device)
    print(caption_video(args.video, weights=args.weights, encoder_weights=args.encoder,
                        masker=args.masker, device=device, backbone_weights=args.backbone_weights,
                        masker_weights=args.masker_weights))


_MASKER_HELP = ("colour masks for the VDM: gnet (GNet-RGB, models/weights/gnet_rgb.pt; "
                "default) or ground_truth (the clip's rendered instance masks)")
_TRAIN_MASKER_HELP = ("colour masks for the VDM: gnet (GNet-RGB, models/weights/gnet_rgb.pt) or "
                      "ground_truth (the clip's rendered instance masks); default: the recipe's (gnet)")


_MASKER_WEIGHTS_HELP = ("GNet-RGB weights of the gnet masker (default "
                        "models/weights/gnet_rgb.pt, the shipped ones)")
_BACKBONE_WEIGHTS_HELP = ("the ImageNet weights (torchvision-format state dict) of the VGG16 or "
                          "Inception-v3 backbone a caption model was trained with (not needed for "
                          "the frame encoder, or for a seeded random initialisation)")


def add_commands(data, train, evaluate, commands) -> None:
    """Adds `data demos`, `train encoder`, `train cnet`, `eval caption` and `caption`."""
    demos = data.add_parser("demos", help="render synthetic human demonstration clips")
    demos.add_argument("--out", type=output_folder, required=True, help="data set folder")
    demos.add_argument("--clips", type=CLIP_COUNT, required=True, help="number of clips N")
    demos.add_argument("--seed", type=seed, default=0, help="data set seed (default 0)")
    demos.add_argument("--shard", help="i/n: render only clips with index %% n == i")
    demos.add_argument("--workers", type=positive_int,
                       help="processes rendering at once (default: one per core)")
    demos.add_argument("--shift", type=shift_names("caption"), default=(),
                       help="NAME[,NAME]: render under held-out shifts (demo_camera, lighting, table, noise, "
                            "speed, hand; v2c_drake/shifts.py), for evaluation only (training refuses the set)")
    demos.add_argument("--ranges", choices=RANGE_NAMES, default="station",
                       help="training ranges: station (default; the evaluation sets and the first training "
                            "set) or wide (the caption networks' second training set; v2c_drake/shifts.py)")
    demos.set_defaults(func=_demos)

    encoder = train.add_parser("encoder", help="pre-train the frame encoder on demo frames by a recipe")
    encoder.add_argument("--config", help="recipe file (default: configs/frame_encoder.yaml, the shipped "
                                          "encoder's); the flags below override its values")
    encoder.add_argument("--data", required=True, nargs="+", metavar="DIR",
                         help="data set folders (v2c data demos), their training splits joined")
    encoder.add_argument("--out", type=output_file(".pt"), default="out/frame_encoder.pt",
                         help="weights file (default out/frame_encoder.pt; checkpoint: OUT.ckpt)")
    encoder.add_argument("--epochs", type=positive_int)
    encoder.add_argument("--seed", type=seed)
    encoder.add_argument("--masker", choices=MASKERS, help=_TRAIN_MASKER_HELP)
    encoder.add_argument("--masker-weights", help=_MASKER_WEIGHTS_HELP + "; default: the recipe's")
    add_device_argument(encoder, "the training", torchrun=True)
    encoder.set_defaults(func=_train_encoder)

    cnet = train.add_parser("cnet", help="train CNet or the V2C baseline on demo clips by a recipe")
    cnet.add_argument("--config", help="recipe file (default: configs/<model>.yaml, the shipped "
                                       "network's); the flags below override its values")
    cnet.add_argument("--data", required=True, nargs="+", metavar="DIR",
                      help="data set folders (v2c data demos), their training splits joined; the first's val "
                           "split is reported after each epoch")
    cnet.add_argument("--model", choices=MODEL_NAMES, help="cnet (default; the VDM views), cnet_map (the paper's "
                      "whole VDM) or v2c (no VDM); default recipe configs/<model>.yaml")
    cnet.add_argument("--out", type=output_file(".pt"),
                      help="weights file (default out/<model>.pt; checkpoint: OUT.ckpt)")
    cnet.add_argument("--epochs", type=positive_int)
    cnet.add_argument("--seed", type=seed)
    cnet.add_argument("--encoder", help="frame encoder weights (trained first if missing; default "
                                        "the recipe's, models/weights/frame_encoder.pt)")
    cnet.add_argument("--backbone", choices=BACKBONE_NAMES,
                      help="the frame features' network: ours (default: the frame encoder), vgg16 or "
                           "inception_v3 (frozen; the caption model's feature widths follow it)")
    cnet.add_argument("--backbone-weights",
                      help="torchvision-format ImageNet state dict for --backbone vgg16 or inception_v3 "
                           "(default: a seeded random initialisation; nothing is downloaded)")
    cnet.add_argument("--masker", choices=MASKERS, help=_TRAIN_MASKER_HELP)
    cnet.add_argument("--masker-weights", help=_MASKER_WEIGHTS_HELP + "; default: the recipe's")
    add_device_argument(cnet, "the training", torchrun=True)
    cnet.set_defaults(func=_train_cnet)

    caption_eval = evaluate.add_parser("caption", help="CNet and V2C side by side (Table II)")
    caption_eval.add_argument("--data", required=True, help="data set folder (v2c data demos)")
    caption_eval.add_argument("--split", choices=("test", "val", "all"), default="test",
                              help="test (default: the held-out figures), val (for choosing) or all")
    caption_eval.add_argument("--json", type=output_file(".json"),
                              help="write {'cnet': {...}, 'v2c': {...}} here")
    caption_eval.add_argument("--cnet-weights", default=str(SHIPPED_WEIGHTS["cnet"]))
    caption_eval.add_argument("--v2c-weights", default=str(SHIPPED_WEIGHTS["v2c"]))
    caption_eval.add_argument("--encoder", default=DEFAULT_ENCODER)
    caption_eval.add_argument("--backbone-weights", help=_BACKBONE_WEIGHTS_HELP)
    caption_eval.add_argument("--masker", choices=MASKERS, default="gnet", help=_MASKER_HELP)
    caption_eval.add_argument("--masker-weights", help=_MASKER_WEIGHTS_HELP)
    add_device_argument(caption_eval, "the backbone and the caption models", note="GNet-RGB's masks: the CPU")
    caption_eval.add_argument("--rectify", choices=RECTIFY, default="none",
                              help="warp each clip to the table seen from above by its camera's pose first: "
                                   "recorded (the pose it was filmed from), board (the pose the calibration "
                                   "board gives); default none (the frames as filmed)")
    caption_eval.set_defaults(func=_eval_caption)

    caption = commands.add_parser("caption", help="caption a demonstration video file")
    caption.add_argument("video", help="mp4 or avi file")
    caption.add_argument("--weights", default=str(SHIPPED_WEIGHTS["cnet"]),
                         help="CNet or V2C weights (default models/weights/cnet.pt)")
    caption.add_argument("--encoder", default=DEFAULT_ENCODER)
    caption.add_argument("--backbone-weights", help=_BACKBONE_WEIGHTS_HELP)
    caption.add_argument("--masker", choices=MASKERS, default="gnet", help=_MASKER_HELP)
    caption.add_argument("--masker-weights", help=_MASKER_WEIGHTS_HELP)
    add_device_argument(caption, "the backbone and the caption model", note="GNet-RGB's masks: the CPU")
    caption.set_defaults(func=_caption)
