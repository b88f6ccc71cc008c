"""CameraRecorder alone in a diagram, its image inputs fixed: what it samples, when, and how its
state is copied."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from systems.camera_recorder import CameraRecorder

H, W = 4, 6


def colour(value: int) -> ImageRgba8U:
    image = ImageRgba8U(W, H)
    image.mutable_data[:] = value
    return image


@pytest.fixture
def recorder_and_simulator():
    recorder = CameraRecorder(period=0.1)
    simulator = Simulator(recorder)
    return recorder, simulator


def test_samples_at_its_period_what_the_camera_showed_then(recorder_and_simulator):
    recorder, simulator = recorder_and_simulator
    context = simulator.get_mutable_context()
    port = recorder.GetInputPort("color_image")
    port.FixValue(context, colour(10))
    depth = ImageDepth32F(W, H)
    depth.mutable_data[:] = 0.85
    recorder.GetInputPort("depth_image").FixValue(context, depth)
    simulator.AdvanceTo(0.15)
    port.FixValue(context, colour(200))
    simulator.AdvanceTo(0.35)

    frames = recorder.frames(context)
    assert [round(f.time, 6) for f in frames] == [0.0, 0.1, 0.2, 0.3]
    assert [int(f.rgb[0, 0, 0]) for f in frames] == [10, 10, 200, 200]
    assert frames[0].rgb.shape == (H, W, 3) and frames[0].rgb.dtype == np.uint8
    assert frames[0].depth.shape == (H, W) and np.allclose(frames[0].depth, 0.85)
    assert frames[0].label is None  # the label port is not connected


def test_recorded_images_are_read_only_and_shared_by_copies_of_the_state(recorder_and_simulator):
    """Drake copies abstract state on every update: the images must not be copied with it, or a
    recording costs time and memory quadratic in its length."""
    recorder, simulator = recorder_and_simulator
    context = simulator.get_mutable_context()
    recorder.GetInputPort("color_image").FixValue(context, colour(7))
    simulator.AdvanceTo(0.25)

    frames = recorder.frames(context)
    with pytest.raises(ValueError):
        frames[0].rgb[0, 0, 0] = 0
    copied = recorder.frames(context.Clone())
    assert len(copied) == 3 and all(a.rgb is b.rgb for a, b in zip(frames, copied))
