"""Checking a built split: schema, counts, checksums, images, voxels, entropies."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

# each optional channel's decoded image: shape and dtype from the view's (H, W) (else (H, W) uint8)
CHANNEL_SHAPES = {"normals": lambda s: ((*s, 3), np.uint8), "rgb": lambda s: ((*s, 4), np.uint8),
                  "metric_depth": lambda s: (s, np.uint16)}

from ..core.errors import DatasetError
from ..core.fileio import sha256_file
from ..geometry.depth import png_decode
from ..geometry.entropy import entropy_from_counts, histograms
from .shards import POINTS_COLUMN, SCHEMA_VERSION, SplitReader, read_shard_meta, rig_columns


def verify_split(path: str | Path, deep: bool = True, jobs: int = 1) -> list[str]:
    """Problems found in ``OUT/<split>`` (empty list: the split is sound).

    Checks the manifest and schema version, that every listed shard exists with
    its sha256 and was written by the same run (config), row counts, and with
    ``deep``: every PNG decodes to image_size^2 8-bit, each object has all its
    views in order, voxels unpack to the grid with an empty padding border, and
    each stored entropy equals the entropy of its stored image. ``jobs`` worker
    processes (0: all cores) decode the row groups in parallel.
    """
    path = Path(path)
    try:
        reader = SplitReader(path)
    except DatasetError as e:
        return [str(e)]
    m = reader.manifest
    problems = []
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
            elif meta.get("config") != m["config"] or meta.get("schema_version") != m.get("schema_version", SCHEMA_VERSION):
                problems.append(f"{f}: written by another run (config {meta.get('config')}, manifest {m['config']})")
    if problems or not deep:
        return problems
    from joblib import Parallel, delayed

    try:
        object_units = reader.units("objects")
        tasks = [delayed(_check_unit)(path, "objects", u) for u in object_units]
        tasks += [delayed(_check_unit)(path, "views", u) for u in reader.units("views")]
        results = Parallel(n_jobs=jobs or -1)(tasks)
    except Exception as e:  # a shard that decodes badly despite a matching checksum
        return [f"{path}: cannot read shards: {type(e).__name__}: {e}"]
    n_units = len(object_units)
    ids = [i for keys, _ in results[:n_units] for i in keys]
    n_views = reader.n_views
    expected = {i: iter(range(n_views)) for i in ids}
    counts = dict.fromkeys(ids, 0)
    for keys, found in results:
        problems += found
    for keys, _ in results[n_units:]:
        for oid, view in keys:
            if oid not in expected:
                problems.append(f"view of unknown object {oid}")
                continue
            if next(expected[oid], None) != view:
                problems.append(f"{oid}: views out of order at view {view}")
            counts[oid] += 1
    for oid, c in counts.items():
        if c != n_views:
            problems.append(f"{oid}: {c} views, want {n_views}")
    if len(ids) != m["counts"]["objects"]:
        problems.append(f"{path}: {len(ids)} objects in shards, manifest says {m['counts']['objects']}")
    if len(set(ids)) != len(ids):
        problems.append(f"{path}: duplicate object ids")
    return problems


def _check_unit(path: Path, kind: str, unit) -> tuple[list, list[str]]:
    """Worker task: one row group (or NPZ shard) of ``kind`` checked on its own: its keys
    (object ids, or ``(object id, view)`` pairs, in order) and the problems found."""
    reader = SplitReader(path)
    p = reader.manifest["params"]
    n_views, size, pad = reader.n_views, p["image_size"], p["pad"]
    cameras = rig_columns(reader.rig)
    batch = reader.read_unit(unit)
    keys, problems, hists, stored = [], [], [], []
    for i in range(len(batch["object_id"])):
        row = {k: batch[k][i] for k in batch}
        oid = row["object_id"]
        if kind == "objects":
            keys.append(oid)
            g = reader.unpack_voxels(row["voxels"])
            if pad and (g[:pad].any() or g[-pad:].any() or g[:, :pad].any() or g[:, -pad:].any()
                        or g[:, :, :pad].any() or g[:, :, -pad:].any()):
                problems.append(f"{oid}: voxels in the padding border")
            if not g.any():
                problems.append(f"{oid}: empty voxel grid")
            ent = np.asarray(row["entropy"], np.float32)
            if ent.shape != (n_views,) or not np.all(np.isfinite(ent)):
                problems.append(f"{oid}: entropy is not {n_views} finite values")
            if reader.points:
                problems += _check_points(oid, row.get(POINTS_COLUMN), reader.points)
            if row["class_name"] not in reader.classes or reader.classes.index(row["class_name"]) != row["label"]:
                problems.append(f"{oid}: label {row['label']} does not match class {row['class_name']}")
            continue
        keys.append((oid, int(row["view"])))
        img = png_decode(row["depth"]) if isinstance(row["depth"], bytes) else np.asarray(row["depth"])
        if img.shape != (size, size) or img.dtype != np.uint8:
            problems.append(f"{oid} view {row['view']}: image {img.shape} {img.dtype}, want {size}x{size} uint8")
            continue
        hists.append(histograms(img[None])[0])
        stored.append((oid, row["view"], row["entropy"]))
        problems += _check_camera(reader, row, img, cameras)
    if hists:   # the entropies of the whole unit at once (entropy_from_counts: view_entropies' arithmetic)
        found = entropy_from_counts(np.stack(hists))
        for (oid, view, want), got in zip(stored, found):
            if not abs(got - want) <= 1e-5:
                problems.append(f"{oid} view {view}: stored entropy differs from its image's")
    return keys, problems


def _check_points(oid: str, points, n: int) -> list[str]:
    """The problems of one object's surface points: (n, 6) finite, unit normals."""
    p = None if points is None else np.asarray(points, np.float32).reshape(-1, 6)
    if p is None or p.shape != (n, 6) or not np.all(np.isfinite(p)):
        return [f"{oid}: points are not {n} finite rows of x, y, z, nx, ny, nz"]
    if not np.allclose(np.linalg.norm(p[:, 3:], axis=1), 1, atol=1e-4):
        return [f"{oid}: point normals are not unit vectors"]
    return []


def _check_camera(reader: SplitReader, row: dict, depth8: np.ndarray, cameras: dict) -> list[str]:
    """The problems of one view's camera and channels (schema 2): the camera is the rig's, the
    depth range holds a view's hits, every channel decodes to its shape, the mask is the depth's."""
    if "pose" not in row:      # schema 1: no cameras
        return []
    oid, v = row["object_id"], int(row["view"])
    where = f"{oid} view {v}"
    out = []
    for k in ("fx", "fy", "cx", "cy", "pose"):
        if not np.allclose(np.asarray(row[k], np.float64), np.asarray(cameras[k][v], np.float64), atol=1e-5):
            out.append(f"{where}: {k} is not the rig's")
    if (depth8 > 0).any() != (row["depth_far"] > 0) or row["depth_near"] > row["depth_far"]:
        out.append(f"{where}: depth range {row['depth_near']}..{row['depth_far']} does not fit its image")
    size = depth8.shape
    for c in reader.channels:
        if c == "depth":
            continue
        img = png_decode(row[c]) if isinstance(row[c], bytes) else np.asarray(row[c])
        want = CHANNEL_SHAPES.get(c, lambda s: (s, np.uint8))(size)
        if img.shape != want[0] or img.dtype != want[1]:
            out.append(f"{where}: {c} image {img.shape} {img.dtype}, want {want[0]} {np.dtype(want[1])}")
        elif c == "mask" and not np.array_equal(img > 0, depth8 > 0):
            out.append(f"{where}: mask differs from the depth's foreground")
        elif c == "rgb" and reader.manifest.get("params", {}).get("antialias"):
            out += _check_coverage_alpha(img, depth8, where)
        elif c == "rgb" and not np.array_equal(img[..., 3] > 0, depth8 > 0):
            out.append(f"{where}: rgb alpha differs from the depth's foreground")
        elif c == "rgb" and (img[..., 3][depth8 > 0] != 255).any() or c == "rgb" and img[depth8 == 0].any():
            out.append(f"{where}: rgb is not opaque on the object and (0, 0, 0, 0) elsewhere")
    return out


def _check_coverage_alpha(img: np.ndarray, depth8: np.ndarray, where: str) -> list[str]:
    """An antialiased rgb: alpha (the coverage) is 0 beyond a pixel of the depth's foreground,
    and a pixel of alpha 0 is (0, 0, 0, 0)."""
    from scipy import ndimage

    near = ndimage.binary_dilation(depth8 > 0, structure=np.ones((3, 3), bool))
    if (img[..., 3][~near] > 0).any():
        return [f"{where}: rgb alpha covers pixels beyond the depth's foreground"]
    if img[img[..., 3] == 0].any():
        return [f"{where}: rgb is not (0, 0, 0, 0) where its alpha is 0"]
    return []


def summary(path: str | Path) -> dict:
    """Counts of a split's manifest, for metrics files."""
    m = json.loads((Path(path) / "manifest.json").read_text())
    return {**m["counts"], "shards": len(m["shards"]), "classes": len(m["classes"])}
