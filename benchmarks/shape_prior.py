"""Choose the shape prior's weights and the stopping thresholds under it on VALIDATION objects.

The objects every trained model held out for validation (from the train split), as
``benchmarks/adaptive.py`` uses them, so `select.shape_class`, `select.shape_yaw`,
`select.stop_class` and `select.stop_yaw` are chosen without looking at the test split.

    python benchmarks/shape_prior.py [--data data] [--out data/eval/validation]

Prints the shape network alone, the views alone and, for each pair of weights, the fused
class and pose over all views and over the chosen views; picks the pair of highest class +
pose accuracy over the chosen views (ties: all views, then smaller weights); then, under it,
every pair of stopping thresholds (pipeline.learn.evaluate.adaptive_sweep), and picks the one
of fewest mean views whose class accuracy is within --class-margin of the best all-views vote
(views alone or fused) and whose pose accuracy is within --pose-margin of the fused all-views
pose, for each select.half_turn_iou of HALF_TURN (the one of fewest views wins). Writes
shape_prior.json there.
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
from pipeline.learn.evaluate import (adaptive, adaptive_sweep, choose_stop, shape_tables,  # noqa: E402
                                     validation_records)
from pipeline.learn.infer import NetworkPredictor  # noqa: E402

WEIGHTS = (0.0, 0.25, 0.5, 1.0, 2.0)
HALF_TURN = (0.0, 0.8, 0.9, 0.95)   # select.half_turn_iou tried (0: never)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path("data"), help="DVC data folder (shards/, models/)")
    ap.add_argument("--models", type=Path, default=None, help="models folder (default: DATA/models)")
    ap.add_argument("--out", type=Path, default=None, help="where to write the choice (default: DATA/eval/validation)")
    ap.add_argument("--class-margin", type=float, default=0.003,
                    help="class accuracy below the best all-views vote allowed")
    ap.add_argument("--pose-margin", type=float, default=0.01,
                    help="pose accuracy below the fused all-views pose allowed")
    a = ap.parse_args()
    out = a.out or a.data / "eval" / "validation"
    out.mkdir(parents=True, exist_ok=True)
    t = time.time()
    sel = replace(load_config().select, stop_class=0.0, shape_class=0.0, shape_yaw=0.0)
    pred = NetworkPredictor(a.models or a.data / "models", selection=sel)
    if pred.shape_model is None:
        sys.exit("no shape network: run the train_shape stage first")
    recs = validation_records(a.data / "shards" / "train", pred, log=lambda *_: None)
    print(f"{len(recs)} validation objects; {machine()}; classified in {time.time() - t:.0f} s; "
          f"select {sel.strategy}, k {sel.k}, vote {sel.vote}, yaw_fusion {sel.yaw_fusion}")
    rows = []
    print("\nw_class w_yaw | all: class  pose | chosen: class  pose")
    for wc in WEIGHTS:
        for wy in WEIGHTS:
            pred.selection = replace(sel, shape_class=wc, shape_yaw=wy)
            tab, _ = shape_tables(recs, pred)   # (0, 0): the views alone
            key = "fused" if wc or wy else "views"
            r = {"shape_class": wc, "shape_yaw": wy, "all": tab[f"{key}_all"], "chosen": tab[f"{key}_chosen"]}
            for where in ("all", "chosen"):
                r[where] = {k: r[where][k] for k in ("class_acc", "pose_acc")}
            rows.append(r)
            print(f"{wc:7g} {wy:5g} | {r['all']['class_acc']:10.3f} {r['all']['pose_acc']:5.3f} | "
                  f"{r['chosen']['class_acc']:13.3f} {r['chosen']['pose_acc']:5.3f}")
    alone = tab["shape"]
    print(f"\nshape network alone: class {alone['class_acc']:.3f}, pose {alone['pose_acc']:.3f}; per class: " +
          "; ".join(f"{c} {s['class_acc']:.2f} {s['pose_acc']:.2f}" for c, s in alone["per_class"].items()))
    print("maps: " + json.dumps(tab["maps"]))
    best = max(rows, key=lambda r: (r["chosen"]["class_acc"] + r["chosen"]["pose_acc"],
                                    r["all"]["class_acc"] + r["all"]["pose_acc"], -r["shape_class"] - r["shape_yaw"]))
    print(f"-> shape_class {best['shape_class']:g}, shape_yaw {best['shape_yaw']:g}")
    views_all = next(r for r in rows if not r["shape_class"] and not r["shape_yaw"])["all"]
    class_target = max(views_all["class_acc"], best["all"]["class_acc"]) - a.class_margin
    pose_target = best["all"]["pose_acc"] - a.pose_margin
    print(f"\ntargets: class {class_target:.3f}, pose {pose_target:.3f}")
    print("half_turn_iou stop_class stop_yaw  class   pose  mean views")
    stops = []
    for h in HALF_TURN:
        pred.selection = replace(sel, shape_class=best["shape_class"], shape_yaw=best["shape_yaw"], half_turn_iou=h)
        sweep = adaptive_sweep(recs, pred)
        for r in sweep:
            print(f"{h:13g} {r['stop_class']:10g} {r['stop_yaw']:8g} {r['class_acc']:6.3f} {r['pose_acc']:6.3f} "
                  f"{r['mean_views']:10.2f}")
        stop = choose_stop(sweep, class_target, pose_target)
        if stop:
            stops.append({**stop, "half_turn_iou": h})
    stop = min(stops, key=lambda r: (r["mean_views"], -r["class_acc"], -r["pose_acc"], r["half_turn_iou"])) \
        if stops else None
    chosen = None
    if stop:
        pred.selection = replace(sel, shape_class=best["shape_class"], shape_yaw=best["shape_yaw"],
                                 half_turn_iou=stop["half_turn_iou"], stop_class=stop["stop_class"],
                                 stop_yaw=stop["stop_yaw"])
        chosen = adaptive(recs, pred)
    print("\n-> " + (f"half_turn_iou {stop['half_turn_iou']:g}, stop_class {stop['stop_class']:g}, stop_yaw "
                     f"{stop['stop_yaw']:g}: class {stop['class_acc']:.3f}, pose {stop['pose_acc']:.3f}, "
                     f"{stop['mean_views']:.2f} views per object" if stop else "no thresholds reach both targets"))
    if chosen:
        print("per class (class, pose, mean views): " + "; ".join(
            f"{c} {s['class_acc']:.2f} {s['pose_acc']:.2f} {s['mean_views']:.1f}"
            for c, s in chosen["per_class"].items()))
    (out / "shape_prior.json").write_text(json.dumps({"weights": rows, "chosen_weights": best, "shape_alone": alone,
                                                      "maps": tab["maps"], "stops": stops, "stop": stop,
                                                      "adaptive": chosen},
                                                     indent=2) + "\n")


if __name__ == "__main__":
    main()
