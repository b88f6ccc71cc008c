"""Motion planning for the UR5: grasp poses from pixels and depth (grasp_pose), keyframe inverse
kinematics (ik), timed joint trajectories (trajectory), and pick / pick-and-place plans (plan).
Pure library: no Drake systems or ports here (systems/pick_place_planner.py adapts it)."""
