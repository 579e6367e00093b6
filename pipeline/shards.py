"""The shard format (schema version 1): writing, reading and verifying.

Layout of one split, ``OUT/<split>/``::

    objects-00000-of-000NN.parquet   one row per object
    views-00000-of-000NN.parquet     one row per object and view
    manifest.json                    written last: schema, params, classes, counts, sha256s, rejects

Shard ``k`` holds the objects of input entries ``k*S .. (k+1)*S-1`` of the
split's manifest order (``S`` = shard size); rejected inputs leave no rows, so
shards may be shorter than ``S``. ``--format npz`` writes ``.npz`` shards of the
same content, with the depth images decoded to uint8 arrays. See the README
for the column list; :data:`OBJECT_COLUMNS` and :data:`VIEW_COLUMNS` are the
definition.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .depth import png_decode
from .errors import DatasetError
from .fileio import atomic_write, sha256_file
from .rig import ring_azimuth

SCHEMA_VERSION = 1
FORMATS = ("parquet", "npz")
META_KEY = "more_data"

# Storage sizes. A Parquet row group holds ROW_GROUP_OBJECTS whole objects (so the views of
# one object never straddle two groups, and row group g of a views shard holds the views of
# the objects of row group g of its objects shard). A Parquet shard holds PARQUET_SHARD_OBJECTS
# objects (about 118 MB of views per shard on ModelNet10 at 224 px); an NPZ shard is read
# whole, so it holds as many objects as fit NPZ_SHARD_BYTES of decoded depth images.
ROW_GROUP_OBJECTS = 10
PARQUET_SHARD_OBJECTS = 1024
NPZ_SHARD_BYTES = 256 * 2 ** 20

OBJECT_COLUMNS = ("object_id", "class_name", "label", "split", "source", "source_sha256", "voxels", "entropy")
VIEW_COLUMNS = ("object_id", "label", "view", "ring", "azimuth", "depth", "entropy")


def default_shard_size(fmt: str, n_views: int, image_size: int) -> int:
    """Objects per shard when ``render.shard_size`` is 0 (auto)."""
    if fmt == "npz":
        return max(1, min(PARQUET_SHARD_OBJECTS, NPZ_SHARD_BYTES // (n_views * image_size ** 2)))
    return PARQUET_SHARD_OBJECTS


def shard_names(index: int, count: int, fmt: str) -> tuple[str, str]:
    """File names ``(objects, views)`` of shard ``index`` of ``count``."""
    return (f"objects-{index:05d}-of-{count:05d}.{fmt}", f"views-{index:05d}-of-{count:05d}.{fmt}")


# ---------------------------------------------------------------- writing
def write_shard(out: Path, index: int, count: int, fmt: str, rows: list[dict], meta: dict,
                n_views: int) -> dict:
    """Write one shard pair atomically (views first, objects last); return its manifest record.

    ``rows`` are the accepted objects: dicts with the object columns plus
    ``png`` (list of n_views PNG bytes) in place of the view rows.
    """
    obj_name, view_name = shard_names(index, count, fmt)
    meta = {**meta, "schema_version": SCHEMA_VERSION, "shard": index, "of": count}
    view_cols = {
        "object_id": [r["object_id"] for r in rows for _ in range(n_views)],
        "label": np.repeat(np.array([r["label"] for r in rows], np.int32), n_views),
        "view": np.tile(np.arange(n_views, dtype=np.int16), len(rows)),
        "entropy": np.concatenate([r["entropy"] for r in rows]).astype(np.float32) if rows
        else np.zeros(0, np.float32),
    }
    n_az = meta["n_azimuths"]
    ring, az = ring_azimuth(view_cols["view"], n_az)
    view_cols["ring"], view_cols["azimuth"] = ring.astype(np.int8), az.astype(np.int8)
    pngs = [p for r in rows for p in r["png"]]
    obj_cols = {k: [r[k] for r in rows] for k in OBJECT_COLUMNS}
    if fmt == "parquet":
        _write_parquet(out / view_name, _views_table(view_cols, pngs, meta), ROW_GROUP_OBJECTS * n_views)
        _write_parquet(out / obj_name, _objects_table(obj_cols, meta, n_views), ROW_GROUP_OBJECTS)
    elif fmt == "npz":
        size = meta["image_size"]
        depth = np.stack([png_decode(p) for p in pngs]) if pngs else np.zeros((0, size, size), np.uint8)
        _write_npz(out / view_name, {**{k: np.asarray(view_cols[k]) for k in view_cols}, "depth": depth}, meta)
        arrays = {k: np.asarray(obj_cols[k]) for k in ("object_id", "class_name", "split", "source",
                                                        "source_sha256")}
        arrays["label"] = np.asarray(obj_cols["label"], np.int32)
        nbytes = meta["voxel_bytes"]
        arrays["voxels"] = (np.stack([np.frombuffer(b, np.uint8) for b in obj_cols["voxels"]]) if rows
                            else np.zeros((0, nbytes), np.uint8))
        arrays["entropy"] = (np.stack(obj_cols["entropy"]).astype(np.float32) if rows
                             else np.zeros((0, n_views), np.float32))
        _write_npz(out / obj_name, arrays, meta)
    else:
        raise ValueError(f"unknown shard format {fmt!r}; choose from {', '.join(FORMATS)}")
    return shard_record(out, index, count, fmt)


def shard_record(out: Path, index: int, count: int, fmt: str) -> dict:
    obj_name, view_name = shard_names(index, count, fmt)
    return {
        "objects": obj_name, "objects_sha256": sha256_file(out / obj_name),
        "views": view_name, "views_sha256": sha256_file(out / view_name),
    }


def _objects_table(cols, meta, n_views):
    import pyarrow as pa

    schema = pa.schema([
        ("object_id", pa.string()), ("class_name", pa.string()), ("label", pa.int32()), ("split", pa.string()),
        ("source", pa.string()), ("source_sha256", pa.string()), ("voxels", pa.binary()),
        ("entropy", pa.list_(pa.float32(), n_views)),
    ], metadata={META_KEY: json.dumps(meta, sort_keys=True)})
    ent = [np.asarray(e, np.float32) for e in cols["entropy"]]
    data = {**cols, "entropy": pa.FixedSizeListArray.from_arrays(
        pa.array(np.concatenate(ent) if ent else np.zeros(0, np.float32)), n_views)}
    return pa.table(data, schema=schema)


def _views_table(cols, pngs, meta):
    import pyarrow as pa

    schema = pa.schema([
        ("object_id", pa.string()), ("label", pa.int32()), ("view", pa.int16()), ("ring", pa.int8()),
        ("azimuth", pa.int8()), ("depth", pa.binary()), ("entropy", pa.float32()),
    ], metadata={META_KEY: json.dumps(meta, sort_keys=True)})
    return pa.table({**cols, "depth": pngs}, schema=schema)


def _write_parquet(path: Path, table, row_group_size: int) -> None:
    import pyarrow.parquet as pq

    def write(f):
        pq.write_table(table, f, compression="zstd", row_group_size=row_group_size, write_statistics=False)

    atomic_write(path, write)


def _write_npz(path: Path, arrays: dict, meta: dict) -> None:
    """A deterministic .npz: fixed member timestamps, no pickled objects."""
    arrays = {**arrays, "__meta__": np.array(json.dumps(meta, sort_keys=True))}

    def write(f):
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for name in sorted(arrays):
                buf = io.BytesIO()
                a = np.asarray(arrays[name])
                np.lib.format.write_array(buf, a if a.flags.c_contiguous else np.ascontiguousarray(a),
                                          allow_pickle=False)
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                z.writestr(info, buf.getvalue())

    atomic_write(path, write)


def read_shard_meta(path: Path) -> dict | None:
    """The metadata a shard was written with, or None if it is unreadable."""
    try:
        if path.suffix == ".parquet":
            import pyarrow.parquet as pq

            md = pq.read_schema(path).metadata or {}
            return json.loads(md[META_KEY.encode()])
        with np.load(path, allow_pickle=False) as z:
            return json.loads(str(z["__meta__"].reshape(-1)[0]))
    except Exception:
        return None


# ---------------------------------------------------------------- reading
class SplitReader:
    """Streams one split's shards as numpy arrays (no PyTorch needed).

    ``SplitReader("data/shards/test")``: ``.manifest``, ``.classes``,
    ``len()`` (objects), ``.objects()`` and ``.views()`` iterators of dicts.
    Memory holds one Parquet row group (or one NPZ shard) at a time.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        mpath = self.path / "manifest.json"
        if not mpath.is_file():
            raise DatasetError(f"{self.path}: no manifest.json (not a finished more-data split)")
        try:
            self.manifest = json.loads(mpath.read_text())
        except (OSError, ValueError) as e:
            raise DatasetError(f"{mpath}: unreadable manifest: {e}") from None
        v = self.manifest.get("schema_version")
        if v != SCHEMA_VERSION:
            raise DatasetError(f"{mpath}: schema version {v!r}, this reader reads version {SCHEMA_VERSION}")
        self.classes: list[str] = self.manifest["classes"]
        self.format: str = self.manifest["format"]
        p = self.manifest["params"]
        self.grid_size: int = p["grid"] + 2 * p["pad"]
        self.n_views: int = p["n_rings"] * p["n_azimuths"]

    def __len__(self) -> int:
        return self.manifest["counts"]["objects"]

    def files(self, kind: str) -> list[Path]:
        """The shard files of ``kind`` (``objects`` or ``views``), in shard order."""
        from .dataset import safe_join

        return [safe_join(self.path, s[kind]) for s in self.manifest["shards"]]

    def units(self, kind: str) -> list[tuple[Path, int | None]]:
        """The smallest readable pieces of a kind, in order: ``(file, row group)`` for Parquet,
        ``(file, None)`` for NPZ (one shard is read whole)."""
        return [u for f in self.files(kind) for u in self.file_units(f)]

    def file_units(self, path: Path) -> list[tuple[Path, int | None]]:
        """The units of one shard file, in order."""
        if self.format == "parquet":
            import pyarrow.parquet as pq

            return [(path, rg) for rg in range(pq.ParquetFile(path).num_row_groups)]
        return [(path, None)]

    def read_unit(self, unit: tuple[Path, int | None], columns: list[str] | None = None) -> dict:
        """One unit as columns: ``{name: array or list}`` (``object_id`` always included)."""
        path, rg = unit
        if rg is not None:
            import pyarrow.parquet as pq

            t = pq.ParquetFile(path).read_row_group(rg, columns=columns)
            return {name: _column(t.column(name)) for name in t.column_names}
        with np.load(path, allow_pickle=False) as z:
            names = [n for n in z.files if n != "__meta__" and (columns is None or n in columns)]
            if "object_id" not in names:
                names.append("object_id")
            return {n: (z[n].tolist() if z[n].dtype.kind == "U" else z[n]) for n in names}

    def batches(self, kind: str, columns: list[str] | None = None) -> Iterator[dict]:
        """Every unit of a kind as columns, in order (one row group in memory at a time)."""
        for unit in self.units(kind):
            yield self.read_unit(unit, columns)

    def unpack_voxels(self, packed) -> np.ndarray:
        n = self.grid_size
        bits = np.unpackbits(np.frombuffer(packed, np.uint8) if isinstance(packed, bytes) else packed)
        return bits[: n ** 3].reshape(n, n, n).astype(bool)

    def objects(self, columns: list[str] | None = None) -> Iterator[dict]:
        """One dict per object: the object columns, ``voxels`` unpacked to (56,56,56) bool,
        ``entropy`` a (60,) float32 array."""
        for batch in self.batches("objects", columns):
            for i in range(len(batch["object_id"])):
                row = {k: batch[k][i] for k in batch}
                if "voxels" in row:
                    row["voxels"] = self.unpack_voxels(row["voxels"])
                if "entropy" in row:
                    row["entropy"] = np.asarray(row["entropy"], np.float32)
                yield row

    def views(self, decode: bool = True, columns: list[str] | None = None) -> Iterator[dict]:
        """One dict per view: ``object_id, label, view, ring, azimuth, depth, entropy``;
        ``depth`` a (224,224) uint8 array (PNG bytes with ``decode=False``, Parquet only)."""
        for batch in self.batches("views", columns):
            for i in range(len(batch["object_id"])):
                row = {k: batch[k][i] for k in batch}
                if decode and isinstance(row.get("depth"), bytes):
                    row["depth"] = png_decode(row["depth"])
                yield row


def _column(col):
    import pyarrow as pa

    if pa.types.is_fixed_size_list(col.type):
        flat = col.combine_chunks()
        return flat.values.to_numpy().reshape(len(flat), col.type.list_size)
    if pa.types.is_binary(col.type) or pa.types.is_string(col.type):
        return col.to_pylist()
    return col.to_numpy()
