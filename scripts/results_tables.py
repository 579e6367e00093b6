"""The results page's tables, in Markdown, from one run's files (so every figure on the page is
that run's, printed the same way each time).

    python scripts/results_tables.py docs/modelnet10          # a copy of a run's data/ files
    python scripts/results_tables.py data                     # the workspace after a run

RUN holds ``eval/metrics.json``, ``models/classifier/metrics.json``, ``models/shape/metrics.json``
and ``experiment-times.json``, and ``table3/metrics.json`` where Table 3 ran.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

#: the paper's figures (MobileNetV2 with ImageNet weights, on a GPU): single view, chosen views
PAPER = {"single": (0.983, 0.871), "chosen": (0.913, 0.937),
         "table3": {"0.3333": 0.971, "0.1": 0.970, "0.05": 0.950}}


def load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def minutes(s: float) -> str:
    return f"{int(s // 60)} min {int(round(s % 60)):02d} s"


def headline(ev: dict, times: dict | None) -> str:
    """Class, pose and views per object of each way of reading the test objects."""
    mv, sh = ev["multi_view"], ev["shape"]
    rows = [("single view", ev["single_view"]["class_acc"], f"{ev['single_view']['view_acc']:.3f} (viewpoint of 60)",
             "1", f"{PAPER['single'][0]} / {PAPER['single'][1]}"),
            ("the shape network alone (the voxels, before any view)", sh["shape"]["class_acc"],
             f"{sh['shape']['pose_acc']:.3f}", "0", ""),
            ("**adaptive views with the shape prior (the default)**", mv["adaptive"]["class_acc"],
             f"**{mv['adaptive']['pose_acc']:.3f}**", f"**{mv['adaptive']['mean_views']:.2f}**", ""),
            ("adaptive views, the views alone (the same thresholds)", sh["views_adaptive"]["class_acc"],
             f"{sh['views_adaptive']['pose_acc']:.3f}", f"{sh['views_adaptive']['mean_views']:.2f}", ""),
            ("12 views chosen by their predicted utility, the views alone", mv["best"]["class_acc"],
             f"{mv['best']['pose_acc']:.3f}", "12", f"{PAPER['chosen'][0]} / {PAPER['chosen'][1]}"),
            ("the same 12 views with the shape prior", sh["fused_chosen"]["class_acc"],
             f"{sh['fused_chosen']['pose_acc']:.3f}", "12", ""),
            ("12 random views", mv["random_k"]["class_acc"], f"{mv['random_k']['pose_acc']:.3f}", "12", ""),
            ("all 60 views", mv["all"]["class_acc"], f"{mv['all']['pose_acc']:.3f}", "60", "")]
    out = ["| | class | pose (yaw) | views per object | paper: class / pose |", "|---|---|---|---|---|"]
    out += [f"| {name} | {f'**{c:.3f}**' if name.startswith('**') else f'{c:.3f}'} | {p} | {v} | {paper} |"
            for name, c, p, v, paper in rows]
    if times:
        out.append(f"\nThe whole command: **{minutes(times['total_s'])}** on {times['machine']} "
                   f"({times['profile_cpu']} profile); `evaluate` {minutes(times['stages'].get('evaluate', 0))}.")
    return "\n".join(out)


def per_class(ev: dict) -> str:
    sh, mv = ev["shape"], ev["multi_view"]
    cols = [("shape alone", sh["shape"]), ("views, all 60", sh["views_all"]), ("views, 12 chosen", sh["views_chosen"]),
            ("fused, 12 chosen", sh["fused_chosen"]), ("adaptive, fused (views)", mv["adaptive"])]
    out = ["| class | " + " | ".join(c for c, _ in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for name in sorted(mv["adaptive"]["per_class"]):
        cells = []
        for label, t in cols:
            r = t["per_class"][name]
            cell = f"{r['class_acc']:.2f} / {r['pose_acc']:.2f}"
            cells.append(cell + (f" ({r['mean_views']:.1f})" if "mean_views" in r else ""))
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def other_experiments(ev: dict) -> str:
    rot, cont, noise = ev["rotated"], ev["continuous_yaw"], ev["noise"]
    fus, um = ev["pose_fusions"], ev["utility_model"]
    return "\n".join([
        f"- turned by the profile's rig steps, end to end from the mesh: class {rot['class_acc']:.3f}, "
        f"pose {rot['pose_acc']:.3f}, {rot['mean_views']:.2f} views per mesh;",
        f"- {cont['turns']} random turns: class {cont['class_acc']:.3f}, median yaw error "
        f"{cont['median_yaw_error_deg']:.1f}°, within 15° {cont['within_15']:.3f}, within 30° {cont['within_30']:.3f};",
        "- vertex noise (class): " + ", ".join(f"σ {s} {a:.3f}" for s, a in noise.items()) + ";",
        "- the pose of 12 chosen · all 60 views by yaw fusion: " + "; ".join(
            f"{k} {v['chosen']:.3f} · {v['all']:.3f}" for k, v in fus.items()) + ";",
        f"- the utility model on the test objects: MAE {um['model']['mae']:.3f}, rank correlation "
        f"{um['model']['rank_corr']:.3f} (the training objects' mean map: {um['mean_map']['mae']:.3f}, "
        f"{um['mean_map']['rank_corr']:.3f}); {ev['symmetric_objects']} of {ev['objects']} test objects symmetric "
        f"under some turn."])


def best_row(history: Path, epoch: int) -> dict:
    """The row of ``epoch`` in a training's history.csv ({} if absent)."""
    import csv

    if not history.is_file():
        return {}
    return next((r for r in csv.DictReader(history.open()) if int(r["epoch"]) == int(epoch)), {})


def models(run: Path) -> str:
    cls = load(run / "models/classifier/metrics.json") or {}
    ent = load(run / "models/entropy/metrics.json") or {}
    shp = load(run / "models/shape/metrics.json") or {}
    parts = []
    if cls:
        best = best_row(run / "models/classifier/history.csv", cls["best_epoch"])
        parts.append(f"classifier: best epoch {cls['best_epoch']} of {cls['epochs']}, validation class "
                     f"{float(best.get('val_class_acc', 'nan')):.3f}, viewpoint {float(best.get('val_view_acc', 'nan')):.3f}; "
                     f"test ({cls['test_views']} drawn views) class {cls['test_class_acc']:.3f}, viewpoint "
                     f"{cls['test_view_acc']:.3f}")
    if ent:
        parts.append(f"entropy model: test MAE {ent.get('test_mae', float('nan')):.3f} bits")
    if shp:
        parts.append(f"shape network: validation class {shp['val_class_acc']:.3f}, yaw step {shp['val_yaw_acc']:.3f}; "
                     f"test class {shp['test_class_acc']:.3f}, yaw step {shp['test_yaw_acc']:.3f} (the exact step), "
                     f"entropy MAE {shp['test_entropy_mae']:.3f}")
    return "; ".join(parts) + "."


def stage_times(times: dict) -> str:
    out = ["| stage | wall time | inside it |", "|---|---|---|"]
    for stage, s in times["stages"].items():
        phases = (times.get("phases") or {}).get(stage, {})
        inside = ", ".join(f"{k} {v:g} s" for k, v in phases.items())
        out.append(f"| {stage} | {minutes(s)} | {inside} |")
    out.append(f"| **the whole command** | **{minutes(times['total_s'])}** | |")
    return "\n".join(out)


def table3(t3: dict) -> str:
    out = ["| training data | by views: class / viewpoint | by objects: class / viewpoint | paper (by views): class |",
           "|---|---|---|---|"]
    for f in t3["train_fraction"]:
        v, o = t3["train_fraction"][f], t3["train_fraction_objects"].get(f, {})
        name = "all" if f == "1" else f"1/{round(1 / float(f))}"
        obj = f"{o['class_acc']:.3f} / {o['view_acc']:.3f}" if o else ""
        out.append(f"| {name} | {v['class_acc']:.3f} / {v['view_acc']:.3f} | {obj} | "
                   f"{PAPER['table3'].get(f, PAPER['single'][0])} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a run's data/ folder (or a copy of its files)")
    a = ap.parse_args(argv)
    ev, times = load(a.run / "eval/metrics.json"), load(a.run / "experiment-times.json")
    if ev is None:
        raise SystemExit(f"{a.run / 'eval/metrics.json'}: not found")
    print("## Headline\n\n" + headline(ev, times))
    print("\n## Per class (class / pose, mean views)\n\n" + per_class(ev))
    print("\n## Other experiments\n\n" + other_experiments(ev))
    print("\n## Models\n\n" + models(a.run))
    if times:
        print("\n## Stage times\n\n" + stage_times(times))
    t3 = load(a.run / "table3/metrics.json")
    print("\n## Table 3\n\n" + (table3(t3) if t3 and t3.get("ran") else "not run"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
