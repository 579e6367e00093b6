"""Stage `train_classifier` (and `train_fraction@*` with --fraction/--out): shards -> data/models/<name>/."""

import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import load_config  # noqa: E402
from pipeline.train import train_classifier  # noqa: E402

if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fraction", type=float, default=None, help="override train_classifier.train_fraction")
    ap.add_argument("--out", default="data/models/classifier")
    args = ap.parse_args()
    cfg = load_config().train_classifier
    if args.fraction is not None:
        cfg = replace(cfg, train_fraction=args.fraction)
    name = Path(args.out).name
    m = train_classifier("data/shards/train", "data/shards/test", args.out, cfg,
                         checkpoint=f"data/checkpoints/{name}.pt", cache_dir="data/cache")
    print(f"train_classifier ({name}):", m)
