"""The speed benchmark behind `v2c bench`: each metric is a function returning one number.

Metrics are measured on this machine as configured (2 CPU cores in the reference setup) and are
reported, never asserted by tests.
"""

from __future__ import annotations

import collections.abc

import torch

from v2c_drake.paths import DEFAULT_SCENARIO
from v2c_drake.scenario import load_scenario


def sim_rtf(duration: float = 5.0) -> float:
    """Real-time factor of the default scenario (stack_blocks) held still, with the robot camera
    rendering colour, depth and label images at its configured 10 Hz."""
    from v2c_drake.apps.simulate import simulate

    scenario = load_scenario(DEFAULT_SCENARIO)
    simulate(scenario, duration=0.2)  # warm-up: renderer start-up, first-call costs
    return simulate(scenario, duration=duration).real_time_factor


def _planning(name: str) -> collections.abc.Callable[[], float]:
    """Metric ``name`` of v2c_drake.apps.planning_bench, imported when it runs."""
    def run() -> float:
        from v2c_drake.apps import planning_bench

        return getattr(planning_bench, name)()
    return run


def gnet_ms(repeats: int = 15) -> float:
    """Milliseconds for GNet-RGBD (the shipped weights) on one 360x480 RGBD frame of the default
    scenario's robot camera: segmentation, grasps and classification; median of ``repeats``."""
    import time

    import numpy as np

    from v2c_drake.apps.detect import robot_camera_images
    from v2c_drake.gnet.model import GNet
    from v2c_drake.paths import gnet_weights

    model = GNet.load(gnet_weights("rgbd"))
    rgb, depth = robot_camera_images(str(DEFAULT_SCENARIO))
    model.detect(rgb, depth)  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.detect(rgb, depth)
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1000.0)


def _detector_ms(name: str) -> collections.abc.Callable[[], float]:
    """Metric ``<name>_ms``: milliseconds for competing detector ``name`` on one 360x480 frame of
    the default scenario's robot camera under the oracle-localisation protocol (network,
    decoding and the choice of each object's grasp from its true mask; Multi-Modal Grasp: one
    crop per object, four here) with the shipped weights (``models/weights/<name>.pt``), median
    of ``repeats`` after a warm-up."""
    def run(repeats: int = 15) -> float:
        import time

        import numpy as np

        from systems.station import make_station, object_labels, ur5_default_state
        from v2c_drake.detectors import load_detector
        from v2c_drake.detectors.localisation import instance_objects, localised_grasps
        from v2c_drake.scenario import resolve_placements

        scenario = load_scenario(DEFAULT_SCENARIO)
        station = make_station(scenario)
        context = station.CreateDefaultContext()
        station.GetInputPort("ur5.desired_state").FixValue(context, ur5_default_state(station))
        station.GetInputPort("gripper.opening").FixValue(context, [0.0])
        rgb = np.ascontiguousarray(station.GetOutputPort("robot_camera.color_image").Eval(context).data[:, :, :3])
        depth = np.array(station.GetOutputPort("robot_camera.depth_image").Eval(context).data[:, :, 0])
        labels = station.GetOutputPort("robot_camera.label_image").Eval(context).data[:, :, 0]
        categories = object_labels(station.GetSubsystemByName("plant"), resolve_placements(scenario))
        objects = instance_objects(labels, categories)
        model = load_detector(name)
        localised_grasps(model, rgb, depth, objects)  # warm-up
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            localised_grasps(model, rgb, depth, objects)
            times.append(time.perf_counter() - t0)
        return float(np.median(times) * 1000.0)
    return run


def synth_images_per_s() -> float:
    """Synthetic GNet images rendered and written per second, one worker process per core."""
    from v2c_drake.apps.gnet_data import synth_images_per_s as measure

    return measure()


def synth_clips_per_s() -> float:
    """Synthetic demonstration clips rendered and written per second, one worker process per core."""
    from v2c_drake.apps.demo_data import synth_clips_per_s as measure

    return measure()


def cnet_clip_ms(repeats: int = 3) -> float:
    """Milliseconds to caption one rendered demo clip (frames in memory) with the shipped CNet
    and frame encoder, 30 frames' and the VDM's features (GNet-RGB's masks) included; the median
    of ``repeats`` after a warm-up."""
    import time

    import numpy as np

    from v2c_drake.cnet.inference import VideoCaptioner
    from v2c_drake.apps.demo_data import render_demo
    from v2c_drake.synth.demos import demo_camera, sample_demo

    camera = demo_camera()
    clip = render_demo(sample_demo(0, 1, camera), camera)
    captioner = VideoCaptioner.load()
    captioner(clip.frames)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        captioner(clip.frames)
        times.append(time.perf_counter() - start)
    return 1000 * float(np.median(times))


def run_wall_s() -> float:
    """Wall-clock seconds of one whole `v2c run` of the default scenario, as a user runs it: a
    new process that renders the demonstration, captions it, finds the grasps, carries the task
    out, judges it and writes the replay and contact sheet."""
    import subprocess
    import sys
    import tempfile
    import time

    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "v2c_drake", "run", str(DEFAULT_SCENARIO),
                        "--html", f"{out}/run.html", "--sheet", f"{out}/sheet.png"],
                       check=True, capture_output=True)
        return time.perf_counter() - start


METRICS: dict[str, collections.abc.Callable[[], float]] = {
    "sim_rtf": sim_rtf,
    "gnet_ms": gnet_ms,
    "grconvnet_ms": _detector_ms("grconvnet"),
    "multimodal_ms": _detector_ms("multimodal"),
    "hybrid_ms": _detector_ms("hybrid"),
    "multiobject_ms": _detector_ms("multiobject"),
    "synth_images_per_s": synth_images_per_s,
    "synth_clips_per_s": synth_clips_per_s,
    "cnet_clip_ms": cnet_clip_ms,
    "ik_ms_median": _planning("ik_ms_median"),
    "plan_ms": _planning("plan_ms"),
    "pick_rtf": _planning("pick_rtf"),
    "run_wall_s": run_wall_s,
}


def run_benchmarks(names: list[str]) -> dict[str, float]:
    """Runs the named metrics in order with the threads of a 2-core machine; returns name -> value."""
    torch.set_num_threads(2)
    return {name: float(METRICS[name]()) for name in names}
