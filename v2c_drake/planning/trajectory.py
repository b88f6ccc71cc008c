"""Solved keyframes joined into a timed joint trajectory and a gripper schedule.

Between consecutive keyframes the joints follow a cubic with zero velocity at both ends (the arm
stops at every keyframe). A segment of duration T moving joint i by dq_i peaks at velocity
1.5 dq_i / T, so T is chosen as the smallest duration, not below the keyframe's own minimum, that
keeps every joint within ``speed_fraction`` of its velocity limit. The gripper command moves at
the start of each segment from the previous keyframe's opening to the opening of the keyframe the
segment leads to, at ``jaw_speed`` (or faster, to finish within the segment), then holds it.
Jaws that snap shut strike the object: the first finger to arrive knocks it aside before the
other one catches it.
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
    command (1, m, piecewise linear), ``keyframe_times`` name -> the time (s) each keyframe is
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
                   velocity_limits: np.ndarray, speed_fraction: float, jaw_speed: float) -> ArmPlan:
    """The timed plan from ``q_start`` through keyframes ``qs`` (named ``names``), each reached
    no sooner than its ``min_durations`` entry after the previous one, the gripper's opening
    moving to ``openings[k]`` at ``jaw_speed`` (m/s) on the way to keyframe k (the last one's
    held after the end)."""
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
    # Piecewise linear: segment k (from times[k]) ramps from keyframe k-1's opening to keyframe k's.
    opening_times, opening_values = [0.0], [openings[0]]
    for k, opening in enumerate(openings):
        ramp = abs(opening - opening_values[-1]) / jaw_speed
        if ramp == 0:
            continue
        if times[k] > opening_times[-1]:
            opening_times.append(times[k])  # held until the segment starts
            opening_values.append(opening_values[-1])
        opening_times.append(times[k] + min(ramp, times[k + 1] - times[k]))
        opening_values.append(opening)
    if times[-1] > opening_times[-1]:
        opening_times.append(times[-1])
        opening_values.append(opening_values[-1])
    opening_traj = PiecewisePolynomial.FirstOrderHold(opening_times, np.array([opening_values]))
    return ArmPlan(q=q_traj, opening=opening_traj, keyframe_times=keyframe_times)
