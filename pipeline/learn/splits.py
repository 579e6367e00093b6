"""Which objects a model trains, validates and tests on: the train and test splits checked against
each other, and the objects held out for validation by object (never by view), from a seeded
permutation (:func:`choose_objects`)."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

from ..core.errors import DatasetError
from ..data.shards import SplitReader
from .checkpoints import data_hash


def object_ids(reader: SplitReader) -> list[str]:
    return [o["object_id"] for o in reader.objects(columns=["object_id"])]


def choose_objects(ids: list[str], fraction: float, val_fraction: float, seed: int) -> tuple[set, set]:
    """``(train_ids, val_ids)``: a seeded permutation of the objects; the first
    ``val_fraction`` are validation, then ``fraction`` of the rest train."""
    if not 0 < fraction <= 1:
        raise ValueError(f"train fraction must be in (0, 1], not {fraction}")
    order = np.random.default_rng(seed).permutation(len(ids))
    n_val = int(round(val_fraction * len(ids))) if val_fraction > 0 else 0
    n_val = min(max(n_val, 1 if val_fraction > 0 and len(ids) > 1 else 0), len(ids) - 1)
    val = {ids[i] for i in order[:n_val]}
    rest = [ids[i] for i in order[n_val:]]
    n_train = max(1, int(math.ceil(fraction * len(rest))))
    return set(rest[:n_train]), val


class Splits:
    """The train and test splits of a run, checked against each other, and the held-out objects."""

    def __init__(self, train_dir, test_dir, fraction: float, val_fraction: float, seed: int,
                 exclude: set | None = None):
        """``exclude``: objects neither trained nor validated on (another fold's, for cross-fitting)."""
        self.train_dir, self.test_dir = Path(train_dir), Path(test_dir)
        self.train, self.test = SplitReader(train_dir), SplitReader(test_dir)
        for r in (self.train, self.test):
            r.require_grid("training MORE's models (the entropy map's 3D CNN, the viewpoint head and the pose)")
        if self.train.classes != self.test.classes:
            raise DatasetError(f"train and test splits have different class lists "
                               f"({self.train.classes} vs {self.test.classes})")
        self.train_ids, self.val_ids = choose_objects(object_ids(self.train), fraction, val_fraction, seed)
        self.train_ids -= set(exclude or ())
        self.data = data_hash(train_dir, test_dir)

    def card(self) -> dict:
        return {"data": self.data, "data_params": self.train.manifest["params"], "classes": self.train.classes,
                "n_views": self.train.n_views, "train_objects": len(self.train_ids), "val_objects": len(self.val_ids),
                "train_ids_sha256": ids_digest(self.train_ids)}


def ids_digest(ids) -> str:
    """SHA-256 of the sorted object ids, one per line: which objects a model trained on."""
    return hashlib.sha256("\n".join(sorted(ids)).encode()).hexdigest()
