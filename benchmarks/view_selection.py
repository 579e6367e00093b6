"""Accuracy against the number of views, per view-selection strategy, on VALIDATION objects.

The objects both trained models held out for validation (from the train split), so the
default of `select` in params.yaml can be chosen without looking at the test split.

    python benchmarks/view_selection.py [--data data] [--out data/eval/validation]

Prints one row per k (class and pose accuracy of each strategy) and the winner: the
(strategy, k, min_distance) of `peaks` or `spread` with the highest class + pose
accuracy, ties to fewer views, then to `peaks` (the paper); writes selection_curve.csv/png.
"""

import argparse
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.evaluate import CURVE_STRATEGIES, multi_view, selection_curve, validation_records  # noqa: E402
from pipeline.fileio import write_csv  # noqa: E402
from pipeline.show import selection_curve_png  # noqa: E402
from pipeline.infer import NetworkPredictor  # noqa: E402
from pipeline.config import SelectConfig  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path("data"), help="DVC data folder (shards/, models/)")
    ap.add_argument("--out", type=Path, default=None, help="where to write the curve (default: DATA/eval/validation)")
    ap.add_argument("--min-distance", type=int, nargs="+", default=[1, 2, 3], help="spread distances to try")
    a = ap.parse_args()
    out = a.out or a.data / "eval" / "validation"
    out.mkdir(parents=True, exist_ok=True)
    t = time.time()
    pred = NetworkPredictor(a.data / "models")
    recs = validation_records(a.data / "shards" / "train", pred, log=lambda *_: None)
    print(f"{len(recs)} validation objects, {platform.processor() or platform.machine()}, "
          f"classified in {time.time() - t:.0f} s")
    n_a = pred.rig.n_azimuths
    candidates = []   # (score, -k, strategy == peaks, SelectConfig)
    for d in a.min_distance:
        rows = selection_curve(recs, n_a, list(range(1, 13)), min_distance=d)
        print(f"\nspread min_distance = {d}")
        print("k   " + "  ".join(f"{s:>8s}_cls {s:>8s}_pose" for s in CURVE_STRATEGIES))
        for r in rows:
            print(f"{r['k']:<3d} " + "  ".join(f"{r[f'{s}_class']:12.3f} {r[f'{s}_pose']:13.3f}"
                                              for s in CURVE_STRATEGIES))
        for r in rows[:-1]:
            candidates.append((round(r["spread_class"] + r["spread_pose"], 6), -r["k"], 0, SelectConfig("spread", r["k"], d)))
            if d == a.min_distance[0]:
                candidates.append((round(r["peaks_class"] + r["peaks_pose"], 6), -r["k"], 1, SelectConfig("peaks", r["k"])))
        if d == a.min_distance[0]:
            write_csv(out / "selection_curve.csv", list(rows[0]), [list(r.values()) for r in rows])
            selection_curve_png(rows, out / "selection_curve.png")
    print("\nthe predictor's own selection at its default k (0 = number of peaks):")
    for sel in [SelectConfig("peaks", 0)] + [SelectConfig("spread", 0, d) for d in a.min_distance]:
        pred.selection = sel
        mv, _, per_class = multi_view(recs, pred)
        k = sum(sum(v) for v in per_class.values()) / len(recs)
        print(f"  {sel.strategy:6s} min_distance={sel.min_distance}: class {mv['best']['class_acc']:.3f}, "
              f"pose {mv['best']['pose_acc']:.3f}, mean views {k:.2f}")
        if sel.strategy == "peaks":
            candidates.append((round(mv["best"]["class_acc"] + mv["best"]["pose_acc"], 6), -k, 1, sel))
    score, _, _, win = max(candidates, key=lambda c: c[:3])
    print(f"\nwinner (class + pose = {score:.3f}): strategy {win.strategy}, k {win.k}, "
          f"min_distance {win.min_distance}")


if __name__ == "__main__":
    main()
