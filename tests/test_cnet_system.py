"""CNetSystem samples the frame stream at the clip's rate and emits one caption, with the VDM and
views it was made from, at its end."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from systems.cnet_system import CNetSystem
from systems.demo_video_source import DemoVideoSource
from v2c_drake.cnet.encoder import FrameEncoder
from v2c_drake.cnet.features import encode_clip, video_inputs
from v2c_drake.cnet.inference import VdmViews, VideoCaptioner, predict
from v2c_drake.cnet.maskers import GroundTruthMasker
from v2c_drake.cnet.model import CNet, model_config
from v2c_drake.cnet.train import ENCODER_CONFIG
from v2c_drake.commands import VOCABULARY


def _run(captioner, frames, fps=15.0):
    """(sentence, vdm_views) half a frame before the clip ends, and a second after."""
    builder = DiagramBuilder()
    source = builder.AddSystem(DemoVideoSource(frames, fps))
    cnet = builder.AddSystem(CNetSystem(captioner, fps))
    builder.Connect(source.GetOutputPort("frame"), cnet.GetInputPort("frame"))
    builder.Connect(source.GetOutputPort("clip_done"), cnet.GetInputPort("clip_done"))
    simulator = Simulator(builder.Build())
    context = cnet.GetMyContextFromRoot(simulator.get_mutable_context())

    def outputs():
        return tuple(cnet.GetOutputPort(port).Eval(context) for port in ("sentence", "vdm_views"))

    simulator.AdvanceTo(source.duration - 0.5 / fps)
    before = outputs()
    simulator.AdvanceTo(source.duration + 1.0)
    return before, outputs()


def _captioner(frames, model="cnet"):
    """An untrained caption model ``model`` with the ground-truth masks of ``_instances``."""
    return VideoCaptioner(CNet(model_config(model)), FrameEncoder(ENCODER_CONFIG).extractor(),
                          GroundTruthMasker(*_instances(frames)))


def _instances(frames):
    """Instance images of a first and last frame where one square moved right."""
    first, last = (np.zeros(frames.shape[1:3], np.uint8) for _ in range(2))
    first[4:12, 4:12] = 1
    last[4:12, 18:26] = 1
    return first, last


def test_sentence_and_views_once_the_clip_has_ended():
    frames = np.stack([np.full((8, 8, 3), i, np.uint8) for i in range(12)])
    shown = VdmViews(vdm=np.ones((8, 8, 3), np.uint8), views=np.full((2, 4, 4, 3), 7, np.uint8))
    calls = []

    def captioner(seen):
        calls.append(seen)
        return "righthand wait", shown

    (sentence, views), after = _run(captioner, frames)
    assert sentence == "" and views is None
    assert after == ("righthand wait", shown)
    assert len(calls) == 1 and calls[0].shape == (12, 8, 8, 3)
    assert [int(f[0, 0, 0]) for f in calls[0]] == list(range(12))  # every frame, in order


@pytest.mark.parametrize("model", ["cnet", "cnet_map", "v2c"])
def test_with_a_caption_model_the_views_are_those_it_encoded(model):
    frames = np.random.default_rng(0).integers(0, 255, (20, 32, 32, 3), dtype=np.uint8)
    captioner = _captioner(frames, model)
    (sentence, views), (after, vdm_views) = _run(captioner.caption_clip, frames)
    assert sentence == "" and views is None
    assert isinstance(after, str) and all(w in VOCABULARY for w in after.split())
    assert after == captioner(frames)
    # the very VDM and views CNet encodes for this clip (features.video_inputs), the VDM of the frame size
    sampled, vdm, views = video_inputs(frames, captioner.masker)
    np.testing.assert_array_equal(vdm_views.views, views)
    np.testing.assert_array_equal(vdm_views.vdm, vdm)
    # the caption is the model's of the F(V) it reads: the views' (CNet), the VDM's (CNet-map), none (V2C)
    frame_features, views_features, vdm_features = encode_clip(captioner.extractor, sampled, vdm, views)
    read = {"cnet": views_features[None], "cnet_map": vdm_features[None], "v2c": None}[model]
    assert after == predict(captioner.net, frame_features[None], read)[0]
    assert vdm_views.views.dtype == np.uint8 and vdm_views.views.shape[0] == 2
    assert vdm_views.views[0].any()  # the moved square is in the moved view
    assert vdm_views.vdm.shape == (32, 32, 3) and vdm_views.vdm.dtype == np.uint8
    assert not vdm_views.views.flags.writeable and not vdm_views.vdm.flags.writeable
