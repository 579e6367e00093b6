"""Checking a built split: schema, counts, checksums, images, voxels, entropies."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .depth import png_decode
from .entropy import view_entropies
from .errors import DatasetError
from .fileio import sha256_file
from .shards import SCHEMA_VERSION, SplitReader, read_shard_meta


def verify_split(path: str | Path, deep: bool = True) -> list[str]:
    """Problems found in ``OUT/<split>`` (empty list: the split is sound).

    Checks the manifest and schema version, that every listed shard exists with
    its sha256 and was written by the same run (config), row counts, and with
    ``deep``: every PNG decodes to image_size^2 8-bit, each object has all its
    views in order, voxels unpack to the grid with an empty padding border, and
    each stored entropy equals the entropy of its stored image.
    """
    path = Path(path)
    try:
        reader = SplitReader(path)
    except DatasetError as e:
        return [str(e)]
    m = reader.manifest
    problems = []
    p = m["params"]
    n_views, size, pad = reader.n_views, p["image_size"], p["pad"]
    for s in m["shards"]:
        for kind in ("objects", "views"):
            f = path / s[kind]
            if not f.is_file():
                problems.append(f"{f}: missing shard")
                continue
            if sha256_file(f) != s[f"{kind}_sha256"]:
                problems.append(f"{f}: sha256 differs from the manifest (corrupt or replaced)")
                continue
            meta = read_shard_meta(f)
            if meta is None:
                problems.append(f"{f}: unreadable shard")
            elif meta.get("config") != m["config"] or meta.get("schema_version") != SCHEMA_VERSION:
                problems.append(f"{f}: written by another run (config {meta.get('config')}, manifest {m['config']})")
    if problems or not deep:
        return problems
    n_obj = 0
    ids = []
    try:
        for o in reader.objects():
            n_obj += 1
            ids.append(o["object_id"])
            g = o["voxels"]
            if pad and (g[:pad].any() or g[-pad:].any() or g[:, :pad].any() or g[:, -pad:].any()
                        or g[:, :, :pad].any() or g[:, :, -pad:].any()):
                problems.append(f"{o['object_id']}: voxels in the padding border")
            if not g.any():
                problems.append(f"{o['object_id']}: empty voxel grid")
            if o["entropy"].shape != (n_views,) or not np.all(np.isfinite(o["entropy"])):
                problems.append(f"{o['object_id']}: entropy is not {n_views} finite values")
            if o["class_name"] not in reader.classes or reader.classes.index(o["class_name"]) != o["label"]:
                problems.append(f"{o['object_id']}: label {o['label']} does not match class {o['class_name']}")
        expected = {i: iter(range(n_views)) for i in ids}
        counts = dict.fromkeys(ids, 0)
        for v in reader.views(decode=False):
            oid = v["object_id"]
            if oid not in expected:
                problems.append(f"view of unknown object {oid}")
                continue
            if next(expected[oid], None) != v["view"]:
                problems.append(f"{oid}: views out of order at view {v['view']}")
            counts[oid] += 1
            img = png_decode(v["depth"]) if isinstance(v["depth"], bytes) else np.asarray(v["depth"])
            if img.shape != (size, size) or img.dtype != np.uint8:
                problems.append(f"{oid} view {v['view']}: image {img.shape} {img.dtype}, want {size}x{size} uint8")
                continue
            if not np.isclose(view_entropies(img[None])[0], v["entropy"], atol=1e-5):
                problems.append(f"{oid} view {v['view']}: stored entropy differs from its image's")
        for oid, c in counts.items():
            if c != n_views:
                problems.append(f"{oid}: {c} views, want {n_views}")
    except Exception as e:  # a shard that decodes badly despite a matching checksum
        problems.append(f"{path}: cannot read shards: {type(e).__name__}: {e}")
        return problems
    if n_obj != m["counts"]["objects"]:
        problems.append(f"{path}: {n_obj} objects in shards, manifest says {m['counts']['objects']}")
    if len(set(ids)) != len(ids):
        problems.append(f"{path}: duplicate object ids")
    return problems


def summary(path: str | Path) -> dict:
    """Counts of a split's manifest, for metrics files."""
    m = json.loads((Path(path) / "manifest.json").read_text())
    return {**m["counts"], "shards": len(m["shards"]), "classes": len(m["classes"])}
