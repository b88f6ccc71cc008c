"""Pick and pick-and-place plans: keyframes from grasps and depth, solved and timed.

A pick is the keyframes ``pre_grasp`` (above the object, jaws open), ``grasp`` (tcp at the grasp
pose), ``close`` (jaws closed, arm still) and ``lift`` (straight up). A pick-and-place goes on
with ``transport`` (above the target), ``place`` (on a block: on its top; on a plate: at its
centre; into a cup: just above its rim, over the opening), ``release`` (jaws open, arm still) and
``retreat`` (straight up), then ``home`` (back to the joint angles it started from, clearing the
robot camera's view). The robot's tasks: ``commands.PickPlace`` runs all of them,
``PickUp`` (the grasp trials' task) stops after ``lift`` and holds the object there.

Every keyframe is solved with ``ArmIk`` seeded from the one before; its pose has the gripper
pointing down, so the grasp can be taken at its yaw or the yaw plus pi: both are tried for the
first keyframe and the one that turns the wrist less is kept (the other is the fallback when a
later keyframe fails). A keyframe without a solution, or a path that dips into the table, raises
PlanningFailure naming the keyframe; no trajectory is returned, so the arm does not move.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from v2c_drake import labels
from v2c_drake.commands import Idle, PickPlace
from v2c_drake.gnet.grasp import Grasp
from v2c_drake.planning.grasp_pose import CameraModel, GraspPose, grasp_to_pose, surface_point
from v2c_drake.planning.gripper import FINGERTIP_BELOW_TCP, MAX_OPENING
from v2c_drake.planning.ik import CLEARANCE_POINTS, ArmIk
from v2c_drake.planning.trajectory import ArmPlan, time_keyframes


@dataclasses.dataclass(frozen=True)
class PickUp:
    """Pick category ``obj`` up and hold it at the lift height (the grasp trials' task)."""

    obj: str


class PlanningFailure(Exception):
    """No plan: ``keyframe`` names the keyframe that failed (None when the task itself cannot be
    planned, e.g. its object is not seen); ``reason`` says why."""

    def __init__(self, reason: str, keyframe: str | None = None):
        self.reason = reason
        self.keyframe = keyframe
        super().__init__(f"keyframe {keyframe!r}: {reason}" if keyframe else reason)


@dataclasses.dataclass(frozen=True)
class Keyframe:
    """A tcp pose to reach (X_WG, world frame, m), the jaw opening (m) commanded on the way to
    it, and the least time (s) to take getting there."""

    name: str
    X_WG: RigidTransform
    opening: float
    min_duration: float


@dataclasses.dataclass(frozen=True)
class PlanConfig:
    """Heights in metres (world frame), durations in seconds."""

    approach_height: float = 0.06  # fingertips above the object's top at pre_grasp
    lift_height: float = 0.16  # the lift raises the tcp this much above the grasp
    transport_height: float = 0.22  # the tcp's least height above a target's top in transport
    # The held object's bottom this far above the target's top at place, by the target's kind.
    place_clearance: tuple[tuple[str, float], ...] = (("block", 0.015), ("plate", 0.008),
                                                      ("cup", 0.015))
    retreat_height: float = 0.12  # the tcp rises this much after releasing
    move_s: float = 0.6  # least duration of any motion
    approach_s: float = 1.0  # least duration of the moves down to and up from a grasp or place
    close_s: float = 0.8  # jaws closing
    release_s: float = 0.6  # jaws opening
    jaw_speed: float = 0.15  # m/s: how fast the commanded opening changes (each finger half of it)
    speed_fraction: float = 0.5  # of the UR5's joint velocity limits
    path_check_dt: float = 0.05  # the planned path is checked against the table at this step


def _raised(X: RigidTransform, dz: float) -> RigidTransform:
    return RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, dz])


def pick_keyframes(grasp: GraspPose, config: PlanConfig = PlanConfig()) -> list[Keyframe]:
    """pre_grasp, grasp, close, lift for a top-down grasp."""
    X = grasp.X_WG
    pre_dz = grasp.top_z + FINGERTIP_BELOW_TCP + config.approach_height - X.translation()[2]
    return [
        Keyframe("pre_grasp", _raised(X, pre_dz), grasp.opening_m, config.move_s),
        Keyframe("grasp", X, grasp.opening_m, config.approach_s),
        Keyframe("close", X, 0.0, config.close_s),
        Keyframe("lift", _raised(X, config.lift_height), 0.0, config.approach_s),
    ]


def place_keyframes(grasp: GraspPose, target_xy: np.ndarray, target_top: float, target_kind: str,
                    config: PlanConfig = PlanConfig()) -> list[Keyframe]:
    """transport, place, release, retreat: the object held by ``grasp`` (tcp at the grasp's
    height above the object's bottom) put on/into a target whose top is at ``target_top``
    with its centre at ``target_xy`` (m, world)."""
    clearance = dict(config.place_clearance)[target_kind]
    R = grasp.X_WG.rotation()
    place_z = target_top + clearance + grasp.X_WG.translation()[2]
    X_place = RigidTransform(R, [target_xy[0], target_xy[1], place_z])
    transport_z = max(target_top + config.transport_height,
                      grasp.X_WG.translation()[2] + config.lift_height)
    return [
        Keyframe("transport", _raised(X_place, transport_z - place_z), 0.0, config.move_s),
        Keyframe("place", X_place, 0.0, config.approach_s),
        Keyframe("release", X_place, grasp.opening_m, config.release_s),
        Keyframe("retreat", _raised(X_place, config.retreat_height), grasp.opening_m,
                 config.approach_s),
    ]


def _turned(keyframes: list[Keyframe]) -> list[Keyframe]:
    """The same keyframes with the gripper turned by pi about its own z (the symmetric grasp)."""
    R_turn = RotationMatrix.MakeZRotation(np.pi)
    return [dataclasses.replace(k, X_WG=RigidTransform(k.X_WG.rotation() @ R_turn,
                                                       k.X_WG.translation()))
            for k in keyframes]


def solve_keyframes(ik: ArmIk, q_start: np.ndarray, keyframes: list[Keyframe]) -> list[np.ndarray]:
    """Each keyframe's joint angles, seeded with the previous solution; raises PlanningFailure."""
    qs = []
    q_prev = np.asarray(q_start, dtype=float)[:6]
    previous = None
    for keyframe in keyframes:
        if previous is not None and keyframe.X_WG.IsExactlyEqualTo(previous.X_WG):
            q = q_prev  # only the jaws move
        else:
            result = ik.solve(keyframe.X_WG, q_prev)
            if not result.success:
                p = keyframe.X_WG.translation()
                raise PlanningFailure(
                    f"beyond the arm's reach: no inverse kinematics solution for the tcp at "
                    f"({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m (best: "
                    f"{result.position_error * 1000:.1f} mm, {np.degrees(result.angle_error):.1f} "
                    f"deg off)", keyframe.name)
            q = result.q
        qs.append(q)
        q_prev, previous = q, keyframe
    return qs


def check_path(ik: ArmIk, plan: ArmPlan, dt: float) -> None:
    """Raises PlanningFailure naming the keyframe whose segment takes a clearance point of the
    arm (``ik.CLEARANCE_POINTS``) more than 2 mm below its allowed height."""
    ends = sorted(plan.keyframe_times.items(), key=lambda item: item[1])
    times = np.minimum(np.arange(0.0, plan.duration + dt, dt), plan.duration)
    heights = ik.clearance_heights([plan.q.value(t)[:, 0] for t in times])  # (samples, points)
    for t, row in zip(times, heights):
        for (frame_name, _, z_min), z in zip(CLEARANCE_POINTS, row):
            if z < z_min - 0.002:
                name = next(n for n, t_end in ends if t_end >= t - 1e-9)
                raise PlanningFailure(f"the path there takes {frame_name} down to z = {z:.3f} m, "
                                      f"below {z_min:.3f} m", name)


def plan_keyframes(ik: ArmIk, q_start: np.ndarray, keyframes: list[Keyframe],
                   config: PlanConfig = PlanConfig(), return_home: bool = False) -> ArmPlan:
    """The timed, checked plan through ``keyframes`` from ``q_start`` (6, rad), trying the
    grasp's two symmetric yaws (see the module docstring). With ``return_home`` the plan ends
    with a joint-space move back to ``q_start`` (keyframe ``home``), jaws open, which leaves the
    robot camera's view clear for the next task."""
    q_start = np.asarray(q_start, dtype=float)[:6]
    options = [keyframes, _turned(keyframes)]
    firsts = [ik.solve(k[0].X_WG, q_start) for k in options]
    # The yaw that turns the last wrist joint least first; an infeasible one last.
    order = sorted(range(2), key=lambda i: (not firsts[i].success,
                                            abs(firsts[i].q[5] - q_start[5]) if firsts[i].success
                                            else 0.0))
    failure = None
    for i in order:
        try:
            qs = solve_keyframes(ik, q_start, options[i])
            names = [k.name for k in options[i]]
            openings = [k.opening for k in options[i]]
            durations = [k.min_duration for k in options[i]]
            if return_home:
                qs, names = qs + [q_start], names + ["home"]
                openings, durations = openings + [openings[-1]], durations + [config.move_s]
            plan = time_keyframes(q_start, names, qs, openings, durations, ik.velocity_limits,
                                  config.speed_fraction, config.jaw_speed)
            check_path(ik, plan, config.path_check_dt)
            return plan
        except PlanningFailure as error:
            failure = failure or error
    raise failure


def find_grasp(grasps: list[Grasp], category: str) -> Grasp:
    """The best-scoring grasp labelled ``category``; PlanningFailure when there is none."""
    found = [g for g in grasps if g.label == category]
    if not found:
        seen = sorted({g.label for g in grasps})
        raise PlanningFailure(f"object {category} not found (seen: {', '.join(seen) or 'nothing'})")
    return max(found, key=lambda g: g.score)


def plan_task(ik: ArmIk, task: PickPlace | PickUp, grasps: list[Grasp], depth_image: np.ndarray,
              camera: CameraModel, q_start: np.ndarray, config: PlanConfig = PlanConfig(),
              max_opening: float = MAX_OPENING) -> ArmPlan:
    """The plan for a PickPlace or PickUp task from the robot camera's grasps and depth image,
    starting at the UR5's joint angles ``q_start``; raises PlanningFailure."""
    if isinstance(task, Idle):
        raise PlanningFailure(f"nothing to plan for an idle task ({task.reason})")
    try:
        grasp = grasp_to_pose(find_grasp(grasps, task.obj), depth_image, camera, max_opening)
    except ValueError as error:
        raise PlanningFailure(str(error), "grasp") from None
    keyframes = pick_keyframes(grasp, config)
    if isinstance(task, PickPlace):
        try:
            target_xy, target_top = surface_point(find_grasp(grasps, task.target), depth_image,
                                                  camera)
        except ValueError as error:
            raise PlanningFailure(str(error), "place") from None
        keyframes += place_keyframes(grasp, target_xy, target_top,
                                     labels.category(task.target).kind, config)
    return plan_keyframes(ik, q_start, keyframes, config, return_home=isinstance(task, PickPlace))
