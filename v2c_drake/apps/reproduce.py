"""`v2c reproduce --out DIR [--quick]`: every shipped network and results table from nothing.

The steps, in order, each one `v2c` command (the same a user types; ``steps`` lists them):

1. the data: ``data gnet`` (5,160 images) and ``data demos`` twice (4,000 clips of the station's
   ranges and 4,000 of the wide ones);
2. the networks, each from its recipe in ``configs/``: GNet-RGB, GNet-RGBD, the four competing
   grasp detectors, the frame encoder, CNet and V2C, into ``DIR/weights/``;
3. the evaluations, with those weights: GNet held out (``eval gnet``), Table I (``eval
   detector`` for GNet-RGBD and the four competing detectors, which step 2 also trains), the
   grasp trials (``eval grasp``: oracle, GNet-RGBD, GNet-RGB and each detector), the captions
   (``eval caption``), the imitation trials (``eval tasks``) and the shift suite (``eval
   shifts``), into ``DIR/results/*.json``;
4. the tables: ``DIR/results.json`` (every report) and ``DIR/results.md`` (Markdown tables).

A step whose output exists is skipped, and the training commands resume from their checkpoints,
so running the same command again after an interruption goes on where it stopped. ``--quick``
runs every step at a tiny size (24 images, 24 clips, one epoch, 12 grasp trials, 2 tasks, the
shift suite on two shifts at a few items each): a test of the pipeline, not of the figures, in
about 5 minutes on 2 cores.

Every step uses the networks this run trains: the caption models' VDM masks come from its
GNet-RGB, the imitation and shift steps run its GNet-RGBD, frame encoder, CNet and V2C.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import time
from collections.abc import Callable

from v2c_drake.detectors import DETECTORS, TITLES
from v2c_drake.errors import InputError
from v2c_drake.io import write_text_atomic
from v2c_drake.paths import CONFIGS_DIR


@dataclasses.dataclass(frozen=True)
class Sizes:
    """How big each step is: the full run's sizes, or ``QUICK``'s."""

    images: int = 5160
    clips: int = 4000
    epochs: int | None = None  # None: each recipe's own
    classifier_epochs: int | None = None
    grasp_trials: int = 120
    tasks: int = 20
    # the shift suite: None for `eval shifts`' own defaults, else its --images, --grasp-trials,
    # --clips, --tasks, and the shifts (empty: all)
    shift_sizes: tuple[int, int, int, int] | None = None
    shifts: str = ""


QUICK = Sizes(images=24, clips=24, epochs=1, classifier_epochs=1, grasp_trials=12, tasks=2,
              shift_sizes=(4, 1, 2, 1), shifts="camera,lighting")


@dataclasses.dataclass(frozen=True)
class Step:
    """One `v2c` command line and the file or folder whose presence means it is done."""

    name: str
    argv: list[str]
    output: pathlib.Path


def steps(out: pathlib.Path, sizes: Sizes, device: str = "auto") -> list[Step]:
    """Every step of a reproduction into ``out``, in order; the networks train and evaluate on
    ``device`` (the simulations of the trials run on the CPU)."""
    data, weights, results = out / "data", out / "weights", out / "results"
    dev = ["--device", device]
    gnet, demos, demos_wide = data / "gnet", data / "demos", data / "demos_wide"
    epochs = [] if sizes.epochs is None else ["--epochs", str(sizes.epochs)]
    classifier = ([] if sizes.classifier_epochs is None
                  else ["--classifier-epochs", str(sizes.classifier_epochs)])
    w = {name: weights / f"{name}.pt"
         for name in ("gnet_rgb", "gnet_rgbd", "frame_encoder", "cnet", "v2c", *DETECTORS)}
    r = lambda name: results / f"{name}.json"  # noqa: E731
    return [
        Step("data_gnet", ["data", "gnet", "--out", str(gnet), "--images", str(sizes.images),
                           "--seed", "0"], gnet / "done"),
        Step("data_demos", ["data", "demos", "--out", str(demos), "--clips", str(sizes.clips),
                            "--seed", "0"], demos / "done"),
        Step("data_demos_wide", ["data", "demos", "--out", str(demos_wide), "--clips", str(sizes.clips),
                                 "--seed", "1", "--ranges", "wide"], demos_wide / "done"),
        *[Step(f"train_gnet_{kind}", ["train", "gnet", "--config", str(CONFIGS_DIR / f"gnet_{kind}.yaml"),
                                      "--data", str(gnet), "--out", str(w[f"gnet_{kind}"]),
                                      *epochs, *classifier, *dev], w[f"gnet_{kind}"])
          for kind in ("rgb", "rgbd")],
        *[Step(f"train_{name}", ["train", "detector", "--detector", name,
                                 "--config", str(CONFIGS_DIR / f"{name}.yaml"), "--data", str(gnet),
                                 "--out", str(w[name]), *epochs, *dev], w[name]) for name in DETECTORS],
        Step("train_encoder", ["train", "encoder", "--config", str(CONFIGS_DIR / "frame_encoder.yaml"),
                               "--data", str(demos), str(demos_wide), "--out", str(w["frame_encoder"]),
                               "--masker-weights", str(w["gnet_rgb"]), *epochs, *dev],
             w["frame_encoder"]),
        *[Step(f"train_{model}", ["train", "cnet", "--config", str(CONFIGS_DIR / f"{model}.yaml"),
                                  "--data", str(demos), str(demos_wide), "--encoder", str(w["frame_encoder"]),
                                  "--masker-weights", str(w["gnet_rgb"]), "--out", str(w[model]), *epochs, *dev],
             w[model])
          for model in ("cnet", "v2c")],
        *[Step(f"eval_gnet_{kind}", ["eval", "gnet", "--data", str(gnet), "--input", kind,
                                     "--weights", str(w[f"gnet_{kind}"]), "--json", str(r(f"gnet_{kind}")), *dev],
               r(f"gnet_{kind}")) for kind in ("rgbd", "rgb")],
        Step("eval_detector_gnet", ["eval", "detector", "--detector", "gnet", "--data", str(gnet),
                                    "--weights", str(w["gnet_rgbd"]), "--json", str(r("detector_gnet")), *dev],
             r("detector_gnet")),
        *[Step(f"eval_detector_{name}", ["eval", "detector", "--detector", name, "--data", str(gnet),
                                         "--weights", str(w[name]), "--json", str(r(f"detector_{name}")), *dev],
               r(f"detector_{name}")) for name in DETECTORS],
        Step("eval_grasp_oracle", ["eval", "grasp", "--trials", str(sizes.grasp_trials), "--seed", "0",
                                   "--perception", "oracle", "--json", str(r("grasp_oracle")), *dev],
             r("grasp_oracle")),
        *[Step(f"eval_grasp_gnet_{kind}", ["eval", "grasp", "--trials", str(sizes.grasp_trials),
                                           "--seed", "0", "--perception", "gnet", "--input", kind,
                                           "--weights", str(w[f"gnet_{kind}"]),
                                           "--json", str(r(f"grasp_gnet_{kind}")), *dev],
               r(f"grasp_gnet_{kind}")) for kind in ("rgbd", "rgb")],
        *[Step(f"eval_grasp_{name}", ["eval", "grasp", "--trials", str(sizes.grasp_trials), "--seed", "0",
                                      "--perception", name, "--weights", str(w[name]),
                                      "--json", str(r(f"grasp_{name}")), *dev], r(f"grasp_{name}"))
          for name in DETECTORS],
        Step("eval_caption", ["eval", "caption", "--data", str(demos), "--split", "test",
                              "--cnet-weights", str(w["cnet"]), "--v2c-weights", str(w["v2c"]),
                              "--encoder", str(w["frame_encoder"]), "--masker-weights", str(w["gnet_rgb"]),
                              "--json", str(r("captions")), *dev],
             r("captions")),
        Step("eval_tasks", ["eval", "tasks", "--tasks", str(sizes.tasks), "--seed", "0",
                            "--captioner", "cnet", "--perception", "gnet",
                            "--grasp-weights", str(w["gnet_rgbd"]), "--caption-weights", str(w["cnet"]),
                            "--encoder", str(w["frame_encoder"]), "--masker-weights", str(w["gnet_rgb"]),
                            "--json", str(r("tasks_cnet_gnet")), *dev], r("tasks_cnet_gnet")),
        Step("eval_shifts", ["eval", "shifts", "--json", str(r("shifts")), "--work", str(out / "shifts_work"),
                             *_shift_sizes(sizes), "--gnet-weights", str(w["gnet_rgbd"]),
                             "--cnet-weights", str(w["cnet"]), "--v2c-weights", str(w["v2c"]),
                             "--encoder", str(w["frame_encoder"]), "--masker-weights", str(w["gnet_rgb"]), *dev],
             r("shifts")),
    ]


def _shift_sizes(sizes: Sizes) -> list[str]:
    """`eval shifts`' size and shift flags for ``sizes``."""
    flags = []
    if sizes.shift_sizes is not None:
        for flag, value in zip(("--images", "--grasp-trials", "--clips", "--tasks"), sizes.shift_sizes):
            flags += [flag, str(value)]
    return flags + (["--shift", sizes.shifts] if sizes.shifts else [])


def run(out: str | pathlib.Path, quick: bool, main: Callable[[list[str]], int],
        stop_after: str | None = None, log=print, device: str = "auto") -> dict:
    """Runs the steps not yet done (``main`` is the `v2c` command's), then writes the tables;
    with ``stop_after`` a step's name, stops after it (and writes no tables). Returns
    {step name: "done" | "ran (N s)"}."""
    out = pathlib.Path(out)
    plan = steps(out, QUICK if quick else Sizes(), device)
    names = [s.name for s in plan]
    if stop_after is not None and stop_after not in names:
        raise InputError(f"--stop-after {stop_after!r}: allowed {', '.join(names)}")
    record = {}
    for step in plan:
        if step.output.exists():
            record[step.name] = "done"
            log(f"[{step.name}] done already ({step.output})")
        else:
            log(f"[{step.name}] v2c {' '.join(step.argv)}")
            start = time.perf_counter()
            status = main(step.argv)
            if status != 0:
                raise InputError(f"step {step.name} failed (exit {status}); fix it and run "
                                 f"`v2c reproduce` again to go on from there")
            if step.name.startswith("data_"):  # a data set is done when its generator returns
                write_text_atomic(step.output, "complete\n")
            record[step.name] = f"ran ({time.perf_counter() - start:.0f} s)"
        if step.name == stop_after:
            return record
    write_tables(out)
    return record


def write_tables(out: pathlib.Path) -> None:
    """``out/results.json`` (every evaluation's report by name) and ``out/results.md``."""
    results = {p.stem: json.loads(p.read_text()) for p in sorted((out / "results").glob("*.json"))}
    write_text_atomic(out / "results.json", json.dumps(results, indent=2) + "\n")
    write_text_atomic(out / "results.md", markdown(results))


def _figure(value) -> str:
    """A metric for a table: three decimals, "-" where it is undefined (None: nothing to count)."""
    return "-" if value is None else f"{value:.3f}"


def _points(drop: float) -> str:
    """A drop from nominal as the signed change in points: 25.0 -> "-25", 0.0 -> "+0" (never "-0")."""
    return f"{round(-drop):+d}"  # a whole number of points, so no negative zero


def _is_metric(value) -> bool:
    """A report entry that is a figure (a number, or None where undefined), not a name or count
    list: the caption report's "model" is a name."""
    return value is None or (isinstance(value, (int, float)) and not isinstance(value, bool))


def markdown(results: dict) -> str:
    """The results as Markdown tables: GNet held out, grasp trials, captions, imitation."""
    lines = ["# Reproduced results", ""]
    gnet = [(k, results[f"gnet_{k}"]) for k in ("rgbd", "rgb") if f"gnet_{k}" in results]
    if gnet:
        lines += ["## GNet, held-out images", "",
                  "| | " + " | ".join(f"GNet-{k.upper()}" for k, _ in gnet) + " |",
                  "|---|" + "---|" * len(gnet)]
        for key in ("foreground_iou", "rectangle_accuracy", "rectangle_accuracy_strict", "class_accuracy"):
            lines.append(f"| {key} | " + " | ".join(_figure(r[key]) for _, r in gnet) + " |")
        lines.append("")
    grasp = [(name, results[f"grasp_{name}"]) for name in ("oracle", "gnet_rgbd", "gnet_rgb")
             if f"grasp_{name}" in results]
    if grasp:
        lines += ["## Grasp trials", "", "| grasps | successes |", "|---|---|"]
        lines += [f"| {name} | {r['successes']}/{r['trials']} |" for name, r in grasp]
        lines.append("")
    table_one = [(title, results.get(f"detector_{key}"), results.get(f"grasp_{grasp}"))
                 for key, grasp, title in [("gnet", "gnet_rgbd", "GNet-RGBD"),
                                           *[(name, name, TITLES[name]) for name in DETECTORS]]]
    if any(d or g for _, d, g in table_one):
        lines += ["## Table I: grasp detectors", "",
                  "| detector | rectangle accuracy | strict | grasp trials | ms per image |",
                  "|---|---|---|---|---|"]
        for title, d, g in table_one:
            trials = f"{g['successes']}/{g['trials']}" if g else "-"
            ms = f"{d['ms_per_image']:.0f}" if d else "-"
            accuracy = [_figure(d[key]) if d else "-"
                        for key in ("rectangle_accuracy", "rectangle_accuracy_strict")]
            lines.append(f"| {title} | {accuracy[0]} | {accuracy[1]} | {trials} | {ms} |")
        lines.append("")
    if "captions" in results:
        c = results["captions"]
        lines += [f"## Captions ({c['clips']} {c['split']} clips)", "", "| metric | CNet | V2C |",
                  "|---|---|---|"]
        lines += [f"| {key} | {_figure(c['cnet'][key])} | {_figure(c['v2c'][key])} |"
                  for key, value in c["cnet"].items() if _is_metric(value)]
        lines.append("")
    if "tasks_cnet_gnet" in results:
        t = results["tasks_cnet_gnet"]
        lines += ["## Imitation", "", "| captioner + grasps | successes |", "|---|---|",
                  f"| CNet + GNet-RGBD | {t['successes']}/{t['tasks']} |", ""]
    if "shifts" in results:
        s = results["shifts"]
        columns = list(next(iter(s["figures"].values())))
        lines += ["## Shift suite (drop from nominal in points)", "",
                  "| condition | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
        for condition, row in s["figures"].items():
            drops = s["drops"].get(condition, {})
            cells = [_figure(row[c]) + ("" if drops.get(c) is None else f" ({_points(drops[c])})") for c in columns]
            lines.append(f"| {condition} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"
