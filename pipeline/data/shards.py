"""The shard format (schema version 1): writing (:class:`ShardWriter`) and reading
(:class:`SplitReader`); checking a split is :mod:`pipeline.data.verify`.

Layout of one split, ``OUT/<split>/``::

    objects-00000-of-000NN.parquet   one row per object
    views-00000-of-000NN.parquet     one row per object and view
    manifest.json                    written last: schema, params, classes, counts, sha256s, rejects

Shard ``k`` holds the objects of input entries ``k*S .. (k+1)*S-1`` of the
split's manifest order (``S`` = shard size); rejected inputs leave no rows, so
shards may be shorter than ``S``. ``--format npz`` writes ``.npz`` shards of the
same content, with the depth images decoded to uint8 arrays. The columns are described in
``docs/shards.md``; :data:`OBJECT_COLUMNS` and :data:`VIEW_COLUMNS` are the definition.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..config import FORMATS
from ..core.errors import DatasetError
from ..core.fileio import AtomicFile, atomic_write, sha256_file
from ..geometry.depth import png_decode
from ..geometry.rig import ring_azimuth
from ..geometry.voxelize import padded_size

SCHEMA_VERSION = 1
META_KEY = "more_data"

# A Parquet row group holds ROW_GROUP_OBJECTS whole objects (so the views of one object never
# straddle two groups, and row group g of a views shard holds the views of the objects of row
# group g of its objects shard). Shard sizes: pipeline.config.default_shard_size.
ROW_GROUP_OBJECTS = 10



@dataclass
class ObjectRow:
    """One accepted object on its way into a shard: its objects columns, in order (the
    definition of :data:`OBJECT_COLUMNS`), and the PNG bytes of its views (the views rows)."""

    object_id: str
    class_name: str
    label: int             # index in the sorted class names
    split: str
    source: str            # mesh path relative to the dataset root
    source_sha256: str
    voxels: bytes          # np.packbits of the (G, G, G) bool grid, C order
    entropy: np.ndarray    # (n_views,) float32, bits
    png: list[bytes]       # n_views 8-bit grayscale PNGs, in view order


@dataclass
class Reject:
    """An input that gave no rows, and why."""

    object_id: str
    source: str
    reason: str


OBJECT_COLUMNS = tuple(f.name for f in fields(ObjectRow) if f.name != "png")
VIEW_COLUMNS = ("object_id", "label", "view", "ring", "azimuth", "depth", "entropy")


def shard_names(index: int, count: int, fmt: str) -> tuple[str, str]:
    """File names ``(objects, views)`` of shard ``index`` of ``count``."""
    return (f"objects-{index:05d}-of-{count:05d}.{fmt}", f"views-{index:05d}-of-{count:05d}.{fmt}")


# ---------------------------------------------------------------- writing
def write_shard(out: Path, index: int, count: int, fmt: str, rows: list[ObjectRow], meta: dict,
                n_views: int) -> dict:
    """Write one shard pair of ``rows`` at once (:class:`ShardWriter`); return its manifest record."""
    w = ShardWriter(out, index, count, fmt, n_views, meta["n_azimuths"])
    try:
        for r in rows:
            w.add(r)
        return w.close(meta)
    except BaseException:
        w.abort()
        raise


class ShardWriter:
    """One shard pair, written as its objects arrive.

    ``add(row)`` takes an accepted object (:class:`ObjectRow`). Parquet shards are written one row group
    (:data:`ROW_GROUP_OBJECTS` objects) at a time into temp files, so memory holds one row
    group, not the shard; ``close(meta)`` adds the shard metadata (known only at the end: rows,
    rejects) to both files and renames them into place, views first, objects last. NPZ shards
    are written whole at ``close``. ``abort()`` removes the temp files.
    """

    def __init__(self, out: Path, index: int, count: int, fmt: str, n_views: int, n_azimuths: int):
        if fmt not in FORMATS:
            raise ValueError(f"unknown shard format {fmt!r}; choose from {', '.join(FORMATS)}")
        self.out, self.index, self.count, self.fmt = Path(out), index, count, fmt
        self.n_views, self.n_azimuths = n_views, n_azimuths
        self.obj_name, self.view_name = shard_names(index, count, fmt)
        self.rows: list[ObjectRow] = []
        self.files, self.writers = {}, {}
        if fmt == "parquet":
            import pyarrow.parquet as pq

            for kind, name, schema in (("views", self.view_name, _views_schema()),
                                       ("objects", self.obj_name, _objects_schema(n_views))):
                af = self.files[kind] = AtomicFile(self.out / name)
                self.writers[kind] = af.guard(lambda: pq.ParquetWriter(af.file, schema, compression="zstd",
                                                                       write_statistics=False))

    def add(self, row: ObjectRow) -> None:
        self.rows.append(row)
        if self.fmt == "parquet" and len(self.rows) == ROW_GROUP_OBJECTS:
            self._flush()

    def _flush(self) -> None:
        if not self.rows:
            return
        tables = {"views": _views_table(_view_columns(self.rows, self.n_views, self.n_azimuths),
                                        [p for r in self.rows for p in r.png]),
                  "objects": _objects_table(_object_columns(self.rows), self.n_views)}
        for kind, t in tables.items():
            self.files[kind].guard(lambda: self.writers[kind].write_table(t))
        self.rows = []

    def close(self, meta: dict) -> dict:
        """Finish both files with ``meta`` (plus schema version, shard, of); their manifest record."""
        meta = {**meta, "schema_version": SCHEMA_VERSION, "shard": self.index, "of": self.count}
        if self.fmt == "npz":
            self._write_npz(meta)
        else:
            self._flush()
            for kind in ("views", "objects"):
                w, af = self.writers[kind], self.files[kind]
                af.guard(lambda: (w.add_key_value_metadata({META_KEY: json.dumps(meta, sort_keys=True)}), w.close()))
            for kind in ("views", "objects"):
                self.files[kind].commit()
        return shard_record(self.out, self.index, self.count, self.fmt)

    def abort(self) -> None:
        for w in self.writers.values():
            try:
                w.close()
            except Exception:
                pass
        for af in self.files.values():
            af.abort()

    def _write_npz(self, meta: dict) -> None:
        rows, n_views = self.rows, self.n_views
        view_cols = _view_columns(rows, n_views, self.n_azimuths)
        size = meta["image_size"]
        pngs = [p for r in rows for p in r.png]
        depth = np.stack([png_decode(p) for p in pngs]) if pngs else np.zeros((0, size, size), np.uint8)
        _write_npz(self.out / self.view_name, {**{k: np.asarray(view_cols[k]) for k in view_cols}, "depth": depth},
                   meta)
        obj_cols = _object_columns(rows)
        arrays = {k: np.asarray(obj_cols[k]) for k in ("object_id", "class_name", "split", "source",
                                                        "source_sha256")}
        arrays["label"] = np.asarray(obj_cols["label"], np.int32)
        arrays["voxels"] = (np.stack([np.frombuffer(b, np.uint8) for b in obj_cols["voxels"]]) if rows
                            else np.zeros((0, meta["voxel_bytes"]), np.uint8))
        arrays["entropy"] = (np.stack(obj_cols["entropy"]).astype(np.float32) if rows
                             else np.zeros((0, n_views), np.float32))
        _write_npz(self.out / self.obj_name, arrays, meta)


def _object_columns(rows: list[ObjectRow]) -> dict:
    return {k: [getattr(r, k) for r in rows] for k in OBJECT_COLUMNS}


def _view_columns(rows: list[ObjectRow], n_views: int, n_azimuths: int) -> dict:
    """The views columns of ``rows`` but the depth: object id, label, view, ring, azimuth, entropy."""
    view = np.tile(np.arange(n_views, dtype=np.int16), len(rows))
    ring, az = ring_azimuth(view, n_azimuths)
    return {
        "object_id": [r.object_id for r in rows for _ in range(n_views)],
        "label": np.repeat(np.array([r.label for r in rows], np.int32), n_views),
        "view": view, "ring": ring.astype(np.int8), "azimuth": az.astype(np.int8),
        "entropy": np.concatenate([r.entropy for r in rows]).astype(np.float32) if rows
        else np.zeros(0, np.float32),
    }


def shard_record(out: Path, index: int, count: int, fmt: str, sha256=None) -> dict:
    """Shard ``index``'s manifest record: its file names and their sha256s (``sha256(name)``;
    default: of the files under ``out``)."""
    obj_name, view_name = shard_names(index, count, fmt)
    sha256 = sha256 or (lambda name: sha256_file(out / name))
    return {"objects": obj_name, "objects_sha256": sha256(obj_name), "views": view_name,
            "views_sha256": sha256(view_name)}


def _objects_schema(n_views: int):
    import pyarrow as pa

    return pa.schema([
        ("object_id", pa.string()), ("class_name", pa.string()), ("label", pa.int32()), ("split", pa.string()),
        ("source", pa.string()), ("source_sha256", pa.string()), ("voxels", pa.binary()),
        ("entropy", pa.list_(pa.float32(), n_views)),
    ])


def _views_schema():
    import pyarrow as pa

    return pa.schema([
        ("object_id", pa.string()), ("label", pa.int32()), ("view", pa.int16()), ("ring", pa.int8()),
        ("azimuth", pa.int8()), ("depth", pa.binary()), ("entropy", pa.float32()),
    ])


def _objects_table(cols, n_views):
    import pyarrow as pa

    ent = [np.asarray(e, np.float32) for e in cols["entropy"]]
    data = {**cols, "entropy": pa.FixedSizeListArray.from_arrays(
        pa.array(np.concatenate(ent) if ent else np.zeros(0, np.float32)), n_views)}
    return pa.table(data, schema=_objects_schema(n_views))


def _views_table(cols, pngs):
    import pyarrow as pa

    return pa.table({**cols, "depth": pngs}, schema=_views_schema())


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


def read_shard_meta(path, opener=None) -> dict | None:
    """The metadata a shard was written with, or None if it is unreadable. ``opener(path)``
    opens it as a binary file (default: a local file; a store's ``fs.open`` reads only the
    footer of a Parquet shard)."""
    try:
        with (opener or (lambda p: open(p, "rb")))(path) as f:
            if str(path).endswith(".parquet"):
                import pyarrow.parquet as pq

                md = pq.ParquetFile(f).metadata.metadata or {}   # the file's key-value metadata
                return json.loads(md[META_KEY.encode()])
            with np.load(f, allow_pickle=False) as z:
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
        self.grid_size: int = padded_size(p["grid"], p["pad"])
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
