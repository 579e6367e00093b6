"""Rendered objects on disk, outside the shards: the partial files of an interrupted build
(one finished object each) and the :class:`ObjectCache` (objects by mesh content, shared by
every build that names its folder). Both store an object as :func:`pack` arrays."""

from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np

from ..config import DataSpec
from ..core.fileio import atomic_write
from .dataset import content_key
from .fingerprint import object_config
from .shards import ObjectRow, Reject


# the rendered content of an object (what pack stores); the other columns come from its entry
CONTENT = ("voxels", "entropy", "norm_scale", "norm_offset", "png", "depth_near", "depth_far", "channels", "points",
           "source_to_unit", "missing_materials", "unread_material")


def _pngs(name: str, pngs: list[bytes]) -> dict:
    return {name: np.frombuffer(b"".join(pngs), np.uint8), f"{name}_sizes": np.array([len(p) for p in pngs], np.int64)}


def _unpngs(z, name: str) -> list[bytes]:
    ends = np.cumsum(z[f"{name}_sizes"])
    buf = z[name].tobytes()
    return [buf[a:b] for a, b in zip(np.r_[0, ends[:-1]], ends)]


def pack(r: ObjectRow) -> dict:
    """The arrays of an object's rendered content (voxels, entropy, normalization and the
    whole source-to-unit transform, depth ranges, the PNGs of every channel, the surface points
    if any, the material files not used) for ``np.savez``."""
    out = {"voxels": np.frombuffer(r.voxels, np.uint8), "entropy": r.entropy,
           "norm": np.r_[r.norm_scale, r.norm_offset].astype(np.float64),
           "range": np.stack([r.depth_near, r.depth_far]).astype(np.float32),
           "channel_names": np.array(sorted(r.channels), dtype=str), **_pngs("png", r.png),
           "source_to_unit": np.asarray(r.source_to_unit, np.float64).reshape(4, 4),
           "missing_materials": np.array(list(r.missing_materials), dtype=str),
           "unread_material": np.array(list(r.unread_material), dtype=str)}
    for c in sorted(r.channels):
        out.update(_pngs(f"channel_{c}", r.channels[c]))
    if r.points is not None:
        out["points"] = np.asarray(r.points, np.float32)
    return out


def unpack(z, **columns) -> ObjectRow:
    """An :class:`ObjectRow` from :func:`pack`'s arrays and the other columns."""
    norm, rng = z["norm"], z["range"]
    return ObjectRow(**columns, voxels=z["voxels"].tobytes(), entropy=z["entropy"].astype(np.float32),
                     norm_scale=float(norm[0]), norm_offset=norm[1:4].copy(), png=_unpngs(z, "png"),
                     depth_near=rng[0].copy(), depth_far=rng[1].copy(),
                     channels={str(c): _unpngs(z, f"channel_{c}") for c in z["channel_names"]},
                     points=z["points"].copy() if "points" in z.files else None,
                     source_to_unit=z["source_to_unit"].copy(), missing_materials=z["missing_materials"].tolist(),
                     unread_material=z["unread_material"].tolist() if "unread_material" in z.files else [])


def save_partial(path: Path, r: ObjectRow | Reject, entry: dict) -> None:
    """One finished object of an unfinished shard, so that a rerun need not redo it (kept with
    its entry's content key)."""
    key = content_key(entry)
    if isinstance(r, Reject):
        arrays = {"meta": np.array(json.dumps({"reject": asdict(r), "content": key}))}
    else:
        meta = {f.name: getattr(r, f.name) for f in fields(r) if f.name not in CONTENT}
        arrays = {"meta": np.array(json.dumps({"row": meta, "content": key})), **pack(r)}
    atomic_write(path, lambda f: np.savez(f, **arrays), durable=False)   # a damaged one is redone


def load_partial(path: Path, entry: dict) -> ObjectRow | Reject | None:
    """A finished object saved by :func:`save_partial` for this entry (None: none, another
    input, or damaged)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("content", entry["sha256"]) != content_key(entry):
                return None      # a file the mesh reads changed since
            if "reject" in meta:
                r = Reject(**meta["reject"])
                return r if r.object_id == entry["object_id"] else None
            m = meta["row"]
            if m["object_id"] != entry["object_id"] or m["source_sha256"] != entry["sha256"]:
                return None
            return unpack(z, **m)
    except Exception:  # a damaged leftover: just redo that object
        return None


class ObjectCache:
    """Rendered objects by content, for every build and split that shares a folder: one file
    per mesh under ``root/<object_config>/``, named by its content key (the mesh file's sha256,
    with every file it reads: :func:`~pipeline.data.dataset.content_key`). A build with a
    cache renders only the meshes it has not rendered before with this config; an object's
    other columns (id, class, label, split, path) come from its manifest entry, so the rows,
    and the shards, are the bytes a build without the cache writes."""

    def __init__(self, root: str | Path, spec: DataSpec):
        self.dir = Path(root) / object_config(spec)

    def path(self, sha256: str) -> Path:
        return self.dir / sha256[:2] / f"{sha256}.npz"

    def get(self, entry: dict) -> ObjectRow | None:
        """The entry's object, if its mesh (and every file it reads) was rendered before (None:
        not, or a damaged file)."""
        if entry.get("error") or not self.path(content_key(entry)).is_file():
            return None
        try:
            with np.load(self.path(content_key(entry)), allow_pickle=False) as z:
                return unpack(z, object_id=entry["object_id"], class_name=entry["class_name"],
                               label=int(entry["label"]), split=entry["split"], source=entry["path"],
                               source_sha256=entry["sha256"])
        except Exception:  # a damaged file: render it again
            return None

    def put(self, r: ObjectRow | Reject, entry: dict) -> None:
        """Keep a rendered object under its entry's :func:`~pipeline.data.dataset.content_key`."""
        if isinstance(r, ObjectRow):
            path = self.path(content_key(entry))
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(path, lambda f: np.savez(f, **pack(r)), durable=False)   # a damaged one is redone
