"""Stage `synthesize`: the embedded synthetic dataset (params: synthetic) -> OUT."""

import argparse

from pipeline.config import load_config
from pipeline.data.synthetic import replace_dataset


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", required=True, help="dataset folder to (re)write: OUT/<class>/<split>/*.off")
    a = ap.parse_args(argv)
    p = load_config().synthetic
    paths = replace_dataset(a.out, seed=p.seed, per_split={"train": p.train_per_class, "test": p.test_per_class})
    print(f"synthesize: {len(paths)} meshes in {a.out}")


if __name__ == "__main__":
    main()
