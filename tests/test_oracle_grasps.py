"""OracleGrasps: ground-truth grasps from the rendered label image, labelled by category, centred
on the objects' images."""

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from systems.oracle_grasps import OracleGraspSystem
from systems.station import make_station, object_labels
from v2c_drake import labels
from v2c_drake.planning.grasp_pose import CameraModel, world_to_pixel
from v2c_drake.scenario import resolve_placements


def test_oracle_grasps_label_and_locate_every_object(four_blocks):
    scenario = four_blocks
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(scenario))
    placements = resolve_placements(scenario)
    oracle = builder.AddNamedSystem(
        "oracle", OracleGraspSystem(object_labels(station.GetSubsystemByName("plant"), placements)))
    builder.Connect(station.GetOutputPort("robot_camera.label_image"),
                    oracle.GetInputPort("label_image"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    grasps = oracle.GetOutputPort("grasps").Eval(oracle.GetMyContextFromRoot(context))

    assert sorted(g.label for g in grasps) == sorted(p.category for p in placements)
    camera = CameraModel.from_config(scenario.cameras["robot_camera"])
    for placement in placements:
        grasp = next(g for g in grasps if g.label == placement.category)
        top = labels.category(placement.category).height
        u, v, _ = world_to_pixel(np.array([placement.x, placement.y, top]), camera)
        # The top face's centre, within the few pixels that the visible side faces add.
        assert np.hypot(grasp.x - u, grasp.y - v) < 6.0, placement.category
        # A 5 cm block seen from about 0.8 m is about 27 pixels across.
        assert 22 < grasp.opening_px < 40
