"""`v2c eval tasks`: the paper's imitation protocol (section IV-C).

Each task is a fresh table drawn with its seed: even seeds are stacking tasks (one block onto
another), odd seeds put a fruit into a cup or onto a plate, with two or three distractors at
random reachable places. A person's demonstration of the task is rendered, captioned, and
carried out by the robot (``v2c_drake.apps.run``); the task succeeds when the object ends on/in
its target. Failures are attributed to a stage: caption, interpreter, grasp or place; a block of
your own (``--captioner``/``--perception module:name``) that raises or returns what it may not
fails its task at the caption or grasp stage with that one line as the reason, and the other
tasks go on. Held-out shifts (``v2c_drake.shifts``: camera, demo_camera, lighting, clutter,
noise, speed, hand) change every task's scene and demonstration by ``shifts.shifted_scenario``,
from the task's seed.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import json

import numpy as np

from v2c_drake import labels
from v2c_drake.apps.diagrams import check_perception
from v2c_drake.apps.grasp_trials import grasp_detector_for
from v2c_drake.apps.run import run_scenario
from v2c_drake.blocks import GRASP_FIELD, make_caption_block
from v2c_drake.commands import Command
from v2c_drake.errors import BlockError
from v2c_drake.io import write_text_atomic
from v2c_drake.kit.devices import resolve_device
from v2c_drake.parallel import worker_pool
from v2c_drake.paths import DEFAULT_SCENARIO
from v2c_drake.progress import progress_bar
from v2c_drake.scenario import (Captioner, CNetCaption, DemonstrationConfig, GraspDetector, ObjectConfig,
                                OracleCaption, OracleGrasps, PlacementRegion, PythonCaption, Scenario, V2CCaption,
                                load_scenario, on_device)
from v2c_drake.shifts import check_shifts, shifted_scenario

REGION = PlacementRegion(x=[0.36, 0.66], y=[-0.26, 0.26])
CAPTIONERS = {"cnet": CNetCaption, "v2c": V2CCaption}  # the learned ones



@dataclasses.dataclass(frozen=True)
class CaptionWeights:
    """The weight files of a learned captioner (None: the shipped ones): the caption model, the
    frame encoder it was trained with and the GNet-RGB whose masks cut its VDM views."""

    model: str | None = None
    encoder: str | None = None
    masker: str | None = None


def caption_block(captioner: str, weights: CaptionWeights = CaptionWeights(), device: str = "cpu") -> Captioner:
    """The captioner block for ``--captioner cnet|v2c|oracle`` with ``weights``, on ``device``;
    "module:name" is a ``!PythonCaption`` block (called with no args), made once here so that a
    factory that fails is one line before the first task."""
    if captioner == "oracle":
        return OracleCaption()
    if ":" in captioner:
        make_caption_block(captioner, {})
        return PythonCaption(factory=captioner)
    given = {"weights": weights.model, "encoder": weights.encoder, "masker_weights": weights.masker}
    return CAPTIONERS[captioner](**{k: v for k, v in given.items() if v is not None}, device=device)


def task_scenario(seed: int, captioner: Captioner = OracleCaption(), detector: GraspDetector = OracleGrasps(),
                  base: Scenario | None = None, shifts: tuple[str, ...] = ()) -> Scenario:
    """The table and demonstration of task ``seed`` (see the module docstring) under the
    held-out ``shifts``, with the ``captioner`` (``caption_block``) and the grasp ``detector``
    (``grasp_trials.grasp_detector_for``)."""
    base = base or load_scenario(DEFAULT_SCENARIO)
    rng = np.random.default_rng([seed, 17])
    blocks = [c.name for c in labels.CATEGORIES if c.kind == "block"]
    fruits = [c.name for c in labels.CATEGORIES if c.kind == "fruit"]
    containers = [c.name for c in labels.CATEGORIES if c.kind in ("cup", "plate")]
    while True:
        if seed % 2 == 0:
            obj, target = rng.choice(blocks, 2, replace=False)
        else:
            obj, target = rng.choice(fruits), rng.choice(containers)
        if labels.colours_distinct(obj, target):
            break
    others = [n for n in labels.CATEGORY_NAMES if n not in (obj, target)]
    distractors = list(rng.choice(others, int(rng.integers(2, 4)), replace=False))
    objects = [ObjectConfig(category=str(name), region=REGION) for name in [obj, target, *distractors]]
    command = Command.move(str(obj), str(target), hand=str(rng.choice(["righthand", "lefthand"])))
    scenario = dataclasses.replace(base, random_seed=seed, objects=objects,
                                   demonstrations=[DemonstrationConfig(command=str(command))],
                                   captioner=captioner, grasp_detector=detector)
    return shifted_scenario(scenario, shifts) if shifts else scenario


def _run_task(task_seed: int, captioner: Captioner, detector: GraspDetector,
              shifts: tuple[str, ...] = ()) -> tuple[int, dict]:
    """One imitation task (in this process or a worker's): its seed and its outcome."""
    scenario = task_scenario(task_seed, captioner, detector, _base_scenario(), shifts)
    demonstrated = scenario.demonstrations[0].command
    try:
        report = run_scenario(scenario, f"task {task_seed}", log=lambda *_: None)
    except BlockError as error:  # a block of your own raised or returned what it may not
        stage = "grasp" if error.field == GRASP_FIELD else "caption"
        return task_seed, {"seed": task_seed, "success": False, "stage": stage, "reason": str(error),
                           "demonstrated": demonstrated, "understood": ""}
    step = report.steps[0]
    return task_seed, {"seed": task_seed, "success": report.success, "stage": step.stage,
                       "reason": step.reason, "demonstrated": step.demonstrated,
                       "understood": step.command}


@functools.cache
def _base_scenario() -> Scenario:
    return load_scenario(DEFAULT_SCENARIO)


def run_task_trials(tasks: int, seed: int, captioner: str, perception: str,
                    json_path: str | None, input_kind: str = "rgbd", workers: int = 1,
                    shard: tuple[int, int] = (0, 1), grasp_weights: str | None = None,
                    caption_weights: CaptionWeights = CaptionWeights(), progress: bool = True,
                    shifts: tuple[str, ...] = (), device: str = "cpu") -> dict:
    """Runs the imitation tasks i = 0 .. ``tasks`` - 1 with i % n == k for ``shard`` (k, n),
    task i on seed ``seed + i``, in ``workers`` processes (each task depends only on its seed and
    the blocks, so the verdicts are those of one process), under the held-out ``shifts``; the
    grasps of ``perception`` (oracle, gnet with ``input_kind``, or a competing detector under
    the oracle-localisation protocol) with ``grasp_weights`` (None: the shipped or default ones),
    the networks on ``device``;
    returns (and writes) {"tasks", "successes", "success_rate", "failures_by_stage",
    "failures": [{"seed", "stage", "reason", ...}], ...} (with "shifts" when any)."""
    shifts = check_shifts(shifts, "--shift", applies_to="imitation")
    resolve_device(device)  # a GPU this machine lacks: one line before the first task
    detector = on_device(grasp_detector_for(perception, input_kind, grasp_weights, flag="--grasp-weights"), device)
    caption = caption_block(captioner, caption_weights, device)
    # weights that cannot be read: one line before the first task
    check_perception(dataclasses.replace(_base_scenario(), grasp_detector=detector, captioner=caption),
                     "eval tasks")
    seeds = [seed + i for i in range(shard[0], tasks, shard[1])]
    run = functools.partial(_run_task, captioner=caption, detector=detector, shifts=shifts)
    outcomes = {}
    bar = progress_bar(total=len(seeds), desc=f"tasks ({captioner} + {perception})", unit="task",
                       disable=not progress)
    if workers > 1 and len(seeds) > 1:
        with worker_pool(min(workers, len(seeds))) as pool:
            for task_seed, outcome in pool.imap_unordered(run, seeds):
                outcomes[task_seed] = outcome
                bar.update()
    else:
        for task_seed in seeds:
            outcomes[task_seed] = run(task_seed)[1]
            bar.update()
    bar.close()
    ordered = [outcomes[s] for s in seeds]
    successes = sum(o["success"] for o in ordered)
    failures = [{k: v for k, v in o.items() if k != "success"} for o in ordered if not o["success"]]
    summary = {"tasks": len(seeds), "successes": successes,
               "success_rate": successes / len(seeds) if seeds else 0.0,
               "captioner": captioner, "perception": perception, "seed": seed,
               "input": input_kind if perception == "gnet" else None,
               "failures_by_stage": failures_by_stage(failures), "failures": failures}
    if shard != (0, 1):
        summary["shard"] = f"{shard[0]}/{shard[1]}"
    if shifts:
        summary["shifts"] = list(shifts)
    if json_path:
        write_text_atomic(json_path, json.dumps(summary, indent=2) + "\n")
    return summary


def merge_summaries(parts: list[dict]) -> dict:
    """The report one run would write, from the reports of its shards: the counts added, the
    failures in seed order (the run's settings are the shards')."""
    tasks, successes = sum(p["tasks"] for p in parts), sum(p["successes"] for p in parts)
    failures = sorted((f for p in parts for f in p["failures"]), key=lambda f: f["seed"])
    return {"tasks": tasks, "successes": successes,
            "success_rate": successes / tasks if tasks else 0.0,
            "failures_by_stage": failures_by_stage(failures), "failures": failures}


def failures_by_stage(failures: list[dict]) -> dict[str, int]:
    """How many of ``failures`` (a summary's) ended at each stage (caption, interpreter, ...)."""
    return dict(sorted(collections.Counter(f["stage"] for f in failures).items()))
