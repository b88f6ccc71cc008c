"""GNet's training-time augmentation: what the rendered images do not vary enough, drawn as the
images are used. Each is switched on per recipe (``GNetTrainConfig``) and draw their ranges
from ``shifts.TRAINING``, clear of the held-out shifts' values.

- ``relight`` (``colour_augment``): the colour channels times a brightness and a colour
  balance (``colour_gains``), for the ``lighting`` shift's dim, bright and tinted scenes.
- ``repaint`` (``table_augment``): the background (every pixel of segmentation class 0) painted
  over with a table top of a family the generator never renders (``repaint_draws``: stripes or
  two-colour blotches, colours anywhere in the RGB cube except near a held-out table colour),
  shaded as the rendered background was, so shadows stay; for the ``table`` shift's unseen
  table tops.
- ``blur`` (``blur_augment``): some images smeared along a random direction (``blur_draws``),
  shorter than the ``noise`` shift's motion blur of the demonstration frames that GNet-RGB masks.

Draws take a ``torch.Generator`` and fixed numbers of values per image, so a run is the same
whether its images are read by one process or shared among several (draw for the global batch,
then ``Process.share``), and resumes bit-exactly. Images are (n, C, h, w) floats in [0, 1] with
colour in channels 0-2; other channels (the height map) are left alone.
"""

from __future__ import annotations

import dataclasses
import math

import torch

from v2c_drake.shifts import TRAINING, TableShift

COLOUR_CANDIDATES = 16  # per colour drawn: the first clear of the held-out table colours is used
BLOTCH_CELLS = (6, 8)  # the blotches' coarse noise grid (rows, columns)


def colour_gains(count: int, generator: torch.Generator) -> torch.Tensor:
    """(count, 3) factors for the colour channels of ``count`` images: a brightness b ~
    U(``TRAINING.gnet_brightness``) times, per channel, 1 + U(-c, c), c =
    ``TRAINING.gnet_colour_balance``."""
    low, high = TRAINING.gnet_brightness
    brightness = low + (high - low) * torch.rand(count, 1, generator=generator)
    balance = 1 + TRAINING.gnet_colour_balance * (2 * torch.rand(count, 3, generator=generator) - 1)
    return brightness * balance


def relight(images: torch.Tensor, gains: torch.Tensor) -> torch.Tensor:
    """``images`` (n, C, h, w) -> a copy with the colour times ``gains`` (n, 3), clipped to [0, 1]."""
    out = images.clone()
    out[:, :3] = (out[:, :3] * gains[:, :, None, None]).clamp_(0, 1)
    return out


def held_out_table_colours(shift: TableShift = TableShift(), shades: int = 9) -> torch.Tensor:
    """(k, 3) the colours the held-out table shift paints with: each palette colour, and the
    cloth's shades of it (x0.6 to x1, ``gnet_scenes.held_out_table_texture``)."""
    palette = torch.tensor(shift.palette, dtype=torch.float32)  # (p, 3)
    scale = torch.linspace(0.6, 1.0, shades)
    return (palette[:, None, :] * scale[None, :, None]).reshape(-1, 3)


def clear_colours(candidates: torch.Tensor) -> torch.Tensor:
    """``candidates`` (..., m, 3) -> (..., 3): the first of each m whose max-channel distance to
    every held-out table colour is at least ``TRAINING.gnet_repaint_colour_margin``; mid grey
    where none is (it is clear of them all)."""
    distance = (candidates[..., None, :] - held_out_table_colours()).abs().amax(-1).amin(-1)  # (..., m)
    clear = distance >= TRAINING.gnet_repaint_colour_margin
    first = clear.float().argmax(-1, keepdim=True)  # (..., 1)
    chosen = candidates.gather(-2, first[..., None].expand(*first.shape, 3)).squeeze(-2)
    return torch.where(clear.any(-1, keepdim=True), chosen, torch.full_like(chosen, 0.5))


class PerImageDraws:
    """A dataclass of an augmentation's random values for n images, each a tensor with a first
    axis of n."""

    def share(self, share):
        """These draws' images that ``share`` (``Process.share``) keeps."""
        return type(self)(*(share(getattr(self, f.name)) for f in dataclasses.fields(self)))


@dataclasses.dataclass(frozen=True)
class RepaintDraws(PerImageDraws):
    """The random values of ``repaint`` for n images."""

    used: torch.Tensor  # (n,) bool: repaint this image
    stripes: torch.Tensor  # (n,) bool: stripes, else blotches
    colours: torch.Tensor  # (n, 2, 3) the two colours
    angle: torch.Tensor  # (n,) stripe direction (rad, image frame)
    period: torch.Tensor  # (n,) stripe period (pixels of the network's resolution)
    phase: torch.Tensor  # (n,) stripe phase (rad)
    noise: torch.Tensor  # (n, 1, *BLOTCH_CELLS) the blotches' coarse noise


def repaint_draws(count: int, generator: torch.Generator) -> RepaintDraws:
    """``repaint``'s values for ``count`` images: with probability
    ``TRAINING.gnet_repaint_probability`` an image is repainted, as stripes or as blotches
    (even odds), in two colours uniform in [0.05, 0.95]^3 clear of the held-out table colours
    (``clear_colours``); stripes of period ``TRAINING.gnet_repaint_stripe_period`` px."""
    low, high = TRAINING.gnet_repaint_stripe_period
    rand = lambda *shape: torch.rand(*shape, generator=generator)
    return RepaintDraws(
        used=rand(count) < TRAINING.gnet_repaint_probability,
        stripes=rand(count) < 0.5,
        colours=clear_colours(0.05 + 0.9 * rand(count, 2, COLOUR_CANDIDATES, 3)),
        angle=torch.pi * rand(count),
        period=low + (high - low) * rand(count),
        phase=2 * torch.pi * rand(count),
        noise=torch.randn(count, 1, *BLOTCH_CELLS, generator=generator),
    )


def repaint(images: torch.Tensor, seg_target: torch.Tensor, draws: RepaintDraws) -> torch.Tensor:
    """``images`` (n, C, h, w) -> a copy whose background pixels (``seg_target`` (n, h, w) == 0)
    of the images ``draws.used`` are a new table top (``repaint_draws``), times the rendered
    background's shading: each pixel's brightness over the background's median, so shadows
    and the light's fall-off stay."""
    out = images.clone()
    chosen = torch.nonzero(draws.used).flatten()
    d = draws.share(lambda t: t[chosen])  # the repainted images' draws, k of them
    h, w = images.shape[-2:]
    yy, xx = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                            indexing="ij")
    along = xx * torch.cos(d.angle)[:, None, None] + yy * torch.sin(d.angle)[:, None, None]  # (k, h, w)
    wave = 2 * torch.pi * along / d.period[:, None, None] + d.phase[:, None, None]
    stripes = torch.sigmoid(4 * torch.sin(wave))
    blotches = torch.sigmoid(6 * torch.nn.functional.interpolate(d.noise, size=(h, w), mode="bilinear",
                                                                 align_corners=False)[:, 0])
    mix = torch.where(d.stripes[:, None, None], stripes, blotches)[:, None]  # (k, 1, h, w)
    table = mix * d.colours[:, 0, :, None, None] + (1 - mix) * d.colours[:, 1, :, None, None]
    for j, i in enumerate(chosen.tolist()):
        background = seg_target[i] == 0
        if not background.any():
            continue
        brightness = images[i, :3].mean(0)  # (h, w)
        shade = (brightness / brightness[background].median().clamp_min(1e-3)).clamp(0, 1.5)
        out[i, :3] = torch.where(background, (table[j] * shade).clamp(0, 1), images[i, :3])
    return out


@dataclasses.dataclass(frozen=True)
class BlurDraws(PerImageDraws):
    """The random values of ``blur`` for n images."""

    used: torch.Tensor  # (n,) bool: blur this image
    length: torch.Tensor  # (n,) the smear's length (pixels of the network's resolution)
    angle: torch.Tensor  # (n,) its direction (rad, image frame)


def blur_draws(count: int, generator: torch.Generator) -> BlurDraws:
    """``blur``'s values for ``count`` images: with probability ``TRAINING.gnet_blur_probability``
    an image is smeared over U(``TRAINING.gnet_motion_blur_px``) pixels in a uniform direction."""
    low, high = TRAINING.gnet_motion_blur_px
    rand = lambda *shape: torch.rand(*shape, generator=generator)
    return BlurDraws(used=rand(count) < TRAINING.gnet_blur_probability,
                     length=low + (high - low) * rand(count), angle=torch.pi * rand(count))


def line_kernels(length: torch.Tensor, angle: torch.Tensor, samples: int = 33) -> torch.Tensor:
    """(n, K, K) kernels summing to 1, each a segment of ``length`` (n,) pixels through the centre
    at ``angle`` (n,) rad (x right, y down): ``samples`` points along it splatted bilinearly, so
    lengths need not be whole pixels; K = 2 ceil(max length / 2) + 1."""
    half = math.ceil(float(length.max()) / 2)
    size = 2 * half + 1
    t = torch.linspace(-0.5, 0.5, samples)  # (m,) along the segment
    x = half + t * (length * torch.cos(angle))[:, None]  # (n, m) kernel columns
    y = half + t * (length * torch.sin(angle))[:, None]  # (n, m) kernel rows
    kernels = torch.zeros(len(length), size * size)
    for dx in (0, 1):
        for dy in (0, 1):
            xi, yi = x.floor() + dx, y.floor() + dy  # a neighbouring pixel, off the grid only
            weight = (1 - (x - xi).abs()) * (1 - (y - yi).abs())  # where its weight is 0
            inside = (xi >= 0) & (xi <= size - 1) & (yi >= 0) & (yi <= size - 1)
            kernels.scatter_add_(1, (yi.clamp(0, size - 1) * size + xi.clamp(0, size - 1)).long(),
                                 weight * inside)
    return (kernels / kernels.sum(1, keepdim=True)).reshape(-1, size, size)


def blur(images: torch.Tensor, draws: BlurDraws) -> torch.Tensor:
    """``images`` (n, C, h, w) -> a copy whose colour channels of the images ``draws.used`` are
    convolved with ``line_kernels`` of their draws (the border pixels repeated outwards)."""
    out = images.clone()
    chosen = torch.nonzero(draws.used).flatten()
    if len(chosen) == 0:
        return out
    kernels = line_kernels(draws.length[chosen], draws.angle[chosen])  # (k, K, K)
    pad = kernels.shape[-1] // 2
    colour = torch.nn.functional.pad(images[chosen, :3], (pad,) * 4, mode="replicate")  # (k, 3, h+2p, w+2p)
    k, _, h, w = colour.shape
    weight = kernels.repeat_interleave(3, dim=0)[:, None]  # (3k, 1, K, K)
    smeared = torch.nn.functional.conv2d(colour.reshape(1, 3 * k, h, w), weight, groups=3 * k)
    out[chosen, :3] = smeared.reshape(k, 3, *images.shape[-2:])
    return out
