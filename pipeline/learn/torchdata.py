"""The shards as a PyTorch dataset: rows streamed from a split, worker-aware, optionally shuffled.

    from pipeline.learn.torchdata import ShardStream, loader
    views = ShardStream("data/shards/train", "views", shuffle=2048)
    for depth, label, view in loader(views, batch=64, workers=2):   # (B,224,224) uint8, (B,), (B,)
        ...
    objects = ShardStream("data/shards/train", "objects")            # (B,1,56,56,56) float32, (B,60)
    stacks = ObjectViews("data/shards/train", channel="shaded")     # MVCNN-style: (n_views, H, W), label

Each DataLoader worker reads a disjoint share of the split's units (Parquet row groups,
or NPZ shards), so no row is read twice; with ``shuffle`` the unit order is permuted per
epoch (``set_epoch``) and rows pass through a shuffle buffer of that size. Memory holds a
unit and the buffer, never the split.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

from ..data.shards import SplitReader


class ShardStream(IterableDataset):
    """Rows of one split's ``objects`` or ``views`` shards.

    ``keep``: object ids to yield (None: all). ``shuffle``: buffer size (0: file order).
    Objects yield ``(voxels (1, G, G, G) float32, entropy (n_views,) float32)``, or the
    object's row of ``targets`` ({object_id: (n_views,) array}) instead of its entropy;
    views yield ``(depth (H, W) uint8, label, view)``.
    """

    def __init__(self, path: str | Path, kind: str, keep: set | None = None, shuffle: int = 0, seed: int = 0,
                 columns: list[str] | None = None, targets: dict | None = None):
        if kind not in ("objects", "views"):
            raise ValueError(f"kind must be 'objects' or 'views', not {kind!r}")
        self.path, self.kind, self.keep, self.shuffle, self.seed = Path(path), kind, keep, shuffle, seed
        self.columns, self.targets = columns, targets
        self.epoch = 0
        self.reader = SplitReader(path)
        self.units = self.reader.units(kind)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self):
        info = get_worker_info()
        wid, nw = (info.id, info.num_workers) if info else (0, 1)
        # one unit order for all workers (disjoint shares), one buffer rng per worker
        order = np.random.default_rng([self.seed, self.epoch]).permutation(len(self.units)) if self.shuffle \
            else np.arange(len(self.units))
        units = [self.units[j] for k, j in enumerate(order) if k % nw == wid]
        rng = np.random.default_rng([self.seed, self.epoch, wid])
        buf = []
        for unit in units:
            batch = self.reader.read_unit(unit, self.columns)
            for i in range(len(batch["object_id"])):
                if self.keep is not None and batch["object_id"][i] not in self.keep:
                    continue
                buf.append(self._row({k: batch[k][i] for k in batch}))
                if self.shuffle and len(buf) >= self.shuffle:
                    yield buf.pop(int(rng.integers(len(buf))))
                elif not self.shuffle:
                    yield buf.pop()
        if self.shuffle:
            for i in rng.permutation(len(buf)):
                yield buf[i]

    def _row(self, r):
        if self.kind == "objects":
            vox = self.reader.unpack_voxels(r["voxels"]).astype(np.float32)[None]
            y = r["entropy"] if self.targets is None else self.targets[r["object_id"]]
            return torch.from_numpy(vox), torch.from_numpy(np.array(y, np.float32))
        from ..geometry.depth import png_decode

        d = r["depth"]
        img = png_decode(d) if isinstance(d, bytes) else np.asarray(d)
        return torch.from_numpy(img.copy()), int(r["label"]), int(r["view"])


class ObjectViews(IterableDataset):
    """Every object of a split as one stack of its views, as multi-view training code
    (MVCNN, RotationNet, View-GCN) reads them: ``(images (n_views, H, W) uint8, label)``, the
    views in view order; ``normals`` stacks are (n_views, H, W, 3). ``channel``: ``depth`` or
    any channel the split was rendered with (``render.channels``). ``cameras=True`` adds the
    (n_views, 4, 4) float32 camera-to-world poses. One object's views are consecutive rows of
    one unit (Parquet row groups hold whole objects), so a stack never spans two reads; each
    DataLoader worker reads a disjoint share of the units."""

    def __init__(self, path: str | Path, channel: str = "depth", keep: set | None = None, cameras: bool = False):
        self.reader = SplitReader(path)
        if channel not in self.reader.channels:
            from ..core.errors import DatasetError

            raise DatasetError(f"{path}: no {channel!r} channel (this split has {', '.join(self.reader.channels)}; "
                               f"render.channels sets them)")
        self.channel, self.keep, self.cameras = channel, keep, cameras
        self.units = self.reader.units("views")

    def __iter__(self):
        from ..geometry.depth import png_decode

        info = get_worker_info()
        wid, nw = (info.id, info.num_workers) if info else (0, 1)
        n = self.reader.n_views
        cols = ["object_id", "label", self.channel] + (["pose"] if self.cameras else [])
        for unit in self.units[wid::nw]:
            batch = self.reader.read_unit(unit, cols)
            ids = batch["object_id"]
            for start in range(0, len(ids), n):
                if self.keep is not None and ids[start] not in self.keep:
                    continue
                imgs = [png_decode(x) if isinstance(x, bytes) else np.asarray(x)
                        for x in batch[self.channel][start:start + n]]
                item = (torch.from_numpy(np.stack(imgs)), int(batch["label"][start]))
                if self.cameras:
                    pose = np.array(batch["pose"][start:start + n], np.float32).reshape(n, 4, 4)
                    item += (torch.from_numpy(pose),)
                yield item


def loader(ds: ShardStream | ObjectViews, batch: int, workers: int) -> DataLoader:
    """A DataLoader over a stream (``workers`` processes, each reading its own units)."""
    return DataLoader(ds, batch_size=batch, num_workers=workers, persistent_workers=False,
                      pin_memory=torch.cuda.is_available())
