"""Solved keyframes joined into a timed joint trajectory and a gripper schedule.

Between consecutive keyframes the joints follow a cubic with zero velocity at both ends (the arm
stops at every keyframe). A segment of duration T moving joint i by dq_i peaks at velocity
1.5 dq_i / T, so T is chosen as the smallest duration, not below the keyframe's own minimum, that
keeps every joint within ``speed_fraction`` of its velocity limit. The gripper command is held
constant over each segment at the opening of the keyframe it leads to.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

# A cubic Hermite segment with zero end velocities peaks at this multiple of its mean velocity.
CUBIC_PEAK_TO_MEAN = 1.5


@dataclasses.dataclass(frozen=True)
class ArmPlan:
    """A timed plan from t = 0: ``q`` the UR5 joint trajectory (6, rad), ``opening`` the jaw
    command (1, m, zero-order hold), ``keyframe_times`` name -> the time (s) each keyframe is
    reached (its segment's end)."""

    q: PiecewisePolynomial
    opening: PiecewisePolynomial
    keyframe_times: dict[str, float]

    @property
    def duration(self) -> float:
        return self.q.end_time()

    def desired_state(self, t: float) -> np.ndarray:
        """12: joint positions (rad) and velocities (rad/s) at time ``t`` (held after the end)."""
        t = min(max(t, 0.0), self.duration)
        return np.concatenate([self.q.value(t)[:, 0], self.q.EvalDerivative(t, 1)[:, 0]])

    def gripper_opening(self, t: float) -> float:
        t = min(max(t, 0.0), self.duration)
        return float(self.opening.value(t)[0, 0])


def segment_duration(q_from: np.ndarray, q_to: np.ndarray, velocity_limits: np.ndarray,
                     speed_fraction: float, min_duration: float) -> float:
    """The duration (s) of a zero-end-velocity cubic from q_from to q_to within the limits."""
    needed = CUBIC_PEAK_TO_MEAN * np.abs(np.asarray(q_to) - np.asarray(q_from)) / (
        speed_fraction * np.asarray(velocity_limits))
    return float(max(min_duration, needed.max(initial=0.0)))


def time_keyframes(q_start: np.ndarray, names: list[str], qs: list[np.ndarray],
                   openings: list[float], min_durations: list[float],
                   velocity_limits: np.ndarray, speed_fraction: float = 0.5) -> ArmPlan:
    """The timed plan from ``q_start`` through keyframes ``qs`` (named ``names``), each reached
    no sooner than its ``min_durations`` entry after the previous one, the gripper commanded to
    ``openings[k]`` on the way to keyframe k (the last one's held after the end)."""
    times = [0.0]
    samples = [np.asarray(q_start, dtype=float)]
    keyframe_times = {}
    for name, q, min_duration in zip(names, qs, min_durations):
        times.append(times[-1] + segment_duration(samples[-1], q, velocity_limits,
                                                  speed_fraction, min_duration))
        samples.append(np.asarray(q, dtype=float))
        keyframe_times[name] = times[-1]
    breaks = np.array(times)
    q_samples = np.column_stack(samples)
    q_traj = PiecewisePolynomial.CubicHermite(breaks, q_samples, np.zeros_like(q_samples))
    # Zero-order hold: the value on [t_k, t_k+1) is sample k, the opening on the way to keyframe k.
    opening_samples = np.array([list(openings) + [openings[-1]]], dtype=float)
    opening_traj = PiecewisePolynomial.ZeroOrderHold(breaks, opening_samples)
    return ArmPlan(q=q_traj, opening=opening_traj, keyframe_times=keyframe_times)
