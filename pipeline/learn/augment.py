"""Training-time augmentation of depth views (the classifier's input, PyTorch).

Three changes that keep a view's class and viewpoint, applied per view with its own
random draw (a seeded :class:`torch.Generator`):

* **frame jitter**: the object scaled by ``1 + U(-scale, scale)`` and shifted by
  ``U(-shift, shift)`` of the view's width in x and y (bilinear resampling; the
  background stays 0). No in-plane rotation: that would change the viewpoint.
* **depth jitter**: the foreground's 8-bit codes (1..255, the nearest hit 255:
  :mod:`pipeline.geometry.depth`) stretched about 1 by ``1 + U(-depth, depth)``; background stays 0.
* **erasing**: with probability ``erase``, one rectangle of 2-20% of the view set to
  background (an occluder's hole in the silhouette).

All on (N, 1, S, S) float views in [0, 1] (:func:`pipeline.learn.models.preprocess_views`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class Augment:
    """Strengths of the three augmentations; all 0 is none (the paper)."""

    scale: float = 0.0
    shift: float = 0.0
    depth: float = 0.0
    erase: float = 0.0

    def __bool__(self) -> bool:
        return any((self.scale, self.shift, self.depth, self.erase))

    @classmethod
    def from_config(cls, cfg) -> "Augment":
        """The strengths of a :class:`pipeline.config.ClassifierConfig` (its ``aug_*`` fields)."""
        return cls(cfg.aug_scale, cfg.aug_shift, cfg.aug_depth, cfg.aug_erase)


def _uniform(n: int, half: float, gen: torch.Generator) -> torch.Tensor:
    return (torch.rand(n, generator=gen) * 2 - 1) * half


def frame_jitter(x: torch.Tensor, scale: float, shift: float, gen: torch.Generator) -> torch.Tensor:
    """(N, 1, S, S) views, each zoomed by 1 + U(-scale, scale) and shifted by U(-shift, shift) · S."""
    n = len(x)
    zoom = 1 + _uniform(n, scale, gen)
    tx, ty = _uniform(n, 2 * shift, gen), _uniform(n, 2 * shift, gen)   # grid units: the view spans 2
    theta = torch.zeros(n, 2, 3)
    theta[:, 0, 0] = theta[:, 1, 1] = 1 / zoom
    theta[:, 0, 2], theta[:, 1, 2] = -tx / zoom, -ty / zoom
    grid = nn.functional.affine_grid(theta, list(x.shape), align_corners=False)
    return nn.functional.grid_sample(x, grid.to(x.dtype), mode="bilinear", padding_mode="zeros",
                                     align_corners=False)


def depth_jitter(x: torch.Tensor, depth: float, gen: torch.Generator) -> torch.Tensor:
    """Foreground codes c in (0, 1] -> 1 - (1 - c) · (1 + U(-depth, depth)), clamped to [1/255, 1]."""
    a = (1 + _uniform(len(x), depth, gen)).view(-1, 1, 1, 1).to(x.dtype)
    return torch.where(x > 0, (1 - (1 - x) * a).clamp(1 / 255, 1), x)


def erase(x: torch.Tensor, p: float, gen: torch.Generator) -> torch.Tensor:
    """With probability ``p`` per view, one axis-aligned rectangle of 2-20% of the area set to 0."""
    n, _, h, w = x.shape
    hit = torch.rand(n, generator=gen) < p
    area = (0.02 + 0.18 * torch.rand(n, generator=gen)) * h * w
    aspect = torch.exp((torch.rand(n, generator=gen) * 2 - 1) * 1.2)   # 0.3 .. 3.3
    eh = (area * aspect).sqrt().clamp(1, h).long()
    ew = (area / aspect).sqrt().clamp(1, w).long()
    y0 = (torch.rand(n, generator=gen) * (h - eh + 1)).long()
    x0 = (torch.rand(n, generator=gen) * (w - ew + 1)).long()
    rows, cols = torch.arange(h).view(1, h, 1), torch.arange(w).view(1, 1, w)
    box = ((rows >= y0.view(-1, 1, 1)) & (rows < (y0 + eh).view(-1, 1, 1)) &
           (cols >= x0.view(-1, 1, 1)) & (cols < (x0 + ew).view(-1, 1, 1)) & hit.view(-1, 1, 1))
    return x.masked_fill(box.unsqueeze(1), 0)


def augment_views(x: torch.Tensor, aug: Augment, gen: torch.Generator) -> torch.Tensor:
    """(N, 1, S, S) views in [0, 1] -> the same shape, augmented by ``aug`` (unchanged when it is all 0)."""
    if aug.scale or aug.shift:
        x = frame_jitter(x, aug.scale, aug.shift, gen)
    if aug.depth:
        x = depth_jitter(x, aug.depth, gen)
    if aug.erase:
        x = erase(x, aug.erase, gen)
    return x.contiguous(memory_format=torch.channels_last)
