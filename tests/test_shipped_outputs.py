"""The nine shipped networks compute what they computed before the learning wing was rebuilt
(faca25b): each one's outputs on seeded inputs, the sum of their magnitudes, to float rounding
(relative 1e-5; recorded with one torch thread)."""

import pytest
import torch

from v2c_drake.cnet.encoder import FrameEncoder
from v2c_drake.cnet.model import CNet
from v2c_drake.commands import encode
from v2c_drake.detectors import DETECTORS, load_detector
from v2c_drake.gnet.model import GNet
from v2c_drake.paths import SHIPPED_WEIGHTS

RECORDED = {
    "gnet_rgbd": 3508375.0193069484,
    "gnet_rgb": 2459695.0930744335,
    "frame_encoder": 1813.3471479286382,
    "cnet": 2636.761842854321,
    "v2c": 2574.995198659599,
    "grconvnet": 55210.11390880868,
    "multimodal": 4.046009020879865,
    "hybrid": 171755.87934974325,
    "multiobject": 25486.33048451552
}


def fingerprint(outputs) -> float:
    """The sum of the magnitudes of a network's floating-point outputs (a list or a dict of tensors)."""
    if isinstance(outputs, dict):
        outputs = [outputs[k] for k in sorted(outputs)]
    return float(sum(t.double().abs().sum() for t in outputs if torch.is_tensor(t) and t.is_floating_point()))

def outputs() -> dict[str, float]:
    """Network name -> the fingerprint of its outputs on inputs drawn from a generator seeded 0."""
    g = torch.Generator().manual_seed(0)
    rand = lambda *shape: torch.rand(*shape, generator=g)
    result = {}
    with torch.no_grad():
        for name in ("gnet_rgbd", "gnet_rgb"):
            net = GNet.load(SHIPPED_WEIGHTS[name]).eval()
            c = net.config
            result[name] = fingerprint([net.segnet(rand(1, c.segnet.in_channels, *c.resolution)),
                                        net.classifier(rand(2, 3, c.classifier.input_size, c.classifier.input_size))])
        enc = FrameEncoder.load(SHIPPED_WEIGHTS["frame_encoder"]).eval()
        x = rand(2, 3, enc.config.input_size, enc.config.input_size)
        result["frame_encoder"] = fingerprint([enc(x), enc.classify(x)])
        for name in ("cnet", "v2c"):
            net = CNet.load(SHIPPED_WEIGHTS[name]).eval()
            c = net.config
            targets = torch.tensor([encode("righthand stack red_block on blue_block")])
            frames = rand(1, c.num_frames, c.frame_feature_dim)
            vdm = rand(1, c.vdm_feature_dim) if c.use_vdm else None  # (drawn after the frames)
            logits, _ = net(frames, vdm, targets)
            result[name] = fingerprint([logits])
        for name in DETECTORS:
            net = load_detector(name).eval()
            c = net.config
            if name == "multimodal":
                x = rand(2, 4, c.crop_size, c.crop_size)
            else:
                res = getattr(c, "resolution", None) or (120, 160)
                x = rand(1, 4 if name == "grconvnet" else 3, *res)
            result[name] = fingerprint(net(x))
    return result


@pytest.fixture(scope="module")
def computed():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return outputs()
    finally:
        torch.set_num_threads(threads)


@pytest.mark.parametrize("name", list(RECORDED))
def test_a_shipped_network_computes_what_it_did(computed, name):
    assert computed[name] == pytest.approx(RECORDED[name], rel=1e-5)
