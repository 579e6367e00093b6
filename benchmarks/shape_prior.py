"""Choose the shape prior's weights and the stopping rule under it on VALIDATION objects.

The objects every trained model held out for validation (from the train split), as
``benchmarks/adaptive.py`` uses them, so `select.shape_class`, `select.shape_yaw`,
`select.half_turn_iou`, `select.stop_class` and `select.stop_yaw` are chosen without
looking at the test split.

    python benchmarks/shape_prior.py [--data data] [--out data/eval/validation] [--reuse]

Prints the shape network alone, the views alone and, for each pair of weights (WEIGHTS x
WEIGHTS), the fused class and pose over all views and over the chosen views. Then, for each
pair and each `half_turn_iou` of HALF_TURN, the stopping thresholds of fewest mean views
(pipeline.learn.view_tables.adaptive_sweep) whose class accuracy is within --class-margin of
the best all-views class (views alone or fused, any weights) and whose pose accuracy is
within --pose-margin of the best all-views pose; the setting of fewest mean views of all
wins (ties: higher accuracy, smaller weights). Writes shape_prior.json there.
"""

import argparse
import json
import pickle
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.bench import machine  # noqa: E402
from pipeline.config import load_config  # noqa: E402
from pipeline.learn.records import validation_records  # noqa: E402
from pipeline.learn.view_tables import adaptive, adaptive_sweep, choose_stop, shape_tables  # noqa: E402
from pipeline.learn.infer import NetworkPredictor  # noqa: E402

WEIGHTS = (0.0, 1.0, 2.0, 4.0)
HALF_TURN = (0.0, 0.9)   # select.half_turn_iou tried (0: never)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path("data"), help="DVC data folder (shards/, models/)")
    ap.add_argument("--models", type=Path, default=None, help="models folder (default: DATA/models)")
    ap.add_argument("--out", type=Path, default=None, help="where to write the choice (default: DATA/eval/validation)")
    ap.add_argument("--class-margin", type=float, default=0.003,
                    help="class accuracy below the best all-views vote allowed")
    ap.add_argument("--pose-margin", type=float, default=0.01,
                    help="pose accuracy below the best all-views pose allowed")
    ap.add_argument("--reuse", action="store_true", help="reuse OUT/records.pkl (the classified validation objects)")
    a = ap.parse_args()
    out = a.out or a.data / "eval" / "validation"
    out.mkdir(parents=True, exist_ok=True)
    t = time.time()
    sel = replace(load_config().select, stop_class=0.0, shape_class=0.0, shape_yaw=0.0, half_turn_iou=0.0)
    pred = NetworkPredictor(a.models or a.data / "models", selection=sel)
    if pred.shape_model is None:
        sys.exit("no shape network: run the train_shape stage first")
    cache = out / "records.pkl"
    if a.reuse and cache.is_file():
        recs = pickle.loads(cache.read_bytes())
    else:
        recs = validation_records(a.data / "shards" / "train", pred, log=lambda *_: None)
        cache.write_bytes(pickle.dumps(recs))
    print(f"{len(recs)} validation objects; {machine()}; classified in {time.time() - t:.0f} s; "
          f"select {sel.strategy}, k {sel.k}, vote {sel.vote}, yaw_fusion {sel.yaw_fusion}")
    rows = []
    print("\nw_class w_yaw | all: class  pose | chosen: class  pose")
    for wc in WEIGHTS:
        for wy in WEIGHTS:
            pred.selection = replace(sel, shape_class=wc, shape_yaw=wy)
            tab, _ = shape_tables(recs, pred)   # (0, 0): the views alone
            key = "fused" if wc or wy else "views"
            r = {"shape_class": wc, "shape_yaw": wy}
            for where in ("all", "chosen"):
                r[where] = {k: tab[f"{key}_{where}"][k] for k in ("class_acc", "pose_acc")}
            rows.append(r)
            print(f"{wc:7g} {wy:5g} | {r['all']['class_acc']:10.3f} {r['all']['pose_acc']:5.3f} | "
                  f"{r['chosen']['class_acc']:13.3f} {r['chosen']['pose_acc']:5.3f}")
    alone = tab["shape"]
    print(f"\nshape network alone: class {alone['class_acc']:.3f}, pose {alone['pose_acc']:.3f}; per class: " +
          "; ".join(f"{c} {s['class_acc']:.2f} {s['pose_acc']:.2f}" for c, s in alone["per_class"].items()))
    print("maps: " + json.dumps(tab["maps"]))
    views = rows[0]["all"]
    class_target = max(views["class_acc"], max(r["all"]["class_acc"] for r in rows)) - a.class_margin
    pose_target = max(views["pose_acc"], max(r["all"]["pose_acc"] for r in rows)) - a.pose_margin
    print(f"\nadaptive views, targets: class {class_target:.3f}, pose {pose_target:.3f}")
    print("w_class w_yaw half_turn_iou -> stop_class stop_yaw  class   pose  mean views")
    stops, sweeps = [], []
    for r in rows:
        for h in HALF_TURN if r["shape_class"] or r["shape_yaw"] else (0.0,):
            pred.selection = replace(sel, shape_class=r["shape_class"], shape_yaw=r["shape_yaw"], half_turn_iou=h)
            sweep = adaptive_sweep(recs, pred)
            sweeps.append({"shape_class": r["shape_class"], "shape_yaw": r["shape_yaw"], "half_turn_iou": h,
                           "sweep": sweep})
            stop = choose_stop(sweep, class_target, pose_target)
            if stop:
                stops.append({**stop, "shape_class": r["shape_class"], "shape_yaw": r["shape_yaw"],
                              "half_turn_iou": h})
                print(f"{r['shape_class']:7g} {r['shape_yaw']:5g} {h:13g} -> {stop['stop_class']:10g} "
                      f"{stop['stop_yaw']:8g} {stop['class_acc']:6.3f} {stop['pose_acc']:6.3f} "
                      f"{stop['mean_views']:10.2f}")
    stop = min(stops, key=lambda r: (r["mean_views"], -r["class_acc"], -r["pose_acc"],
                                     r["shape_class"] + r["shape_yaw"], r["half_turn_iou"])) if stops else None
    chosen = None
    if stop:
        pred.selection = replace(sel, **{k: stop[k] for k in ("shape_class", "shape_yaw", "half_turn_iou", "stop_class",
                                                              "stop_yaw")})
        chosen = adaptive(recs, pred)
        fixed = shape_tables(recs, pred)[0]
        print(f"\n-> shape_class {stop['shape_class']:g}, shape_yaw {stop['shape_yaw']:g}, half_turn_iou "
              f"{stop['half_turn_iou']:g}, stop_class {stop['stop_class']:g}, stop_yaw {stop['stop_yaw']:g}: class "
              f"{stop['class_acc']:.3f}, pose {stop['pose_acc']:.3f}, {stop['mean_views']:.2f} views per object; "
              f"the {sel.k} chosen views fused: class {fixed['fused_chosen']['class_acc']:.3f}, pose "
              f"{fixed['fused_chosen']['pose_acc']:.3f}")
        print("per class (class, pose, mean views): " + "; ".join(
            f"{c} {s['class_acc']:.2f} {s['pose_acc']:.2f} {s['mean_views']:.1f}"
            for c, s in chosen["per_class"].items()))
    else:
        print("\n-> no weights and thresholds reach both targets")
    (out / "shape_prior.json").write_text(json.dumps({"weights": rows, "shape_alone": alone, "maps": tab["maps"],
                                                      "targets": {"class": class_target, "pose": pose_target},
                                                      "stops": stops, "stop": stop, "adaptive": chosen,
                                                      "sweeps": sweeps},
                                                     indent=2) + "\n")


if __name__ == "__main__":
    main()
