"""The speed benchmark behind `v2c bench`: each metric is a function returning one number.

Metrics are measured on this machine as configured (2 CPU cores in the reference setup) and are
reported, never asserted by tests.
"""

from __future__ import annotations

import collections.abc

import torch

from v2c_drake.scenario import DEFAULT_SCENARIO, load_scenario


def sim_rtf(duration: float = 5.0) -> float:
    """Real-time factor of the default scenario (stack_blocks) held still, with the robot camera
    rendering colour, depth and label images at its configured 10 Hz."""
    from v2c_drake.simulation import simulate

    scenario = load_scenario(DEFAULT_SCENARIO)
    simulate(scenario, duration=0.2)  # warm-up: renderer start-up, first-call costs
    return simulate(scenario, duration=duration).real_time_factor


METRICS: dict[str, collections.abc.Callable[[], float]] = {
    "sim_rtf": sim_rtf,
}


def run_benchmarks(names: list[str]) -> dict[str, float]:
    """Runs the named metrics in order with the threads of a 2-core machine; returns name -> value."""
    torch.set_num_threads(2)
    return {name: float(METRICS[name]()) for name in names}
