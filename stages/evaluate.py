"""Stage `evaluate`: the paper's experiments on the test split (params: evaluate, select) ->
OUT/metrics.json, the CSVs and the charts."""

import argparse
from pathlib import Path

from pipeline.config import load_config
from pipeline.core.heap import retain_freed_memory
from pipeline.learn.evaluate import evaluate


def fraction_model(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=FOLDER")
    return name, Path(path)


def main(argv=None):
    retain_freed_memory()   # freed activations reused, not faulted in anew at every step
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--test", required=True, help="test split's shard folder")
    ap.add_argument("--manifest", required=True, help="test split's input manifest (the meshes to turn and noise)")
    ap.add_argument("--models", required=True, help="folder of the entropy/, classifier/ and utility/ models")
    ap.add_argument("--fraction-model", type=fraction_model, action="append", default=[], metavar="NAME=FOLDER",
                    help="a classifier trained on the fraction fractions.NAME of the training views (Table 3)")
    ap.add_argument("--object-fraction-model", type=fraction_model, action="append", default=[],
                    metavar="NAME=FOLDER", help="a classifier trained on the fraction fractions.NAME of the "
                                                "training objects")
    ap.add_argument("--out", required=True, help="folder for metrics.json, the CSVs and the charts")
    a = ap.parse_args(argv)
    cfg = load_config()
    fractions = {kind: {cfg.fractions[name]: path for name, path in given}
                 for kind, given in (("views", a.fraction_model), ("objects", a.object_fraction_model))}
    m = evaluate(a.test, a.manifest, a.models, a.out, cfg.evaluate, fraction_models=fractions, selection=cfg.select)
    print("evaluate:", {k: m[k] for k in ("single_view", "multi_view", "rotated", "continuous_yaw")})


if __name__ == "__main__":
    main()
