"""Planning: pixels + depth to grasp poses, keyframe IK across the workspace, timed trajectories
within the UR5's limits, and failures that name the keyframe."""

import dataclasses
import math

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from systems.station import make_control_plant
from v2c_drake.gnet.grasp import Grasp, find_clusters
from v2c_drake.planning.grasp_pose import (CameraModel, GraspPose, grasp_to_pose, pixel_to_world,
                                           top_down_rotation, world_to_pixel)
from v2c_drake.planning.ik import CLEARANCE_POINTS, ArmIk
from v2c_drake.planning.plan import (PlanConfig, PlanningFailure, pick_keyframes, place_keyframes,
                                     plan_keyframes)

HOME = np.array([3.1416, -1.9, 1.9, -1.5708, -1.5708, 0.0])


@pytest.fixture(scope="module")
def scenario(four_blocks):
    return four_blocks


@pytest.fixture(scope="module")
def ik(scenario):
    return ArmIk(make_control_plant(scenario))


@pytest.fixture(scope="module")
def camera(scenario):
    return CameraModel.from_config(scenario.cameras["robot_camera"])


def synthetic_depth(camera, box_centre, box_yaw, box_size, box_height):
    """Depth image of the table (z = 0) with a box's top face at z = box_height."""
    v, u = np.mgrid[0:camera.height, 0:camera.width].astype(float)
    rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)])
    R = camera.X_WC.rotation().matrix()
    ray_z = np.tensordot(R[2], rays, axes=1)
    z_cam = camera.X_WC.translation()[2]
    depth = (0.0 - z_cam) / ray_z
    top_depth = (box_height - z_cam) / ray_z
    p = camera.X_WC.translation()[:, None, None] + np.tensordot(R, rays * top_depth, axes=1)
    c, s = math.cos(box_yaw), math.sin(box_yaw)
    dx, dy = p[0] - box_centre[0], p[1] - box_centre[1]
    inside = (np.abs(c * dx + s * dy) <= box_size[0] / 2) & (np.abs(-s * dx + c * dy) <= box_size[1] / 2)
    depth[inside] = top_depth[inside]
    return depth.astype(np.float32)


def test_camera_model_matches_the_scenario_camera(camera):
    # The robot camera is 0.85 m above (0.52, 0): the image centre sees that point of the table;
    # image right is world -y and image down is world -x.
    np.testing.assert_allclose(pixel_to_world(camera.cx, camera.cy, 0.85, camera), [0.52, 0, 0],
                               atol=1e-9)
    right = pixel_to_world(camera.cx + 100, camera.cy, 0.85, camera)
    down = pixel_to_world(camera.cx, camera.cy + 100, 0.85, camera)
    assert right[1] < -0.1 and abs(right[0] - 0.52) < 1e-9
    assert down[0] < 0.42 and abs(down[1]) < 1e-9
    u, v, d = world_to_pixel([0.6, -0.2, 0.05], camera)
    np.testing.assert_allclose(pixel_to_world(u, v, d, camera), [0.6, -0.2, 0.05], atol=1e-9)


def silhouette_grasp(camera, centre, yaw, size, height):
    """The grasp generator's rectangle of a box standing on the table as the camera sees it:
    the convex hull of its eight projected corners, filled (sides included, as in a real mask)."""
    c, s = math.cos(yaw), math.sin(yaw)
    corners = [[centre[0] + c * a - s * b, centre[1] + s * a + c * b, z]
               for a in (-size[0] / 2, size[0] / 2) for b in (-size[1] / 2, size[1] / 2)
               for z in (0.0, height)]
    uv = np.array([world_to_pixel(p, camera)[:2] for p in corners], dtype=np.float32)
    mask = np.zeros((camera.height, camera.width), np.uint8)
    cv2.fillConvexPoly(mask, np.round(cv2.convexHull(uv)).astype(np.int32), 1)
    (grasp,) = [c.grasp for c in find_clusters(mask)]
    return dataclasses.replace(grasp, label="box")


@pytest.mark.parametrize("centre, size, height, tolerance", [
    ((0.58, 0.12), (0.08, 0.05), 0.05, 2e-3),  # a block near the image centre
    ((0.70, -0.18), (0.07, 0.07), 0.10, 5e-3),  # a pear's size, far off the camera's axis
])
def test_grasp_pose_from_the_silhouette_and_depth_with_holes(camera, centre, size, height, tolerance):
    """The tcp goes to the object's centre, not to where the ray through the silhouette's centre
    meets the object's top (for the tall box 1.25 cm towards the camera's axis)."""
    yaw = math.radians(25)
    depth = synthetic_depth(camera, centre, yaw, size, box_height=height)
    u, v, _ = world_to_pixel([*centre, height], camera)
    depth[int(v) - 3:int(v) + 3, int(u) - 3:int(u) + 3] = np.nan  # holes: no return
    depth[int(v) + 5, :] = np.inf
    depth[int(v) - 6, :] = 0.0
    pose = grasp_to_pose(silhouette_grasp(camera, centre, yaw, size, height), depth, camera)
    assert pose.top_z == pytest.approx(height, abs=2e-3)
    # the silhouette is wider than the top: its sides show
    assert size[1] - 1e-3 < pose.width_m < size[1] + 0.02
    assert pose.opening_m > pose.width_m + 0.01
    p = pose.X_WG.translation()
    np.testing.assert_allclose(p[:2], centre, atol=tolerance)
    assert 0.02 < p[2] < height  # between the table and the top, fingertips clear of the table
    R = pose.X_WG.rotation().matrix()
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-9)  # pointing down
    if size[0] > size[1]:
        short_side = [-math.sin(yaw), math.cos(yaw), 0.0]
        assert abs(np.dot(R[:, 1], short_side)) == pytest.approx(1.0, abs=0.02)  # closes across it


def test_grasp_pose_without_depth_is_an_error(camera):
    depth = np.full((camera.height, camera.width), np.nan, dtype=np.float32)
    with pytest.raises(ValueError, match="no valid depth"):
        grasp_to_pose(Grasp(240, 180, 0.0, 40, 30, label="red_block"), depth, camera)


def test_ik_reaches_poses_across_the_workspace(ik):
    rng = np.random.default_rng(0)
    for x in (0.35, 0.5, 0.7):
        for y in (-0.3, 0.0, 0.3):
            for z in (0.03, 0.15, 0.3):
                yaw = rng.uniform(-math.pi, math.pi)
                X_WG = RigidTransform(top_down_rotation([math.cos(yaw), math.sin(yaw), 0]), [x, y, z])
                result = ik.solve(X_WG, HOME)
                assert result.success, f"no solution at ({x}, {y}, {z})"
                X = ik.tcp_pose(result.q)
                assert np.linalg.norm(X.translation() - [x, y, z]) <= 2e-3
                angle = X.rotation().InvertAndCompose(X_WG.rotation()).ToAngleAxis().angle()
                assert angle <= math.radians(1.0) + 1e-6
                assert np.all(result.q >= ik.lower) and np.all(result.q <= ik.upper)


def grasp_at(x, y, yaw, top=0.05, width=0.05):
    X_WG = RigidTransform(top_down_rotation([-math.sin(yaw), math.cos(yaw), 0]), [x, y, 0.028])
    return GraspPose(X_WG=X_WG, opening_m=width + 0.025, top_z=top, width_m=width)


def test_a_lift_keeps_the_arm_on_its_branch(ik):
    """A 16 cm lift for which SNOPT, started at the seed, flipped the wrist by pi (task 12 of
    `v2c eval tasks`, the arm then swung the block through the air): every joint stays near."""
    q_close = np.array([0.2729081376296922, -1.3525441519916444, 2.047437263291535,
                        -2.248237330076153, -1.5709095799853285, 0.6532463602120535])
    c, s = 0.37139059446143247, 0.9284767236423237
    R_WG = RotationMatrix(np.array([[-c, -s, 0.0], [-s, c, 0.0], [0.0, 0.0, -1.0]]))
    result = ik.solve(RigidTransform(R_WG, [0.43574681404406146, 0.2345603619415618, 0.188]), q_close)
    assert result.success
    assert np.abs(result.q - q_close).max() < 0.5


def test_pick_and_place_trajectory_respects_limits_and_clears_the_table(ik):
    config = PlanConfig()
    grasp = grasp_at(0.45, 0.2, 0.4)
    keyframes = pick_keyframes(grasp, config) + place_keyframes(
        grasp, np.array([0.62, -0.18]), 0.09, "cup", config)
    plan = plan_keyframes(ik, HOME, keyframes, config)
    names = list(plan.keyframe_times)
    assert names == ["pre_grasp", "grasp", "close", "lift", "transport", "place", "release",
                     "retreat"]
    np.testing.assert_allclose(plan.desired_state(0.0)[:6], HOME, atol=1e-12)
    states = [plan.desired_state(t) for t in np.linspace(0.0, plan.duration, 600)]
    for x in states:
        q, v = x[:6], x[6:]
        assert np.all(q >= ik.lower) and np.all(q <= ik.upper)
        assert np.all(np.abs(v) <= config.speed_fraction * ik.velocity_limits + 1e-9)
    z_min = np.array([z for _, _, z in CLEARANCE_POINTS])
    assert np.all(ik.clearance_heights([x[:6] for x in states]) > z_min - 0.002)
    # The keyframes are reached: the grasp, and the place above the cup's rim.
    X = ik.tcp_pose(plan.desired_state(plan.keyframe_times["grasp"])[:6])
    np.testing.assert_allclose(X.translation(), grasp.X_WG.translation(), atol=2e-3)
    X = ik.tcp_pose(plan.desired_state(plan.keyframe_times["place"])[:6])
    np.testing.assert_allclose(X.translation()[:2], [0.62, -0.18], atol=2e-3)
    assert X.translation()[2] > 0.09 + 0.028
    # Jaws: open on the approach, closed by `close` and until `release`, then open.
    times = plan.keyframe_times
    assert plan.gripper_opening(times["grasp"] - 0.1) == pytest.approx(0.075)
    assert plan.gripper_opening(times["grasp"]) == pytest.approx(0.075)  # still open at the grasp
    assert plan.gripper_opening(times["close"]) == 0.0
    assert plan.gripper_opening(times["transport"] + 0.1) == 0.0
    assert plan.gripper_opening(times["place"]) == 0.0
    assert plan.gripper_opening(times["release"]) == pytest.approx(0.075)
    assert plan.gripper_opening(plan.duration) == pytest.approx(0.075)
    # ... and they move no faster than the configured jaw speed (nor snap shut on the object)
    t = np.linspace(0.0, plan.duration, 4001)
    rate = np.abs(np.diff([plan.gripper_opening(ti) for ti in t])) / np.diff(t)
    assert rate.max() <= config.jaw_speed * 1.001


def test_symmetric_grasp_picks_the_yaw_that_turns_the_wrist_less(ik):
    # Two grasps of the same object differing by pi in yaw give the same plan.
    plans = [plan_keyframes(ik, HOME, pick_keyframes(grasp_at(0.5, -0.1, yaw)))
             for yaw in (0.3, 0.3 + math.pi)]
    np.testing.assert_allclose(plans[0].desired_state(plans[0].duration),
                               plans[1].desired_state(plans[1].duration), atol=1e-3)
    first = plans[0].desired_state(plans[0].keyframe_times["pre_grasp"])[:6]
    assert abs(first[5] - HOME[5]) <= math.pi / 2 + 0.2


def test_unreachable_keyframe_is_named(ik):
    with pytest.raises(PlanningFailure) as failure:
        plan_keyframes(ik, HOME, pick_keyframes(grasp_at(0.95, 0.45, 0.0)))
    assert failure.value.keyframe == "pre_grasp"
    grasp = grasp_at(0.5, 0.0, 0.0)
    with pytest.raises(PlanningFailure) as failure:
        plan_keyframes(ik, HOME, pick_keyframes(grasp) + place_keyframes(
            grasp, np.array([1.0, -0.5]), 0.05, "block"))
    assert failure.value.keyframe == "transport"
    assert "transport" in str(failure.value)
