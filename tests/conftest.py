"""The tests' own scenario, inline (as Drake's ``LoadScenario(data=...)``): system tests build
their diagrams from it, never from the shipped scenario files, so editing a shipped scenario
breaks no test but those about that scenario.

The fixture ``scenario_yaml(...)`` gives the YAML text: the station, the robot and demo cameras,
four blocks (red, blue, green, yellow) on the table, one demonstration, and oracle perception;
each part can be replaced. ``make_scenario(...)`` loads it (``load_scenario_text``);
``four_blocks`` is the scenario as it stands.
"""

import pytest

from v2c_drake.scenario import Scenario, load_scenario_text

STATION = """\
directives:
- add_directives:
    file: package://v2c_drake_models/station.dmd.yaml
"""

CAMERAS = """\
cameras:
  robot_camera:
    width: 480
    height: 360
    focal: !FovDegrees {y: 45}
    z_near: 0.1
    z_far: 2.0
    fps: 10
    rgb: true
    depth: true
    label: true
    background: {rgba: [0.55, 0.6, 0.65, 1.0]}
    X_PB:
      base_frame: world
      translation: [0.52, 0.0, 0.85]
      rotation: !Rpy {deg: [180, 0, -90]}
demo_camera:
  width: 240
  height: 240
  focal: !FovDegrees {y: 50}
  z_near: 0.1
  z_far: 2.5
  fps: 15
  X_PB:
    base_frame: world
    translation: [0.52, 0.0, 0.95]
    rotation: !Rpy {deg: [180, 0, -90]}
"""

FOUR_BLOCKS = """\
- {category: red_block, xy: [0.45, 0.16], yaw_deg: 20}
- {category: blue_block, xy: [0.58, -0.14], yaw_deg: -10}
- {category: green_block, xy: [0.62, 0.10], yaw_deg: 40}
- {category: yellow_block, xy: [0.40, -0.05], yaw_deg: 5}
"""

QUIET_VISUALIZATION = """\
visualization:
  publish_proximity: false
  publish_contacts: false
  publish_inertia: false
"""


def _scenario_yaml(objects: str = FOUR_BLOCKS,
                  demonstrations: tuple[str, ...] = ("righthand stack red_block on blue_block",),
                  grasp_detector: str = "!OracleGrasps {}",
                  captioner: str = "!OracleCaption {}") -> str:
    """The test scenario's YAML: ``objects`` a YAML list of objects, ``demonstrations`` their
    commands, ``grasp_detector`` and ``captioner`` the blocks' YAML (tag and fields)."""
    demos = "".join(f"\n- command: {command}" for command in demonstrations) or " []"
    return (f"random_seed: 0\nsimulation_duration: 5.0\n{STATION}objects:\n{objects}{CAMERAS}"
            f"demonstrations:{demos}\n"
            f"grasp_detector: {grasp_detector}\ncaptioner: {captioner}\n{QUIET_VISUALIZATION}")


@pytest.fixture(scope="session")
def scenario_yaml():
    """``scenario_yaml(**parts)``: the test scenario's YAML text (parts as ``_scenario_yaml``)."""
    return _scenario_yaml


@pytest.fixture(scope="session")
def make_scenario():
    """``make_scenario(**parts)``: ``load_scenario_text(scenario_yaml(**parts))``."""
    def make(**parts) -> Scenario:
        return load_scenario_text(_scenario_yaml(**parts), source="<test scenario>")
    return make


@pytest.fixture(scope="session")
def four_blocks(make_scenario) -> Scenario:
    """The four blocks with oracle perception and one demonstration (red on blue). Tests that
    change it must change a copy (``dataclasses.replace``)."""
    return make_scenario()


@pytest.fixture
def kill_after_checkpoints(monkeypatch):
    """``kill_after_checkpoints(*counts)``: from then on every training checkpoint is written as
    usual (``kit.fit``), and right after the ``counts``-th ones (1, 2, ...) the run is killed
    (KeyboardInterrupt), as by a user's Ctrl-C; returns the list of the written checkpoints'
    stages, which grows as they are written."""
    from v2c_drake.kit import fit

    def arm(*counts: int) -> list[str]:
        real_save, stages = fit.save_checkpoint, []

        def save_then_die(*args, **kwargs):
            real_save(*args, **kwargs)
            stages.append(kwargs["stage"])
            if len(stages) in counts:
                raise KeyboardInterrupt

        monkeypatch.setattr(fit, "save_checkpoint", save_then_die)
        return stages

    return arm
