"""The shape network's maps in place of the entropy and utility networks, on the test split.

The lever of the budget that the DAG does not pull: ``NetworkPredictor`` reads the entropy
and utility maps off the shape network's heads when ``MODELS/entropy`` and
``MODELS/utility`` are absent. This runs ``evaluate``'s view tables (no turned or noisy
meshes) twice on the same trained models: with the two networks, and with their folders
left out, and prints the figures side by side with the time each took.

    python benchmarks/shape_maps.py --data data [--out data/eval/shape-maps]

``--data``: a finished run's ``data/`` (shards, manifest, models); ``select`` from params.yaml.
"""

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.bench import machine  # noqa: E402
from pipeline.config import EvalConfig, load_config  # noqa: E402
from pipeline.learn.evaluate import evaluate  # noqa: E402

ROWS = (("views_all", "all 60 views"), ("views_chosen", "12 chosen, views alone"),
        ("fused_chosen", "12 chosen, with the prior"), ("fused_adaptive", "adaptive, with the prior"))


def figures(m: dict) -> dict:
    sh = m["shape"]
    out = {name: (sh[key]["class_acc"], sh[key]["pose_acc"], sh[key].get("mean_views")) for key, name in ROWS}
    out["maps"] = sh["maps"]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path("data"))
    ap.add_argument("--out", type=Path, default=Path("data/eval/shape-maps"))
    a = ap.parse_args()
    print(machine())
    cfg = EvalConfig(rotations=[], continuous_turns=0, noise=[], random_baseline=False)
    sel = load_config().select
    models = a.data / "models"
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        only = Path(tmp) / "models"
        only.mkdir()
        for name in ("classifier", "shape"):
            (only / name).symlink_to((models / name).resolve())
        for label, folder in (("own networks", models), ("shape heads", only)):
            t = time.perf_counter()
            m = evaluate(a.data / "shards/test", a.data / "manifest/test.json", folder, a.out / label.replace(" ", "-"),
                         cfg, selection=sel, log=lambda *_: None)
            results[label] = {"seconds": round(time.perf_counter() - t, 1), **figures(m)}
            print(f"{label}: {results[label]['seconds']} s")
    for key, name in ROWS:
        print(f"{name:28s}" + "  ".join(
            f"{label}: class {r[name][0]:.3f} pose {r[name][1]:.3f}" + (f" views {r[name][2]:.2f}" if r[name][2] else "")
            for label, r in results.items()))
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "shape_maps.json").write_text(json.dumps({"machine": machine(), **results}, indent=2) + "\n")


if __name__ == "__main__":
    main()
