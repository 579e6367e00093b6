"""Stage `train_entropy`: the shards -> the entropy 3D CNN (params: train_entropy) in OUT."""

import argparse

from pipeline.config import load_config
from pipeline.learn.train import train_entropy


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--train", required=True, help="training split's shard folder")
    ap.add_argument("--test", required=True, help="test split's shard folder (the test metrics)")
    ap.add_argument("--out", required=True, help="model folder: model.pt, card.json, metrics.json, history.csv")
    ap.add_argument("--checkpoint", required=True, help="resumable checkpoint file (outside the outputs)")
    a = ap.parse_args(argv)
    m = train_entropy(a.train, a.test, a.out, load_config().train_entropy, checkpoint=a.checkpoint)
    print("train_entropy:", m)


if __name__ == "__main__":
    main()
