"""`v2c eval calibration`: how well the calibration board recovers the demo camera's pose.

The board of the scenario (``calibration_board``) is rendered on the empty station table from
``poses`` demo camera poses: the poses the held-out ``demo_camera`` shift films its clips from
(``shifts.moved_camera`` on the stream ``shift_rng(seed, "demo_camera", 2, i)`` that
``synth.demos.sample_demo`` draws clip i's pose from; 10-20 degrees oblique, 15 cm higher or
lower). Each image is calibrated (``calibration.estimate_camera_pose``) and compared with the
pose it was rendered from: the camera's position (mm) and rotation (degrees) errors, and the
table error (mm), how far a point of the table region the demonstrations use lands from itself
when an image is traced back to the table with the estimated pose (``calibration.table_error``).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from v2c_drake.apps.demo_data import render_board_view
from v2c_drake.calibration import estimate_camera_pose, table_error
from v2c_drake.planning.grasp_pose import CameraModel
from v2c_drake.progress import progress_bar
from v2c_drake.scenario import Scenario
from v2c_drake.synth.demos import REGION, filmed_from

TABLE_REGION = (tuple(REGION.x), tuple(REGION.y))  # m: where the demonstrations' objects stand


def moved_pose(scenario: Scenario, seed: int, index: int) -> RigidTransform:
    """The demo camera's pose in clip ``index`` of a ``demo_camera``-shifted set of ``seed``."""
    return filmed_from({"seed": seed, "index": index, "shifts": ["demo_camera"]}, scenario.demo_camera)


def evaluate(scenario: Scenario, poses: int, seed: int, progress: bool = True) -> dict:
    """The report (module docstring): per pose its errors, and the summary over the poses."""
    K = CameraModel.from_config(scenario.demo_camera).K
    rows = []
    for i in progress_bar(range(poses), desc="calibration", unit="pose", disable=not progress):
        X_WC = moved_pose(scenario, seed, i)
        found = estimate_camera_pose(render_board_view(scenario, X_WC), K, scenario.calibration_board)
        if found is None:
            rows.append({"pose": i, "found": False})
            continue
        angle = RotationMatrix(found.X_WC.rotation().inverse() @ X_WC.rotation()).ToAngleAxis().angle()
        table = table_error(X_WC, found.X_WC, K, TABLE_REGION)
        rows.append({"pose": i, "found": True, "markers": found.markers, "rms_px": found.rms_px,
                     "position_mm": 1000 * float(np.linalg.norm(found.X_WC.translation() - X_WC.translation())),
                     "rotation_deg": float(np.degrees(angle)), "table_mean_mm": 1000 * float(table.mean()),
                     "table_max_mm": 1000 * float(table.max())})
    found = [r for r in rows if r["found"]]
    summary = {"poses": poses, "seed": seed, "found": len(found)}
    for key in ("position_mm", "rotation_deg", "table_mean_mm", "table_max_mm"):
        values = np.array([r[key] for r in found]) if found else np.array([np.nan])
        summary[key] = {"median": float(np.median(values)), "max": float(np.max(values))}
    return {"summary": summary, "poses": rows}


def format_table(report: dict) -> str:
    s = report["summary"]
    lines = [f"calibration board, {s['found']}/{s['poses']} demo camera poses found "
             f"(demo_camera shift, seed {s['seed']})",
             f"{'error':<22} {'median':>8} {'max':>8}"]
    for key, name in (("position_mm", "camera position, mm"), ("rotation_deg", "camera rotation, deg"),
                      ("table_mean_mm", "table, mean mm"), ("table_max_mm", "table, worst point mm")):
        lines.append(f"{name:<22} {s[key]['median']:>8.2f} {s[key]['max']:>8.2f}")
    return "\n".join(lines)
