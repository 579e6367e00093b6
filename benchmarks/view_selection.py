"""Accuracy against the number of views, per view-selection strategy, on VALIDATION objects.

The objects the trained models held out for validation (from the train split), so the
default of `select` in params.yaml can be chosen without looking at the test split.

    python benchmarks/view_selection.py [--data data] [--out data/eval/validation]

Prints one row per k (class and pose accuracy of each strategy, random views averaged over
draws) and the winner among the predictor's strategies (peaks, spread, utility, fixed,
coverage) at every k and min_distance: the highest class + pose accuracy summed over
k = 1..12 (a strategy good at every number of views), ties to the paper's `peaks`; writes
selection_curve.csv/png for the first min_distance.
"""

import argparse
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import STRATEGIES, SelectConfig  # noqa: E402
from pipeline.learn.records import validation_records  # noqa: E402
from pipeline.learn.view_tables import curve_strategies, selection_curve  # noqa: E402
from pipeline.core.fileio import write_csv  # noqa: E402
from pipeline.learn.infer import NetworkPredictor  # noqa: E402
from pipeline.learn.plots import selection_curve_png  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path("data"), help="DVC data folder (shards/, models/)")
    ap.add_argument("--out", type=Path, default=None, help="where to write the curve (default: DATA/eval/validation)")
    ap.add_argument("--min-distance", type=int, nargs="+", default=[1, 2], help="spread distances to try")
    ap.add_argument("--vote", default="logprob", help="class vote: logprob or majority")
    a = ap.parse_args()
    out = a.out or a.data / "eval" / "validation"
    out.mkdir(parents=True, exist_ok=True)
    t = time.time()
    pred = NetworkPredictor(a.data / "models", selection=SelectConfig(yaw_fusion="vote", stop_class=0.0, stop_yaw=0.0,
                                                                      shape_class=0.0, half_turn_iou=0.0))  # the paper's rule
    recs = validation_records(a.data / "shards" / "train", pred, log=lambda *_: None)
    print(f"{len(recs)} validation objects, {platform.processor() or platform.machine()}, "
          f"classified in {time.time() - t:.0f} s")
    names = curve_strategies(recs, pred.mean_utility)
    totals = {}   # (strategy, min_distance) -> class + pose summed over k = 1..12
    for d in a.min_distance:
        rows = selection_curve(recs, pred.rig, list(range(1, 13)), SelectConfig("spread", 12, d, a.vote),
                               mean_utility=pred.mean_utility)
        print(f"\nmin_distance = {d}, vote {a.vote}")
        print("k   " + " ".join(f"{s[:9]:>9s}_c {s[:9]:>9s}_p" for s in names))
        for r in rows:
            print(f"{r['k']:<3d} " + " ".join(f"{r[f'{s}_class']:11.3f} {r[f'{s}_pose']:11.3f}" for s in names))
        for s in names:
            if s in STRATEGIES:
                totals[(s, d)] = sum(r[f"{s}_class"] + r[f"{s}_pose"] for r in rows[:-1])
        mean = {s: sum(r[f"{s}_class"] for r in rows[:6]) / 6 for s in names}
        print("mean class accuracy, k = 1..6: " + ", ".join(f"{s} {v:.3f}" for s, v in mean.items()))
        if d == a.min_distance[0]:
            write_csv(out / "selection_curve.csv", list(rows[0]), [list(r.values()) for r in rows])
            selection_curve_png(rows, out / "selection_curve.png", "validation objects")
    order = sorted(totals.items(), key=lambda kv: (-round(kv[1], 6), kv[0][0] != "peaks"))
    print("\nclass + pose summed over k = 1..12: " + ", ".join(f"{s} (min_distance {d}) {v:.3f}"
                                                              for (s, d), v in order))
    (s, d), v = order[0]
    print(f"winner: strategy {s}, min_distance {d} ({v - order[1][1]:+.3f} over {order[1][0][0]}, "
          f"min_distance {order[1][0][1]})")


if __name__ == "__main__":
    main()
