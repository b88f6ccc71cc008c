"""`v2c eval shifts`: every figure under each held-out shift, beside nominal (issue 17).

For the nominal world and each shift of ``v2c_drake.shifts`` (all of them unless ``shifts``
names some), the figures the shift reaches (``Shift.figures``; the others are "-"):

- ``gnet``: GNet-RGBD's rectangle and class accuracy (``gnet_eval.evaluate``) on ``images``
  images rendered under the shift (`v2c data gnet --shift`; every image of the set counts),
- ``grasp``: the grasp trials with GNet-RGBD (``grasp_trials.run_grasp_trials``),
- ``caption``: caption exact and BLEU_4 of CNet and V2C (``caption_eval.evaluate_captions``)
  on ``clips`` clips rendered under the shift (`v2c data demos --shift`; every clip counts),
- ``imitation``: the imitation trials with CNet + GNet-RGBD (``task_trials.run_task_trials``),
  with the stage of each failure (caption, interpreter, ...) and the failed seeds.

The networks are the shipped ones unless ``SuiteWeights`` names others (a work folder remembers
the weights it was measured with, in ``weights.json``, and refuses others). The data sets use
seed ``DATA_SEED_OFFSET + seed``, which no training set uses; the trials use
``seed`` as `v2c eval grasp` and `v2c eval tasks` do. Each (condition, figure) step writes its
result to ``<work>/results/<condition>.<figure>.json`` atomically and is skipped when that file
exists, so an interrupted suite resumes; ``shard`` (i, n) runs steps i, i + n, ... only (the
shards share the work folder). The report (``write_report``) is the table of every result
present: condition x figure, with the drop from nominal in points.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import time

from v2c_drake.errors import InputError
from v2c_drake.io import write_text_atomic
from v2c_drake.shifts import FIGURES, SHIFT_NAMES, SHIFTS

DATA_SEED_OFFSET = 1000  # the suite's data sets: seed 1000 + seed (the training sets use small seeds)
# The columns of the table: (figure, key in its result, heading)
COLUMNS = (("gnet", "rectangle_accuracy", "GNet rect"), ("gnet", "class_accuracy", "GNet class"),
           ("grasp", "success_rate", "grasp"), ("caption", "cnet_exact", "CNet exact"),
           ("caption", "cnet_bleu4", "CNet B4"), ("caption", "v2c_exact", "V2C exact"),
           ("caption", "v2c_bleu4", "V2C B4"), ("imitation", "success_rate", "imitation"))


@dataclasses.dataclass(frozen=True)
class SuiteSize:
    """How much of each figure the suite measures per condition, and the seed."""

    images: int = 100
    grasp_trials: int = 24
    clips: int = 60
    tasks: int = 24
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class SuiteWeights:
    """The weight files the suite measures (None: the shipped ones): GNet-RGBD, CNet, V2C, and
    the frame encoder and GNet-RGB masker the caption models were trained with."""

    gnet: str | None = None
    cnet: str | None = None
    v2c: str | None = None
    encoder: str | None = None
    masker: str | None = None


def applies(condition: str, figure: str) -> bool:
    """Whether ``figure`` is measured under ``condition`` ("nominal" or a shift name)."""
    return condition == "nominal" or figure in SHIFTS[condition].figures


def suite_steps(shifts: tuple[str, ...] = SHIFT_NAMES) -> list[tuple[str, str]]:
    """The (condition, figure) steps, nominal first, in ``FIGURES`` order within a condition."""
    return [(c, f) for c in ("nominal", *shifts) for f in FIGURES if applies(c, f)]


def _step_shifts(condition: str) -> tuple[str, ...]:
    return () if condition == "nominal" else (condition,)


def run_step(condition: str, figure: str, size: SuiteSize, work: pathlib.Path, workers: int,
             progress: bool, weights: SuiteWeights = SuiteWeights(), device: str = "cpu") -> dict:
    """One figure under one condition (see the module docstring): its metrics, the networks on
    ``device``."""
    from v2c_drake.paths import SHIPPED_WEIGHTS, gnet_weights, resolve
    from v2c_drake.scenario import on_device
    from v2c_drake.kit.devices import resolve_device

    shifts = _step_shifts(condition)
    data_seed = DATA_SEED_OFFSET + size.seed
    if figure == "gnet":
        from v2c_drake.apps.gnet_eval import evaluate
        from v2c_drake.gnet.model import GNet
        from v2c_drake.apps.gnet_data import generate_dataset

        folder = work / "data" / f"gnet_{condition}"
        generate_dataset(folder, size.images, data_seed, progress=progress, workers=workers, shifts=shifts)
        model = GNet.load(resolve(weights.gnet) if weights.gnet else gnet_weights("rgbd")).to(resolve_device(device))
        result = evaluate(model, folder, split="all", progress=progress)
        return {k: result[k] for k in ("rectangle_accuracy", "class_accuracy", "images", "objects")}
    if figure == "grasp":
        from v2c_drake.apps.grasp_trials import grasp_detector_for, run_grasp_trials

        detector = on_device(grasp_detector_for("gnet", "rgbd", weights.gnet), device)
        summary, _ = run_grasp_trials(size.grasp_trials, size.seed, detector,
                                      str(work / "trials" / f"grasp_{condition}.json"), progress=progress,
                                      workers=workers, shifts=shifts)
        return {k: summary[k] for k in ("success_rate", "trials", "successes", "failures_by_reason")}
    if figure == "caption":
        from v2c_drake.apps.caption_eval import evaluate_captions
        from v2c_drake.apps.demo_data import generate_demos

        folder = work / "data" / f"demos_{condition}"
        generate_demos(folder, size.clips, data_seed, progress=progress, workers=workers, shifts=shifts)
        shipped = lambda path, name: resolve(path) if path else SHIPPED_WEIGHTS[name]  # noqa: E731
        result = evaluate_captions(folder, split="all", progress=progress,
                                   cnet_weights=shipped(weights.cnet, "cnet"), v2c_weights=shipped(weights.v2c, "v2c"),
                                   encoder_weights=shipped(weights.encoder, "frame_encoder"),
                                   masker_weights=shipped(weights.masker, "gnet_rgb"), device=resolve_device(device))
        return {"cnet_exact": result["cnet"]["exact"], "cnet_bleu4": result["cnet"]["Bleu_4"],
                "v2c_exact": result["v2c"]["exact"], "v2c_bleu4": result["v2c"]["Bleu_4"],
                "clips": result["clips"]}
    from v2c_drake.apps.task_trials import CaptionWeights, run_task_trials

    summary = run_task_trials(size.tasks, size.seed, "cnet", "gnet", None, workers=workers,
                              progress=progress, shifts=shifts, grasp_weights=weights.gnet,
                              caption_weights=CaptionWeights(weights.cnet, weights.encoder, weights.masker),
                              device=device)
    return {**{k: summary[k] for k in ("success_rate", "tasks", "successes", "failures_by_stage")},
            "failed_seeds": [f["seed"] for f in summary["failures"]]}


def run_suite(json_path: str | pathlib.Path, size: SuiteSize = SuiteSize(),
              shifts: tuple[str, ...] = SHIFT_NAMES, work: str | pathlib.Path | None = None,
              workers: int = 1, shard: tuple[int, int] = (0, 1), progress: bool = True,
              log=print, weights: SuiteWeights = SuiteWeights(), device: str = "cpu") -> dict:
    """Runs the suite's steps of ``shard`` not yet done in ``work`` (default: ``<json>_work``
    beside ``json_path``) with ``weights`` on ``device``, one ``log`` line per step, then writes
    and returns the report."""
    json_path = pathlib.Path(json_path)
    work = pathlib.Path(work) if work else json_path.with_name(json_path.stem + "_work")
    _check_weights(work, weights)
    steps = suite_steps(shifts)
    mine = steps[shard[0]::shard[1]]
    for k, (condition, figure) in enumerate(mine, 1):
        path = work / "results" / f"{condition}.{figure}.json"
        if path.is_file():
            log(f"[{k}/{len(mine)}] {condition} {figure}: done already")
            continue
        start = time.perf_counter()
        result = run_step(condition, figure, size, work, workers, progress, weights, device)
        result["wall_s"] = time.perf_counter() - start
        write_text_atomic(path, json.dumps(result, indent=2) + "\n")
        log(f"[{k}/{len(mine)}] {condition} {figure}: {_summary(figure, result)} "
            f"({result['wall_s']:.0f} s)")
    return write_report(json_path, work, size, shifts, shard)


def _check_weights(work: pathlib.Path, weights: SuiteWeights) -> None:
    """Records ``weights`` in ``work/weights.json``, or InputError if the folder holds results
    measured with other weights (they would be reused as they are)."""
    path = work / "weights.json"
    wanted = dataclasses.asdict(weights)
    if path.is_file():
        recorded = json.loads(path.read_text())
        if recorded != wanted:
            raise InputError(f"{path}: the results in {work} were measured with other weights ({recorded}); "
                             f"give another --work folder")
    else:
        write_text_atomic(path, json.dumps(wanted, indent=2) + "\n")


def _summary(figure: str, result: dict) -> str:
    return ", ".join(f"{key} {_cell(result.get(key))}" for f, key, _ in COLUMNS if f == figure)


def _cell(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def write_report(json_path: pathlib.Path, work: pathlib.Path, size: SuiteSize,
                 shifts: tuple[str, ...], shard: tuple[int, int] = (0, 1)) -> dict:
    """The report of every result present in ``work``: {"size", "figures": {condition: {column:
    value or None}}, "drops": {condition: {column: nominal - value, in points}}, "applies"} (and
    "shard" "i/n" for a shard's), written to ``json_path``; the table printed from it is
    ``format_table``'s."""
    conditions = ("nominal", *shifts)
    figures: dict[str, dict] = {}
    for condition in conditions:
        row = {}
        for figure, key, _ in COLUMNS:
            path = work / "results" / f"{condition}.{figure}.json"
            row[f"{figure}.{key}"] = json.loads(path.read_text()).get(key) if path.is_file() else None
        figures[condition] = row
    report = {"size": dataclasses.asdict(size), "figures": figures, "drops": _drops(figures),
              "applies": {c: [f for f in FIGURES if applies(c, f)] for c in conditions},
              "work": str(work)}
    if shard != (0, 1):
        report["shard"] = f"{shard[0]}/{shard[1]}"
    write_text_atomic(json_path, json.dumps(report, indent=2) + "\n")
    return report


def _drops(figures: dict[str, dict]) -> dict[str, dict]:
    """Each shift's drop from nominal, in points, per column (None where either is missing)."""
    nominal = figures["nominal"]
    return {c: {column: (100 * (nominal[column] - value) if value is not None and nominal[column] is not None
                         else None)
                for column, value in row.items()} for c, row in figures.items() if c != "nominal"}


def merge_reports(reports: list[dict]) -> dict:
    """The shards' reports (``--shard i/n`` of one suite, in order) joined into the report one
    run writes: every step's figures from the shard that measured it."""
    figures = {c: dict(row) for c, row in reports[0]["figures"].items()}
    for report in reports[1:]:
        if list(report["figures"]) != list(figures):
            raise InputError("the shards measured different shifts")
        for condition, row in report["figures"].items():
            for column, value in row.items():
                if value is not None:
                    figures[condition][column] = value
    return {"figures": figures, "drops": _drops(figures)}


def format_table(report: dict) -> str:
    """Condition x figure: the value, and under a shift its drop from nominal in points
    ("-": the shift does not reach the figure, or it was not measured yet)."""
    width = 16
    lines = [f"{'':<12}" + "".join(f"{heading:>{width}}" for _, _, heading in COLUMNS)]
    for condition, row in report["figures"].items():
        cells = []
        for figure, key, _ in COLUMNS:
            value = row[f"{figure}.{key}"]
            drop = report["drops"].get(condition, {}).get(f"{figure}.{key}")
            text = _cell(value) if drop is None else f"{value:.3f} ({-drop:+.0f})"
            cells.append(f"{text:>{width}}")
        lines.append(f"{condition:<12}" + "".join(cells))
    return "\n".join(lines)
