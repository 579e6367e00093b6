"""Augmentation of depth views: what it may change, and what it must keep."""

import numpy as np
import torch

from pipeline.learn.augment import Augment, augment_views, depth_jitter, erase, frame_jitter
from pipeline.learn.infer import vote_class


def _square(n=4, size=32):
    x = torch.zeros(n, 1, size, size)
    x[:, :, 12:20, 12:20] = torch.linspace(0.2, 1.0, 8).view(1, 1, 8, 1)
    return x


def test_no_augmentation_is_the_identity():
    x = _square()
    assert not Augment()
    assert torch.equal(augment_views(x, Augment(), torch.Generator().manual_seed(0)), x)


def test_shift_moves_the_object_and_keeps_the_background_empty():
    x = _square(1)
    y = frame_jitter(x, 0.0, 0.1, torch.Generator().manual_seed(1))
    cy, cx = [float((torch.arange(32.0) * (y[0, 0] > 0).float().sum(a)).sum() / (y[0, 0] > 0).sum())
              for a in (1, 0)]
    assert (abs(cy - 15.5) > 0.5 or abs(cx - 15.5) > 0.5) and max(abs(cy - 15.5), abs(cx - 15.5)) <= 0.1 * 32 + 1
    assert float(y[0, 0, :4].abs().sum()) == 0.0      # far from the object: still background


def test_depth_jitter_changes_only_foreground_and_keeps_codes_valid():
    x = _square()
    y = depth_jitter(x, 0.3, torch.Generator().manual_seed(2))
    fg = x > 0
    assert torch.equal(y[~fg], x[~fg])
    assert bool((y[fg] >= 1 / 255).all() and (y[fg] <= 1).all()) and not torch.allclose(y[fg], x[fg])
    assert torch.equal(y[x == 1.0], x[x == 1.0])       # the nearest hit stays the nearest code


def test_erase_only_clears_pixels_and_respects_the_probability():
    x = torch.ones(400, 1, 16, 16)
    y = erase(x, 0.5, torch.Generator().manual_seed(3))
    assert bool(((y == 0) | (y == x)).all())
    hit = (y == 0).flatten(1).any(1).float().mean().item()
    assert 0.4 < hit < 0.6
    assert torch.equal(erase(x, 0.0, torch.Generator().manual_seed(3)), x)


def test_same_seed_same_views():
    x, aug = _square(), Augment(0.1, 0.05, 0.1, 0.5)
    a = augment_views(x, aug, torch.Generator().manual_seed(7))
    b = augment_views(x, aug, torch.Generator().manual_seed(7))
    assert torch.equal(a, b) and not torch.equal(a, x)


def test_logprob_vote_can_overrule_the_majority():
    # three views weakly for class 0, two views certain of class 1: majority 0, log-probability 1
    probs = np.array([[0.5, 0.4, 0.1]] * 3 + [[0.01, 0.98, 0.01]] * 2)
    assert vote_class(probs, "majority")[0] == 0
    assert vote_class(probs, "logprob")[0] == 1
    expect = int(np.argmax(np.log(probs).sum(0)))     # independent computation
    assert expect == 1
