"""Exporting a built split as WebDataset tar shards, for streaming from object storage.

One tar per shard of the split (same objects, same order), one sample per object::

    <key>.json              object_id, class_name, label, split, source, source_sha256, rig,
                            norm_scale, norm_offset, and the cameras (schema 2 shards):
                            source_to_unit (4, 4 rows: unit = M @ (file point, 1)),
                            missing_materials (the material files not used),
                            unread_material (what of the materials nothing reads),
                            projection, intrinsics [fx, fy, cx, cy], poses (n_views, 16),
                            depth_near, depth_far, metric_depth_unit (with metric_depth)
    <key>.cls               the label as text
    <key>.voxels.npy        (G, G, G) bool, grid[i, j, k] (i along x)
    <key>.entropy.npy       (n_views,) float32, view order (12·ring + azimuth)
    <key>.points.npy        (n_points, 6) float32 x, y, z, nx, ny, nz (a build with render.points)
    <key>.00.depth.png ...  one 8-bit PNG per view, <key>.VV.depth.png with VV the view index
    <key>.00.normals.png .. one PNG per view and optional channel, <key>.VV.<channel>.png

``<key>`` is the object id with dots replaced by ``_`` (WebDataset splits a member name at
its first dot). The PNG bytes are copied from the Parquet shards unchanged. Tars are
gzip-compressed by default (``.tar.gz``; the voxel arrays shrink about 20×, so a shard is
about the size of its Parquet pair; the WebDataset reader opens either). They are deterministic
(fixed member order, times and owners, gzip header without time or name) and written
atomically; ``manifest.json`` beside them lists them with their sha256 and sample counts and
is written last.
"""

from __future__ import annotations

import contextlib
import gzip
import io
import itertools
import json
import tarfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..core.errors import DatasetError
from ..core.fileio import atomic_write, sha256_file, write_json
from ..geometry.depth import png_bytes
from .shards import SplitReader, source_to_unit

WDS_SCHEMA = 2


def sample_key(object_id: str) -> str:
    """The WebDataset key of an object: its id with ``.`` replaced (a key may hold no dot)."""
    return object_id.replace(".", "_")


def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def _member(tar: tarfile.TarFile, name: str, data: bytes) -> None:
    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode, info.uid, info.gid, info.uname, info.gname = \
        len(data), 0, 0o644, 0, 0, "", ""
    tar.addfile(info, io.BytesIO(data))


def shard_objects(reader: SplitReader, k: int) -> Iterator[tuple[dict, list[dict]]]:
    """``(object row, its views rows in view order)`` of shard ``k``, streamed one row group
    at a time; the voxels stay packed, the images stay PNG bytes."""
    s = reader.manifest["shards"][k]
    obj_file, view_file = reader.files("objects")[k], reader.files("views")[k]
    objs = (dict(zip(b, row)) for b in (reader.read_unit(u) for u in reader.file_units(obj_file))
            for row in zip(*b.values()))
    views = (dict(zip(b, row)) for b in (reader.read_unit(u) for u in reader.file_units(view_file))
             for row in zip(*b.values()))
    grouped = itertools.groupby(views, key=lambda r: r["object_id"])
    for obj in objs:
        oid, vs = next(grouped, (None, iter(())))
        if oid != obj["object_id"]:
            raise DatasetError(f"{reader.path / s['views']}: views of {oid!r} where {obj['object_id']!r} was expected")
        vs = list(vs)
        if [int(v["view"]) for v in vs] != list(range(reader.n_views)):
            raise DatasetError(f"{reader.path / s['views']}: {oid}: views are not 0..{reader.n_views - 1} in order")
        yield obj, vs


def _png(x) -> bytes:
    """A channel's PNG bytes (Parquet) or decoded array (NPZ) as PNG bytes."""
    return x if isinstance(x, bytes) else png_bytes(np.asarray(x))


def write_sample(tar: tarfile.TarFile, reader: SplitReader, obj: dict, views: list[dict]) -> None:
    """One object as one WebDataset sample."""
    p = reader.manifest["params"]
    key = sample_key(obj["object_id"])
    meta = {x: (int(obj[x]) if x == "label" else obj[x])
            for x in ("object_id", "class_name", "label", "split", "source", "source_sha256")}
    meta["rig"] = {"rig": reader.rig.rig, "n_views": reader.n_views, "n_rings": p["n_rings"],
                   "n_azimuths": p["n_azimuths"], "view": "n_azimuths*ring + azimuth" if reader.rig.is_grid
                   else "the rig's order"}
    if "pose" in views[0]:
        v0 = views[0]
        meta.update(norm_scale=float(obj["norm_scale"]), norm_offset=np.asarray(obj["norm_offset"]).tolist(),
                    source_to_unit=source_to_unit(obj).tolist(), missing_materials=list(obj.get("missing_materials") or []),
                    unread_material=list(obj.get("unread_material") or []),
                    projection=v0["projection"], intrinsics=[float(v0[k]) for k in ("fx", "fy", "cx", "cy")],
                    poses=[np.asarray(v["pose"], np.float64).reshape(16).tolist() for v in views],
                    depth_near=[float(v["depth_near"]) for v in views], depth_far=[float(v["depth_far"]) for v in views])
        if "metric_depth_unit" in v0:
            meta["metric_depth_unit"] = float(v0["metric_depth_unit"])
    _member(tar, f"{key}.json", (json.dumps(meta, sort_keys=True) + "\n").encode())
    _member(tar, f"{key}.cls", str(int(obj["label"])).encode())
    _member(tar, f"{key}.voxels.npy", _npy(reader.unpack_voxels(obj["voxels"])))
    _member(tar, f"{key}.entropy.npy", _npy(np.asarray(obj["entropy"], np.float32)))
    if reader.points:
        _member(tar, f"{key}.points.npy", _npy(np.asarray(obj["points"], np.float32).reshape(-1, 6)))
    width = max(2, len(str(reader.n_views - 1)))
    for c in reader.channels:
        for v in views:
            _member(tar, f"{key}.{int(v['view']):0{width}d}.{c}.png", _png(v[c]))


def export_wds(split_dir: str | Path, out: str | Path, compress: bool = True, progress: bool = True) -> dict:
    """Write ``split_dir``'s objects as WebDataset tars into ``out``; return the export's manifest.

    Tars: ``<split>-KKKKK-of-NNNNN.tar.gz`` (``.tar`` with ``compress=False``), one per
    shard of the split."""
    from tqdm.auto import tqdm

    reader = SplitReader(split_dir)
    m = reader.manifest
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n, split = len(m["shards"]), m["split"]
    ext = ".tar.gz" if compress else ".tar"
    (out / "manifest.json").unlink(missing_ok=True)   # not finished until it is rewritten
    keys: dict[str, str] = {}
    shards = []
    bar = tqdm(total=len(reader), desc=f"export {split}", unit="obj", disable=not progress or None)
    try:
        for k in range(n):
            name = f"{split}-{k:05d}-of-{n:05d}{ext}"
            count = 0

            def write(f):
                nonlocal count
                with contextlib.ExitStack() as stack:
                    if compress:
                        f = stack.enter_context(gzip.GzipFile(filename="", mode="wb", fileobj=f, mtime=0))
                    tar = stack.enter_context(tarfile.open(fileobj=f, mode="w", format=tarfile.PAX_FORMAT))
                    for obj, views in shard_objects(reader, k):
                        key = sample_key(obj["object_id"])
                        if keys.setdefault(key, obj["object_id"]) != obj["object_id"]:
                            raise DatasetError(f"objects {keys[key]!r} and {obj['object_id']!r} share the "
                                               f"WebDataset key {key!r}")
                        write_sample(tar, reader, obj, views)
                        count += 1
                        bar.update(1)

            atomic_write(out / name, write)
            shards.append({"name": name, "sha256": sha256_file(out / name), "samples": count})
    finally:
        bar.close()
    names = {s["name"] for s in shards}
    for old in out.glob(f"{split}-?????-of-?????.tar*"):
        if old.name not in names:   # an earlier export with another shard count
            old.unlink()
    manifest = {
        "format": "webdataset", "schema_version": WDS_SCHEMA, "split": split, "config": m["config"],
        "classes": m["classes"], "params": m["params"], "samples": sum(s["samples"] for s in shards),
        "urls": f"{split}-{{{0:05d}..{n - 1:05d}}}-of-{n:05d}{ext}", "shards": shards,
    }
    write_json(out / "manifest.json", manifest)
    return manifest
