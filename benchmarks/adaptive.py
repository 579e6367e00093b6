"""Choose the pose fusion and the stopping thresholds on VALIDATION objects.

The objects every trained model held out for validation (from the train split), as
``benchmarks/view_selection.py`` uses them, so `select.yaw_fusion`, `select.stop_class`
and `select.stop_yaw` are chosen without looking at the test split.

    python benchmarks/adaptive.py [--data data] [--out data/eval/validation]

Prints the pose accuracy of each yaw fusion (vote, sum, product) over the chosen views and
over all views, and picks the best over the chosen views; then, under it, the class and pose
accuracy and mean views of every pair of thresholds (pipeline.learn.view_tables.adaptive_sweep),
and picks the pair of fewest mean views whose class accuracy is within --class-margin of the
all-views vote and whose pose accuracy is within --pose-margin of the fixed-k vote. Writes
adaptive_sweep.csv and adaptive.png there.
"""

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.bench import machine  # noqa: E402
from pipeline.config import load_config  # noqa: E402
from pipeline.core.fileio import write_csv  # noqa: E402
from pipeline.learn.records import validation_records  # noqa: E402
from pipeline.learn.view_tables import adaptive, adaptive_sweep, choose_stop, multi_view, pose_fusions  # noqa: E402
from pipeline.learn.infer import NetworkPredictor  # noqa: E402
from pipeline.learn.plots import adaptive_png  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path("data"), help="DVC data folder (shards/, models/)")
    ap.add_argument("--out", type=Path, default=None, help="where to write the sweep (default: DATA/eval/validation)")
    ap.add_argument("--class-margin", type=float, default=0.003, help="class accuracy below the all-views vote allowed")
    ap.add_argument("--pose-margin", type=float, default=0.01, help="pose accuracy below the fixed-k vote allowed")
    a = ap.parse_args()
    out = a.out or a.data / "eval" / "validation"
    out.mkdir(parents=True, exist_ok=True)
    t = time.time()
    sel = load_config().select
    pred = NetworkPredictor(a.data / "models", selection=replace(sel, stop_class=0.0))
    recs = validation_records(a.data / "shards" / "train", pred, log=lambda *_: None)
    print(f"{len(recs)} validation objects; {machine()}; classified in {time.time() - t:.0f} s; "
          f"select {sel.strategy}, k {sel.k}, vote {sel.vote}")
    fusions = pose_fusions(recs, pred)
    print("\npose accuracy   " + "  ".join(f"{f:>8s}" for f in fusions))
    for where in ("chosen", "all"):
        print(f"{where + ' views':15s} " + "  ".join(f"{fusions[f][where]:8.3f}" for f in fusions))
    fusion = max(fusions, key=lambda f: (fusions[f]["chosen"], fusions[f]["all"], f == "vote"))
    pred.selection = replace(pred.selection, yaw_fusion=fusion)
    table, _, _ = multi_view(recs, pred)
    fixed, every = table["best"], table["all"]
    print(f"-> yaw_fusion: {fusion}; fixed {sel.k} views: class {fixed['class_acc']:.3f} pose {fixed['pose_acc']:.3f}; "
          f"all views: class {every['class_acc']:.3f} pose {every['pose_acc']:.3f}")
    sweep = adaptive_sweep(recs, pred)
    print("\nstop_class stop_yaw  class   pose  mean views")
    for r in sweep:
        print(f"{r['stop_class']:10g} {r['stop_yaw']:8g} {r['class_acc']:6.3f} {r['pose_acc']:6.3f} {r['mean_views']:10.2f}")
    best = choose_stop(sweep, every["class_acc"] - a.class_margin, fixed["pose_acc"] - a.pose_margin)
    chosen = adaptive(recs, pred, replace(pred.selection, stop_class=best["stop_class"], stop_yaw=best["stop_yaw"])) \
        if best else None
    print("\n-> " + (f"stop_class {best['stop_class']:g}, stop_yaw {best['stop_yaw']:g}: class {best['class_acc']:.3f}, "
                     f"pose {best['pose_acc']:.3f}, {best['mean_views']:.2f} views per object"
                     if best else "no thresholds reach both targets"))
    if chosen:
        print("per class (class, pose, mean views): " + "; ".join(
            f"{c} {s['class_acc']:.2f} {s['pose_acc']:.2f} {s['mean_views']:.1f}" for c, s in chosen["per_class"].items()))
    write_csv(out / "adaptive_sweep.csv", list(sweep[0]), [list(r.values()) for r in sweep])
    adaptive_png(sweep, out / "adaptive.png", "validation objects", chosen=chosen, all_views=every)
    (out / "adaptive_choice.json").write_text(json.dumps({"fusions": fusions, "yaw_fusion": fusion, "fixed": fixed,
                                                          "all": every, "chosen": chosen}, indent=2) + "\n")


if __name__ == "__main__":
    main()
