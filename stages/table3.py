"""Stage `table3`: Table 3 of the paper (single-view accuracy against the fraction of the training
views, and of the training objects) from the classifiers' metrics -> OUT/metrics.json, the CSVs, a chart."""

import argparse
from pathlib import Path

from pipeline.config import load_config
from pipeline.learn.table3 import table3


def fraction_model(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=FOLDER")
    return name, Path(path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--full", required=True, help="the full classifier's folder (fraction 1)")
    ap.add_argument("--fraction-model", type=fraction_model, action="append", default=[], metavar="NAME=FOLDER",
                    help="a classifier trained on the fraction fractions.NAME of the training views")
    ap.add_argument("--object-fraction-model", type=fraction_model, action="append", default=[],
                    metavar="NAME=FOLDER", help="a classifier trained on the fraction fractions.NAME of the "
                                                "training objects")
    ap.add_argument("--out", required=True, help="folder for metrics.json, the CSVs and table3.png")
    a = ap.parse_args(argv)
    fractions = load_config().fractions
    given = {kind: {fractions[name]: path for name, path in models}
             for kind, models in (("views", a.fraction_model), ("objects", a.object_fraction_model))}
    m = table3(a.full, given, a.out)
    print("table3:", {k: v for k, v in m.items() if k != "ran"})


if __name__ == "__main__":
    main()
