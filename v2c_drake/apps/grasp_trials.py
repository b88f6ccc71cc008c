"""The paper's grasp trials (`v2c eval grasp`): pick each graspable category up and hold it.

Trial i (i = 0 .. N-1) picks category ``GRASPABLE[i % 12]`` (7 blocks, 5 fruits), so N/12 trials
fall to each; its seed is S + i, which draws the scene: the object at a random reachable position
and yaw, and ``distractors`` other objects around it, each footprint at least ``min_gap`` from
the object's (room for the fingers). The robot camera's grasps (ground truth, GNet, or one of
the competing detectors told where each object is by its true mask in the label image:
``!DetectorGrasps``) and depth feed the PickPlacePlanner, which plans a PickUp: pre-grasp,
grasp, close, lift.

Success (the paper's criterion): the object is grasped, raised by at least ``raise_m`` and held
there for more than ``hold_s`` seconds of simulated time. A failure's reason is one of
``ik_failed`` (no plan: a keyframe without an IK solution, or the object not seen),
``collision`` (the object was not raised and the arm knocked another object), ``missed`` (the
object was not raised), ``slipped`` (raised, then lost during the hold), ``simulator_error``
(Drake's simulator raised; its message is kept) and ``block_error`` (a grasp detector of your
own, ``--perception module:name``, raised or returned grasps that are not valid; the one line
that says so is kept).

Held-out shifts (``v2c_drake.shifts``: camera, lighting, clutter) change the scene of every
trial by ``shifts.shifted_scenario``, from the trial's seed; the nominal draws stay the same.

Results are appended to ``<json>.trials.jsonl`` as each trial ends, so an interrupted run
started again with the same arguments resumes where it stopped. ``--workers K`` runs the trials
in K processes and ``--shard i/n`` only the trials with index % n == i (one machine's part).
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import json
import math
import pathlib

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from systems.pick_place_planner import FAILED
from v2c_drake import labels
from v2c_drake.apps.diagrams import make_pick_place_diagram
from v2c_drake.blocks import make_grasp_block
from v2c_drake.detectors import DETECTORS, TITLES, load_detector, weights_path
from v2c_drake.errors import BlockError, InputError
from v2c_drake.io import write_text_atomic
from v2c_drake.parallel import worker_pool
from v2c_drake.paths import DEFAULT_SCENARIO, gnet_weights, resolve
from v2c_drake.planning.plan import PickUp
from v2c_drake.progress import progress_bar
from v2c_drake.scenario import (DetectorGrasps, GNetGrasps, GraspDetector, ObjectConfig, OracleGrasps,
                                PythonGrasps, Scenario, footprint_fits_table, load_scenario)
from v2c_drake.shifts import check_shifts, shifted_scenario


@dataclasses.dataclass(frozen=True)
class TrialConfig:
    """The scene and the success criterion. Lengths in metres (world frame), times in seconds."""

    object_x: tuple[float, float] = (0.38, 0.66)
    object_y: tuple[float, float] = (-0.25, 0.25)
    distractor_x: tuple[float, float] = (0.30, 0.75)
    distractor_y: tuple[float, float] = (-0.35, 0.35)
    distractors: int = 2
    min_gap: float = 0.05  # between the object's footprint and each distractor's
    distractor_gap: float = 0.02  # between distractors' footprints
    raise_m: float = 0.10
    hold_s: float = 3.0
    hold_margin_s: float = 0.2  # the hold is checked for hold_s plus this
    check_dt: float = 0.1  # the object's height is checked this often during the hold
    knocked_m: float = 0.02  # a distractor moved this far was hit


@dataclasses.dataclass(frozen=True)
class TrialResult:
    """One trial: its category and seed, success, the failure reason ("" on success), the
    object's lowest rise above its start during the hold (m) and the planner's message."""

    category: str
    seed: int
    success: bool
    reason: str
    rise_m: float
    message: str = ""


def trial_scenario(category: str, seed: int, config: TrialConfig = TrialConfig(),
                   base: Scenario | None = None, shifts: tuple[str, ...] = ()) -> Scenario:
    """The scene of one trial: ``base`` (default: stack_blocks.yaml, for its station and cameras)
    with the object ``category`` and distractors drawn with ``seed`` at fixed poses, under the
    held-out ``shifts``."""
    base = base or load_scenario(DEFAULT_SCENARIO)
    rng = np.random.default_rng(seed)
    radius = labels.category(category).footprint_radius
    objects = [ObjectConfig(category=category, xy=[float(rng.uniform(*config.object_x)),
                                                   float(rng.uniform(*config.object_y))],
                            yaw_deg=float(rng.uniform(-180, 180)))]
    placed = [(objects[0].xy, radius)]
    others = [name for name in labels.CATEGORY_NAMES if name != category]
    for _ in range(1000):
        if len(objects) == 1 + config.distractors:
            break
        name = others[rng.integers(len(others))]
        r = labels.category(name).footprint_radius
        xy = [float(rng.uniform(*config.distractor_x)), float(rng.uniform(*config.distractor_y))]
        gaps = [math.dist(xy, p) - r - pr for p, pr in placed]
        if (footprint_fits_table(xy[0], xy[1], r) and gaps[0] >= config.min_gap
                and min(gaps) >= config.distractor_gap and name not in [o.category for o in objects]):
            objects.append(ObjectConfig(category=name, xy=xy, yaw_deg=float(rng.uniform(-180, 180))))
            placed.append((xy, r))
    if len(objects) < 1 + config.distractors:
        raise InputError(f"trial seed {seed}: found no room for {config.distractors} distractors "
                         f"around {category}; use fewer")
    scenario = dataclasses.replace(base, random_seed=seed, objects=objects, demonstrations=[])
    return shifted_scenario(scenario, shifts) if shifts else scenario


def run_trial(category: str, seed: int, grasp_detector: GraspDetector,
              config: TrialConfig = TrialConfig(), html: str | None = None,
              meshcat: Meshcat | None = None, base: Scenario | None = None,
              shifts: tuple[str, ...] = ()) -> TrialResult:
    """Runs one grasp trial; with ``html`` (and a ``meshcat`` to record in) writes its replay."""
    scenario = trial_scenario(category, seed, config, base, shifts)
    diagram = make_pick_place_diagram(scenario, PickUp(category), meshcat=meshcat,
                                      grasp_detector=grasp_detector)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant = diagram.GetSubsystemByName("station").GetSubsystemByName("plant")
    plant_context = plant.GetMyContextFromRoot(context)
    names = [o.category for o in scenario.objects]  # instance names: each category appears once
    bodies = {n: plant.GetBodyByName("body", plant.GetModelInstanceByName(n)) for n in names}

    def positions() -> dict[str, np.ndarray]:
        return {n: plant.EvalBodyPoseInWorld(plant_context, b).translation().copy()
                for n, b in bodies.items()}

    start = positions()
    simulator.Initialize()
    if meshcat is not None:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    try:
        simulator.AdvanceTo(0.01)  # the planner plans in its first update, at t = 0
        status = diagram.GetOutputPort("planner_status").Eval(context)
        if status.mode == FAILED:
            return TrialResult(category, seed, False, "ik_failed", 0.0, status.reason)
        lifted_at = status.start_time + status.plan.duration
        simulator.AdvanceTo(lifted_at)
        rises = []
        t = lifted_at
        while t < lifted_at + config.hold_s + config.hold_margin_s - 1e-9:
            rises.append(positions()[category][2] - start[category][2])
            t = min(t + config.check_dt, lifted_at + config.hold_s + config.hold_margin_s)
            simulator.AdvanceTo(t)
        end = positions()
        rises.append(end[category][2] - start[category][2])
        lowest = float(min(rises))
        if lowest >= config.raise_m:
            return TrialResult(category, seed, True, "", lowest)
        if rises[0] >= config.raise_m:
            return TrialResult(category, seed, False, "slipped", lowest)
        knocked = [n for n in names[1:]
                   if np.linalg.norm(end[n] - start[n]) > config.knocked_m]
        if knocked:
            return TrialResult(category, seed, False, "collision", lowest,
                               f"moved {', '.join(knocked)}")
        return TrialResult(category, seed, False, "missed", lowest)
    except RuntimeError as error:  # the simulator gave up (e.g. the contact solver failed)
        return TrialResult(category, seed, False, "simulator_error", 0.0,
                           " ".join(str(error).split())[:300])
    except BlockError as error:  # a !PythonGrasps block raised or returned bad grasps
        return TrialResult(category, seed, False, "block_error", 0.0, str(error)[:300])
    finally:
        if meshcat is not None and html is not None:
            meshcat.StopRecording()
            meshcat.PublishRecording()
            write_text_atomic(html, meshcat.StaticHtml())
            meshcat.DeleteRecording()
            meshcat.Delete()


def grasp_detector_for(perception: str, input_kind: str, weights: str | None = None,
                       flag: str = "--weights") -> GraspDetector:
    """The grasp detector config of ``--perception`` / ``--input`` (GNet's only) / ``weights``
    (the command's ``flag``); InputError when unusable. "module:name" is a ``!PythonGrasps``
    block (called with no args), made once here so that a factory that fails is one line. A
    competing detector (``detectors.DETECTORS``, under the oracle-localisation protocol) is
    loaded here once, so a missing or unreadable weights file (default
    ``models/weights/<detector>.pt``) is one line before any trial runs."""
    if perception == "oracle":
        return OracleGrasps()
    if ":" in perception:  # a factory of your own: imported, called and checked here, once
        make_grasp_block(perception, {})
        return PythonGrasps(factory=perception)
    if perception in DETECTORS:
        path = weights_path(perception, weights)
        if not path.is_file():
            raise InputError(f"--perception {perception}: no {TITLES[perception]} weights at {path} (train them "
                             f"with `v2c train detector --detector {perception}`, or give {flag})")
        load_detector(perception, path)  # a file holding no such network is refused here too
        return DetectorGrasps(detector=perception, weights=str(path))
    if perception != "gnet":
        raise InputError(f"--perception {perception!r}; allowed: oracle, gnet, {', '.join(DETECTORS)}")
    if input_kind not in ("rgbd", "rgb"):
        raise InputError(f"--input {input_kind!r}; allowed: rgbd, rgb")
    weights = str(resolve(weights) if weights else gnet_weights(input_kind))
    if not pathlib.Path(weights).is_file():
        raise InputError(f"--perception gnet: no weights at {weights} (train them with "
                         f"`v2c train gnet`, or give {flag})")
    return GNetGrasps(weights=weights, input=input_kind)


def summarise(results: list[TrialResult]) -> dict:
    """The JSON report: trials, successes, success_rate, per_category, failures_by_reason,
    failures (each: category, seed, reason, the object's lowest rise in m and the detail, e.g.
    the planner's reason for no plan)."""
    per_category = {name: {"trials": 0, "successes": 0} for name in labels.GRASPABLE}
    for r in results:
        per_category[r.category]["trials"] += 1
        per_category[r.category]["successes"] += int(r.success)
    successes = sum(r.success for r in results)
    return {
        "trials": len(results),
        "successes": successes,
        "success_rate": successes / len(results) if results else 0.0,
        "per_category": {n: c for n, c in per_category.items() if c["trials"]},
        "failures_by_reason": dict(sorted(collections.Counter(
            r.reason for r in results if not r.success).items())),
        "failures": [{"category": r.category, "seed": r.seed, "reason": r.reason, "rise_m": r.rise_m,
                      "detail": r.message} for r in results if not r.success],
    }


def merge_summaries(parts: list[dict]) -> dict:
    """The report one run would write, from the reports of its shards (``--shard i/n`` for
    every i of one n): the counts added, the failures in trial order."""
    merged = {"trials": sum(p["trials"] for p in parts), "successes": sum(p["successes"] for p in parts)}
    merged["success_rate"] = merged["successes"] / merged["trials"] if merged["trials"] else 0.0
    per_category = {name: {"trials": 0, "successes": 0} for name in labels.GRASPABLE}
    reasons = collections.Counter()
    for part in parts:
        for name, counts in part["per_category"].items():
            for key in ("trials", "successes"):
                per_category[name][key] += counts[key]
        reasons.update(part["failures_by_reason"])
    merged["per_category"] = {n: c for n, c in per_category.items() if c["trials"]}
    merged["failures_by_reason"] = dict(sorted(reasons.items()))
    merged["failures"] = sorted((f for p in parts for f in p["failures"]), key=lambda f: f["seed"])
    return merged

def format_table(summary: dict) -> str:
    """The per-category table printed by `v2c eval grasp`."""
    lines = [f"{'category':<14} {'trials':>6} {'successes':>9} {'rate':>6}"]
    for name, c in summary["per_category"].items():
        lines.append(f"{name:<14} {c['trials']:>6} {c['successes']:>9} "
                     f"{c['successes'] / c['trials']:>6.0%}")
    lines.append(f"{'total':<14} {summary['trials']:>6} {summary['successes']:>9} "
                 f"{summary['success_rate']:>6.1%}")
    return "\n".join(lines)


def _run_trial_task(task: tuple[int, str, int], grasp_detector: GraspDetector, config: TrialConfig,
                    html_dir: str | None, shifts: tuple[str, ...] = ()) -> tuple[int, TrialResult]:
    """One trial in a worker process (``--workers``): its index and result. The worker keeps one
    base scenario and, for replays, one Meshcat."""
    index, category, seed = task
    html = (str(pathlib.Path(html_dir) / f"trial_{index:03d}_{category}_seed{seed}.html")
            if html_dir else None)
    meshcat = _worker_meshcat() if html_dir else None
    return index, run_trial(category, seed, grasp_detector, config, html, meshcat, _base_scenario(), shifts)


@functools.cache
def _base_scenario() -> Scenario:
    return load_scenario(DEFAULT_SCENARIO)


@functools.cache
def _worker_meshcat() -> Meshcat:
    return Meshcat()


def run_grasp_trials(trials: int, seed: int, grasp_detector: GraspDetector, json_path: str,
                     html_dir: str | None = None, config: TrialConfig = TrialConfig(),
                     progress: bool = True, workers: int = 1,
                     shard: tuple[int, int] = (0, 1),
                     shifts: tuple[str, ...] = ()) -> tuple[dict, list[TrialResult]]:
    """Runs trials i = 0 .. ``trials`` - 1 with i % n == k for ``shard`` (k, n), in ``workers``
    processes (one trial a task; each trial depends only on its category, seed, detector and
    ``shifts``, so the verdicts are those of one process), resuming from
    ``<json_path>.trials.jsonl``; writes the JSON report of those trials atomically (with its
    ``shifts`` when any) and returns it with their results in order."""
    if trials < 1:
        raise InputError(f"--trials must be >= 1, got {trials}")
    shifts = check_shifts(shifts, "--shift", applies_to="grasp")
    log = pathlib.Path(f"{json_path}.trials.jsonl")
    key = type(grasp_detector).__name__ + (
        f":{grasp_detector.input}:{grasp_detector.weights}" if isinstance(grasp_detector, GNetGrasps)
        else f":{grasp_detector.detector}:{grasp_detector.weights}" if isinstance(grasp_detector, DetectorGrasps)
        else f":{grasp_detector.factory}" if isinstance(grasp_detector, PythonGrasps)
        else "") + (f"|shifts:{','.join(shifts)}" if shifts else "")
    done: dict[tuple[str, int], TrialResult] = {}
    if log.is_file():
        for line in log.read_text().splitlines():
            record = json.loads(line)
            if record.pop("detector") == key:
                result = TrialResult(**record)
                done[(result.category, result.seed)] = result
    log.parent.mkdir(parents=True, exist_ok=True)
    plan = [(i, labels.GRASPABLE[i % len(labels.GRASPABLE)], seed + i)
            for i in range(shard[0], trials, shard[1])]
    results = {i: done[(c, s)] for i, c, s in plan if (c, s) in done}
    todo = [task for task in plan if task[0] not in results]
    bar = progress_bar(total=len(plan), desc="grasp trials", unit="trial", disable=not progress)
    bar.update(len(results))

    def record(index: int, result: TrialResult) -> None:
        """Appends a finished trial to the log, which the first one makes (a run that fails
        before any trial ends leaves none)."""
        with log.open("a") as out:
            out.write(json.dumps({"detector": key, **dataclasses.asdict(result)}) + "\n")
        results[index] = result
        bar.update()

    if workers > 1 and len(todo) > 1:
        with worker_pool(min(workers, len(todo))) as pool:
            run = functools.partial(_run_trial_task, grasp_detector=grasp_detector, config=config,
                                    html_dir=html_dir, shifts=shifts)
            for index, result in pool.imap_unordered(run, todo):
                record(index, result)
    else:
        for task in todo:
            record(*_run_trial_task(task, grasp_detector, config, html_dir, shifts))
    bar.close()
    ordered = [results[i] for i, _, _ in plan]
    summary = summarise(ordered)
    if shard != (0, 1):
        summary["shard"] = f"{shard[0]}/{shard[1]}"
    if shifts:
        summary["shifts"] = list(shifts)
    write_text_atomic(json_path, json.dumps(summary, indent=2) + "\n")
    log.unlink(missing_ok=True)
    return summary, ordered
