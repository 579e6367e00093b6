"""Table 3's fraction classifiers under cheaper recipes, on validation objects only (prints
seconds and the kept epoch's validation accuracy per recipe).

    python benchmarks/table3_recipe.py --fraction 0.3333 --subsample views \
        --recipe 12:20 --recipe 6:10 [--train data/shards/train] [--view-cache .cache/views]

Run from a workspace whose ``params.yaml`` holds the classifier's settings (after
``more-data experiment``, the real-data profile's). Each ``--recipe EPOCHS:VIEWS`` trains the
classifier of that fraction with ``epochs`` and ``views_per_object`` replaced (everything
else as ``train_classifier``), on the same held-out training objects, without a test pass:
the test split plays no part in the choice. The view cache is shared with the experiment's
classifiers (built first if missing).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.bench import machine  # noqa: E402
from pipeline.config import SUBSAMPLES, load_config  # noqa: E402
from pipeline.core.heap import retain_freed_memory  # noqa: E402
from pipeline.learn.train import train_classifier  # noqa: E402


def kept_epoch(history: Path) -> dict:
    """The validated epoch of lowest validation loss in a classifier's ``history.csv``."""
    rows = [r for r in csv.DictReader(history.open()) if not math.isnan(float(r["val_loss"]))]
    return min(rows, key=lambda r: float(r["val_loss"]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--train", default="data/shards/train")
    ap.add_argument("--view-cache", default=".cache/views")
    ap.add_argument("--fraction", type=float, required=True)
    ap.add_argument("--subsample", choices=SUBSAMPLES, default="views")
    ap.add_argument("--recipe", action="append", required=True, help="EPOCHS:VIEWS_PER_OBJECT (repeatable)")
    a = ap.parse_args(argv)
    retain_freed_memory()
    base = replace(load_config().train_classifier, train_fraction=a.fraction, subsample=a.subsample)
    print(f"{machine()}, fraction {a.fraction:g} of the {a.subsample}, "
          f"base: {base.epochs} epochs, {base.views_per_object} views per object, {base.precision}")
    for recipe in a.recipe:
        epochs, views = (int(x) for x in recipe.split(":"))
        cfg = replace(base, epochs=epochs, views_per_object=views)
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            train_classifier(a.train, None, out, cfg, cache_dir=a.view_cache, log=lambda *_: None)
            seconds = time.perf_counter() - t0
            best = kept_epoch(Path(out) / "history.csv")
        print(f"{epochs:>3} epochs x {views:>2} views per object: {seconds / 60:6.1f} min, kept epoch "
              f"{best['epoch']}, validation class {float(best['val_class_acc']):.3f}, "
              f"viewpoint {float(best['val_view_acc']):.3f}", flush=True)


if __name__ == "__main__":
    main()
