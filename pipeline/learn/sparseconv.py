"""The entropy network's first layers as one sparse kernel: Conv3d -> ReLU -> AvgPool3d.

A voxel grid is ~4% occupied (ModelNet10 surfaces: 3k-13k of 56³ = 175,616 voxels), and
:class:`pipeline.learn.models.EntropyNet` starts each branch with a one-input-channel,
stride-1, unpadded 3D convolution (3³ or 5³ kernels, C filters), a ReLU and a p³
average pooling. A dense convolution multiplies every kernel tap with every voxel;
here each *occupied* voxel adds its value times the kernel into the outputs it
reaches (20× fewer multiply-adds for 5³ at 4% occupancy), and the ReLU and the
pooling run in the same pass, so the full-size activation never reaches PyTorch.

:class:`ConvReluPool` is the autograd function (gradients for the weight and bias;
the input is data and gets none). Same parameters, same sums as
``AvgPool3d(p)(relu(conv3d(x, w, b)))`` up to float rounding (summation order):
``tests/test_sparseconv.py`` checks values and gradients against PyTorch's layers.
Compiled with numba, one object per thread.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

# ``prange`` is numba's parallel range once the kernels compile (:func:`_kernels`); plain
# ``range`` until then, so the loops also run (slowly) as Python for debugging.
prange = range


def _forward_loop(x, w, b, p, n_pool, keep_mask):
    """x (N, D, H, W) f32, w (K, K, K, C) f32, b (C,) -> pooled (N, C, P, P, P) f32, mask (N, Q, Q, Q, C) u8
    of the positive pre-activations, for the backward pass (``keep_mask`` False: inference, no
    mask written, a (1, 1, 1, Q, C) placeholder returned).

    Each object's pre-activation lives in a buffer padded by K - 1 on the low side, so
    that a voxel's K·C contiguous outputs along W take the kernel row (reversed in kw)
    without bounds checks."""
    n, d, h, wd = x.shape
    k, c = w.shape[0], w.shape[3]
    q = n_pool * p
    kc = k * c
    wr = np.empty((k, k, kc), np.float32)          # kernel rows reversed along kw, (kw, c) flattened
    for kd in range(k):
        for kh in range(k):
            for kw in range(k):
                for ch in range(c):
                    wr[kd, kh, (k - 1 - kw) * c + ch] = w[kd, kh, kw, ch]
    pooled = np.zeros((n, c, n_pool, n_pool, n_pool), np.float32)
    mask = np.zeros((n, q, q, q, c) if keep_mask else (1, 1, 1, q, c), np.uint8)
    inv = np.float32(1.0 / (p * p * p))
    off = k - 1
    for i in prange(n):
        out = np.zeros((d + off, h + off, (wd + off) * c), np.float32)   # out[od + off, oh + off, (ow + off) * c + ch]
        for z in range(d):
            for y in range(h):
                for xx in range(wd):
                    v = x[i, z, y, xx]
                    if v == 0:
                        continue
                    base = xx * c        # ow = xx - kw  ->  (ow + off) * c = (xx + k - 1 - kw) * c
                    for kd in range(k):
                        for kh in range(k):
                            row = out[z - kd + off, y - kh + off]
                            wrow = wr[kd, kh]
                            for t in range(kc):
                                row[base + t] += v * wrow[t]
        acc = np.zeros((n_pool, n_pool, n_pool * c), np.float32)   # (P, P, P·C) sums of the ReLU
        for a in range(q):
            for bb in range(q):
                row = out[a + off, bb + off, off * c:(off + q) * c]
                mrow = mask[i, a, bb].reshape(q * c) if keep_mask else mask[0, 0, 0].reshape(q * c)
                arow = acc[a // p, bb // p]
                for e in range(q):
                    ao = (e // p) * c
                    for ch in range(c):
                        o = row[e * c + ch] + b[ch]
                        if o > 0:
                            if keep_mask:
                                mrow[e * c + ch] = 1
                            arow[ao + ch] += o
        for a in range(n_pool):
            for bb in range(n_pool):
                for e in range(n_pool):
                    for ch in range(c):
                        pooled[i, ch, a, bb, e] = acc[a, bb, e * c + ch] * inv
    return pooled, mask


def _backward_loop(x, mask, grad, k, p):
    """Gradients of the weight (K, K, K, C) and bias (C,) from d loss / d pooled (N, C, P, P, P)."""
    n, d, h, wd = x.shape
    q, c, n_pool = mask.shape[1], mask.shape[4], grad.shape[2]
    kc = k * c
    off = k - 1
    gwr = np.zeros((n, k, k, kc), np.float64)      # as the forward's reversed rows
    gb = np.zeros((n, c), np.float64)
    inv = np.float32(1.0 / (p * p * p))
    for i in prange(n):
        g = np.zeros((d + off, h + off, (wd + off) * c), np.float32)   # padded as the forward's buffer
        gp = np.empty((n_pool, n_pool, n_pool * c), np.float32)   # grad as (P, P, P·C), scaled
        for a in range(n_pool):
            for bb in range(n_pool):
                for e in range(n_pool):
                    for ch in range(c):
                        gp[a, bb, e * c + ch] = grad[i, ch, a, bb, e] * inv
        gbi = gb[i]
        for a in range(q):
            for bb in range(q):
                row = g[a + off, bb + off, off * c:(off + q) * c]
                mrow = mask[i, a, bb].reshape(q * c)
                grow = gp[a // p, bb // p]
                for e in range(q):
                    go = (e // p) * c
                    for ch in range(c):
                        if mrow[e * c + ch]:
                            gv = grow[go + ch]
                            row[e * c + ch] = gv
                            gbi[ch] += gv
        acc = gwr[i]
        for z in range(d):
            for y in range(h):
                for xx in range(wd):
                    v = x[i, z, y, xx]
                    if v == 0:
                        continue
                    base = xx * c
                    for kd in range(k):
                        for kh in range(k):
                            row = g[z - kd + off, y - kh + off]
                            arow = acc[kd, kh]
                            for t in range(kc):
                                arow[t] += v * row[base + t]
    gw = np.empty((k, k, k, c), np.float32)
    tot = gwr.sum(axis=0)
    for kd in range(k):
        for kh in range(k):
            for kw in range(k):
                for ch in range(c):
                    gw[kd, kh, kw, ch] = tot[kd, kh, (k - 1 - kw) * c + ch]
    return gw, gb.sum(axis=0).astype(np.float32)


@functools.cache
def _kernels():
    """The two loops compiled with numba (parallel over objects; cached on disk)."""
    import numba

    globals()["prange"] = numba.prange
    opts = dict(cache=True, nogil=True, parallel=True)
    return numba.njit(**opts)(_forward_loop), numba.njit(**opts)(_backward_loop)


class ConvReluPool(torch.autograd.Function):
    """``avg_pool3d(relu(conv3d(x, weight, bias)), p)`` for x (N, 1, D, H, W), weight (C, 1, K, K, K)
    -> (N, C, P, P, P) float32 with P = (D − K + 1) // p (cubic grids), on the CPU. ``train``
    False (inference): the mask of positive pre-activations, which only the backward pass
    reads, is neither written nor kept."""

    @staticmethod
    def forward(ctx, x, weight, bias, pool: int, train: bool = True):
        n, cin, d, h, w = x.shape
        k = weight.shape[-1]
        if cin != 1 or weight.shape[1] != 1 or not d == h == w or weight.shape[2:] != (k, k, k):
            raise ValueError(f"ConvReluPool takes (N, 1, D, D, D) grids and (C, 1, K, K, K) kernels, got "
                             f"{tuple(x.shape)} and {tuple(weight.shape)}")
        xs = np.ascontiguousarray(x.detach()[:, 0].float().cpu().numpy())
        ws = np.ascontiguousarray(weight.detach()[:, 0].float().permute(1, 2, 3, 0).cpu().numpy())
        bs = np.ascontiguousarray(bias.detach().float().cpu().numpy())
        pooled, mask = _kernels()[0](xs, ws, bs, int(pool), (d - k + 1) // int(pool), train)
        ctx.saved = (xs, mask, k, int(pool)) if train else None
        ctx.dtypes = (weight.dtype, bias.dtype)
        return torch.from_numpy(pooled)

    @staticmethod
    def backward(ctx, grad):
        if ctx.saved is None:
            raise RuntimeError("ConvReluPool ran with train=False (inference): it kept nothing for a backward pass")
        xs, mask, k, pool = ctx.saved
        gw, gb = _kernels()[1](xs, mask, np.ascontiguousarray(grad.detach().float().cpu().numpy()), k, pool)
        gw = torch.from_numpy(gw).permute(3, 0, 1, 2).unsqueeze(1).contiguous()   # (C, 1, K, K, K)
        return None, gw.to(ctx.dtypes[0]), torch.from_numpy(gb).to(ctx.dtypes[1]), None, None
