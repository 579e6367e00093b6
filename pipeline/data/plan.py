"""The plan of one split's build (:class:`RenderPlan`, :func:`plan_split`): its entries cut
into shards, what an earlier run already finished (shards here or in the store, partial
objects, the object cache), and where everything goes."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from ..config import DataSpec
from ..core.fileio import write_json
from .dataset import content_key
from .fingerprint import config_hash
from .lock import LOCK_NAME
from .objects import ObjectCache, load_partial, save_partial
from .shards import ObjectRow, Reject, read_shard_meta, shard_names, shard_record
from .store import SplitUpload


@dataclass
class RenderPlan:
    """One split's build: its entries cut into shards, what a previous run already finished,
    and where everything goes."""

    out: Path
    split: str
    spec: DataSpec
    classes: list[str]
    entries: list[dict]
    config: str                     # config hash: params + classes + shaping code
    chunks: list[list[dict]]        # shard k's entries
    done: dict = field(default_factory=dict)     # k -> metadata of a finished shard
    cached: dict = field(default_factory=dict)   # (k, i) -> finished object of an unfinished shard
    cache: ObjectCache | None = None             # objects rendered by earlier builds, by content
    upload: SplitUpload | None = None            # the store the split goes to (out is its staging)
    records: dict = field(default_factory=dict)  # k -> manifest record of a finished shard not in out
    counts: dict = field(default_factory=lambda: {"rendered": 0, "object cache": 0, "partial": 0})

    def finished(self, k: int, i: int, r: ObjectRow | Reject) -> None:
        """A newly rendered object: saved as a partial object and in the object cache."""
        save_partial(self.partial / f"{k:05d}-{i:05d}.npz", r, self.chunks[k][i])
        if self.cache is not None:
            self.cache.put(r, self.chunks[k][i])
        self.counts["rendered"] += 1

    def report(self) -> str:
        kept = sum(len(self.chunks[k]) for k in range(self.count)) - sum(self.counts.values())
        return (f"render {self.split}: {self.counts['rendered']} objects rendered, {self.counts['object cache']} "
                f"from the object cache, {self.counts['partial']} from an interrupted run, {kept} in shards kept")

    @property
    def count(self) -> int:
        return len(self.chunks)

    @property
    def partial(self) -> Path:
        """Finished objects of unfinished shards, one file each."""
        return self.out / f".partial-{self.config}"

    @property
    def records_dir(self) -> Path:
        """Manifest records of the shards workers wrote to the store, one file each."""
        return self.out / f".shards-{self.config}"

    @property
    def todo(self) -> list[int]:
        return [k for k in range(self.count) if k not in self.done]

    def shard_written(self, k: int, meta: dict, record: dict | None = None) -> None:
        """Shard ``k`` is finished (``record``: its manifest record, if it is not in ``out``)."""
        self.done[k] = meta
        if record is not None:
            self.records[k] = record
            self.save_record(k, meta, record)
        elif self.upload is not None:
            for name in shard_names(k, self.count, self.spec.format):
                self.upload.put(self.out / name)
        for p in self.partial.glob(f"{k:05d}-*.npz"):
            p.unlink()

    def save_record(self, k: int, meta: dict, record: dict) -> None:
        self.records_dir.mkdir(exist_ok=True)
        write_json(self.records_dir / f"{k:05d}.json", {"meta": meta, "record": record})

    def record(self, k: int) -> dict:
        """Shard ``k``'s manifest record: file names and sha256s."""
        return self.records.get(k) or shard_record(self.out, k, self.count, self.spec.format)

    def open_shard(self, name: str):
        """A shard file of this split, here or (written by a worker) in the store, opened for reading."""
        if (self.out / name).is_file() or self.upload is None:
            return open(self.out / name, "rb")
        return self.upload.fs.open(f"{self.upload.path}/{name}", "rb")

    def untouched(self, k: int) -> bool:
        """Whether no object of unfinished shard ``k`` is held here yet (from the object
        cache, an interrupted run or the large-mesh pass): such a shard can go to a worker whole."""
        return not any((k, i) in self.cached for i in range(len(self.chunks[k])))

    def chunk_meta(self, k: int) -> dict:
        grid_n = self.spec.voxels.size
        return {"config": self.config, "split": self.split, "n_azimuths": self.spec.rig.n_azimuths,
                "image_size": self.spec.rig.image_size, "voxel_bytes": (grid_n ** 3 + 7) // 8,
                "inputs": [[e["object_id"], content_key(e)] for e in self.chunks[k]]}

    def missing(self) -> list[tuple[int, int, dict]]:
        """``(shard, index, entry)`` of every object still to compute, in order."""
        return [(k, i, e) for k in self.todo for i, e in enumerate(self.chunks[k]) if (k, i) not in self.cached]


def plan_split(entries: list[dict], classes: list[str], out: Path, split: str, spec: DataSpec,
               cache: ObjectCache | None = None, upload: SplitUpload | None = None) -> RenderPlan:
    """The plan of a build into ``out``: finished shards of this very config are kept (and
    their finished objects, and those of ``cache``), everything else this package wrote
    there is removed. With ``upload``, shards the store holds with this config and inputs
    (written there by workers) are finished too."""
    size = spec.objects_per_shard
    count = (len(entries) + size - 1) // size
    plan = RenderPlan(out, split, spec, list(classes), entries, config_hash(spec, classes),
                      [entries[k * size:(k + 1) * size] for k in range(count)], cache=cache, upload=upload)

    def matches(metas, want):
        return all(m is not None and all(m.get(x) == want[x] for x in want) for m in metas)

    keep = set()
    for k in range(count):
        names = shard_names(k, count, spec.format)
        metas = [read_shard_meta(out / n) if (out / n).is_file() else None for n in names]
        want = plan.chunk_meta(k)
        if matches(metas, want):
            plan.done[k] = metas[1]
            keep.update(names)
        elif upload is not None and matches(metas := [upload.shard_meta(n) for n in names], want):
            plan.done[k] = metas[1]
            plan.records[k] = _stored_record(plan, k, metas[1])
    for p in out.iterdir():
        ours = p.name.startswith((".", "objects-", "views-")) or p.name == "manifest.json"
        if p.is_file() and p.name not in keep and p.name != LOCK_NAME and ours:
            p.unlink()
        elif p.is_dir() and p.name.startswith((".partial-", ".shards-")) and p not in (plan.partial,
                                                                                      plan.records_dir):
            shutil.rmtree(p, ignore_errors=True)
    plan.partial.mkdir(exist_ok=True)
    for k in plan.todo:
        for i, e in enumerate(plan.chunks[k]):
            r = load_partial(plan.partial / f"{k:05d}-{i:05d}.npz", e)
            src = "partial"
            if r is None and cache is not None:
                r, src = cache.get(e), "object cache"
            if r is not None:
                plan.cached[k, i] = r
                plan.counts[src] += 1
    return plan


def _stored_record(plan: RenderPlan, k: int, meta: dict) -> dict:
    """The manifest record of shard ``k``, which the store holds: from the record its worker's
    task left (if it is of this very shard), else by reading the files back."""
    path = plan.records_dir / f"{k:05d}.json"
    try:
        saved = json.loads(path.read_text())
        if saved["meta"] == meta:
            return saved["record"]
    except (OSError, ValueError, KeyError):
        pass
    record = shard_record(plan.out, k, plan.count, plan.spec.format, sha256=plan.upload.sha256)
    plan.save_record(k, meta, record)
    return record


def space_needed(plan: RenderPlan) -> int:
    """Bytes the unfinished shards of ``plan`` still need, estimated from what is on disk:
    the mean size of an object in finished shards and partial objects, times the objects of
    unfinished shards, twice (partial object and shard exist together until the shard lands)."""
    done = [plan.out / n for k in plan.done for n in shard_names(k, plan.count, plan.spec.format)]
    partial = list(plan.partial.glob("*.npz"))
    n_done = sum(plan.done[k]["rows"] for k in plan.done) + len(partial)
    size = sum(p.stat().st_size for p in done + partial if p.exists())
    per_object = size / n_done if n_done else 0
    left = sum(len(plan.chunks[k]) for k in range(plan.count) if k not in plan.done)
    return int(2 * per_object * left - sum(p.stat().st_size for p in partial))


def solo_entries(missing: list[tuple[int, int, dict]], solo_faces: int) -> list[tuple[int, int, dict]]:
    """The entries of ``missing`` too large to run beside others: more than ``solo_faces``
    triangles (entries without a count, or already rejected, are not)."""
    return [m for m in missing if not m[2].get("error") and (m[2].get("n_faces") or 0) > solo_faces]
