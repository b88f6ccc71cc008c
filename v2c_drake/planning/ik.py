"""Inverse kinematics of the UR5 + gripper for one keyframe: the tcp at a pose in the world.

Each keyframe is solved with pydrake's InverseKinematics on the control plant (UR5 and gripper
alone, see ``systems.station.make_control_plant``): the tcp frame within ``position_tolerance``
(m) of the wanted position and ``orientation_tolerance`` (rad) of the wanted orientation, the
fingertips and the wrist kept above the table, seeded with the previous keyframe's solution and
a quadratic cost towards it (so consecutive keyframes stay on one arm branch and the joints move
little), that solution first turned towards the target by the shoulder pan (the azimuth about
the base) and the last wrist joint (the yaw), which a local solver cannot be trusted to find
from afar. The finger joints are not part of the problem (held at zero).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import Solve

from v2c_drake.planning.gripper import FINGERTIP_BELOW_TCP

TCP_FRAME = "tcp"
# A solution that moves a joint further than this from its seed (rad) is tried again from a
# start RESTART_OFFSET (rad, every joint: the fingers are held at zero by a constraint) beside
# the seed (``ArmIk.solve``).
RESTART_JUMP = 1.0
RESTART_OFFSET = 1e-3
# Points kept above the table: (frame, point in that frame (m), lowest z in the world (m)).
CLEARANCE_POINTS = (
    ("left_pad", (0.0, 0.0, FINGERTIP_BELOW_TCP), 0.004),
    ("right_pad", (0.0, 0.0, FINGERTIP_BELOW_TCP), 0.004),
    ("wrist_1_link", (0.0, 0.0, 0.0), 0.08),
    ("wrist_2_link", (0.0, 0.0, 0.0), 0.08),
    ("wrist_3_link", (0.0, 0.0, 0.0), 0.08),
)


@dataclasses.dataclass(frozen=True)
class IkResult:
    """One solved keyframe: ``q`` (6 UR5 joint angles, rad), or None when infeasible, with the
    tcp's errors from the target at the solution (m, rad)."""

    q: np.ndarray | None
    position_error: float
    angle_error: float

    @property
    def success(self) -> bool:
        return self.q is not None


class ArmIk:
    """Keyframe inverse kinematics on ``control_plant`` (a finalised plant holding the UR5,
    whose six joints are its first six positions, and the gripper with a ``tcp`` frame)."""

    def __init__(self, control_plant: MultibodyPlant, position_tolerance: float = 1e-3,
                 orientation_tolerance: float = math.radians(1.0), cost_weight: float = 1.0):
        self.plant = control_plant
        self.position_tolerance = position_tolerance
        self.orientation_tolerance = orientation_tolerance
        self.cost_weight = cost_weight
        self._tcp = control_plant.GetFrameByName(TCP_FRAME)
        self._nq = control_plant.num_positions()
        self.lower = control_plant.GetPositionLowerLimits()[:6]
        self.upper = control_plant.GetPositionUpperLimits()[:6]
        self.velocity_limits = control_plant.GetVelocityUpperLimits()[:6]
        # +1 when turning the last wrist joint turns the tcp positively about its own z axis.
        q_home = control_plant.GetDefaultPositions()[:6]
        R_turned = self.tcp_pose(q_home + [0, 0, 0, 0, 0, 0.1]).rotation()
        R = (self.tcp_pose(q_home).rotation().inverse() @ R_turned).matrix()
        self._wrist_sign = 1.0 if math.atan2(R[1, 0], R[0, 0]) > 0 else -1.0

    def tcp_pose(self, q: np.ndarray) -> RigidTransform:
        """X_WG of the tcp at UR5 joint angles ``q`` (fingers closed)."""
        context = self._at(q)
        return self.plant.CalcRelativeTransform(context, self.plant.world_frame(), self._tcp)

    def clearance_heights(self, qs: list[np.ndarray]) -> np.ndarray:
        """z (m, world frame) of each of ``CLEARANCE_POINTS`` at each of the joint angles ``qs``
        (each 6, rad): (len(qs), len(CLEARANCE_POINTS)), all in one plant context (a path's
        check asks for thousands)."""
        context = self.plant.CreateDefaultContext()
        world = self.plant.world_frame()
        points = [(self.plant.GetFrameByName(name), np.reshape(point, (3, 1))) for name, point, _ in CLEARANCE_POINTS]
        heights = np.empty((len(qs), len(points)))
        for i, q in enumerate(qs):
            self.plant.SetPositions(context, self._full(q))
            for j, (frame, point) in enumerate(points):
                heights[i, j] = self.plant.CalcPointsPositions(context, frame, point, world)[2, 0]
        return heights

    def aligned_seed(self, X_WG: RigidTransform, q: np.ndarray) -> np.ndarray:
        """``q`` (6, rad) turned towards X_WG: the shoulder pan turned by the change in the tcp's
        azimuth about the base (which swings the whole arm rigidly about the world z axis; the
        base stands at the world origin), then the last wrist joint by the remaining turn about
        the tcp's z axis."""
        q = np.array(q, dtype=float)[:6]
        p_now = self.tcp_pose(q).translation()
        p_goal = X_WG.translation()
        turn = _wrap(math.atan2(p_goal[1], p_goal[0]) - math.atan2(p_now[1], p_now[0]))
        # Of the pan angles that give this azimuth, the nearest one at least 1 rad inside the
        # joint's limits (so the solver has room to move it).
        pans = [q[0] + turn + k * 2 * math.pi for k in (-1, 0, 1)]
        inside = [p for p in pans if self.lower[0] + 1.0 <= p <= self.upper[0] - 1.0] or pans
        q[0] = min(inside, key=lambda p: abs(p - q[0]))
        q[5] += self.wrist_turn(X_WG, q)
        return q

    def wrist_turn(self, X_WG: RigidTransform, q: np.ndarray) -> float:
        """The turn of the last wrist joint (rad, in [-pi, pi]) that best aligns the tcp at
        ``q`` with X_WG's orientation about the tcp's z axis."""
        R_GgoalG = self.tcp_pose(q).rotation().inverse() @ X_WG.rotation()
        R = R_GgoalG.matrix()
        return _wrap(math.atan2(R[1, 0], R[0, 0]) * self._wrist_sign)

    def solve(self, X_WG: RigidTransform, q_seed: np.ndarray) -> IkResult:
        """Joint angles that put the tcp at X_WG, starting from (and kept near) ``q_seed``
        turned towards the target (``aligned_seed``)."""
        q_seed = self.aligned_seed(X_WG, q_seed)
        ik = InverseKinematics(self.plant, with_joint_limits=True)
        q = ik.q()
        world = self.plant.world_frame()
        p = X_WG.translation()
        tol = np.full(3, self.position_tolerance)
        ik.AddPositionConstraint(self._tcp, np.zeros(3), world, p - tol, p + tol)
        ik.AddOrientationConstraint(world, X_WG.rotation(), self._tcp, RotationMatrix(),
                                    self.orientation_tolerance)
        for frame_name, point, z_min in CLEARANCE_POINTS:
            ik.AddPositionConstraint(self.plant.GetFrameByName(frame_name), np.array(point), world,
                                     np.array([-np.inf, -np.inf, z_min]), np.full(3, np.inf))
        prog = ik.get_mutable_prog()
        seed = self._full(q_seed)
        prog.AddBoundingBoxConstraint(np.zeros(self._nq - 6), np.zeros(self._nq - 6), q[6:])
        prog.AddQuadraticErrorCost(self.cost_weight * np.eye(6), seed[:6], q[:6])
        prog.SetInitialGuess(q, seed)
        result = Solve(prog)
        if np.abs(result.GetSolution(q)[:6] - seed[:6]).max() > RESTART_JUMP:
            # SNOPT started at the seed sometimes converges to a far branch of the arm's
            # kinematics (a 16 cm lift that flips the wrist by pi); a start just beside the seed
            # finds the near one. The solution nearer the seed (the lower cost) is kept.
            prog.SetInitialGuess(q, seed + RESTART_OFFSET)
            second = Solve(prog)
            if second.is_success() and (not result.is_success() or
                                        second.get_optimal_cost() < result.get_optimal_cost()):
                result = second
        q_sol = result.GetSolution(q)[:6]
        X = self.tcp_pose(q_sol)
        position_error = float(np.linalg.norm(X.translation() - p))
        angle_error = float(X.rotation().InvertAndCompose(X_WG.rotation()).ToAngleAxis().angle())
        ok = (result.is_success() and position_error <= self.position_tolerance * 1.01 * math.sqrt(3)
              and angle_error <= self.orientation_tolerance * 1.01)
        return IkResult(q=q_sol if ok else None, position_error=position_error,
                        angle_error=angle_error)

    def _at(self, q: np.ndarray):
        """A context of the plant at UR5 joint angles ``q`` (its own: the solver keeps no
        scratch state, so one ArmIk serves any number of planners; 0.06 ms to make)."""
        context = self.plant.CreateDefaultContext()
        self.plant.SetPositions(context, self._full(q))
        return context

    def _full(self, q: np.ndarray) -> np.ndarray:
        full = np.zeros(self._nq)
        full[:6] = np.asarray(q)[:6]
        return full



def _wrap(angle: float) -> float:
    """``angle`` (rad) wrapped into [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi
