"""Stage `train_utility`: the utility labels -> the utility 3D CNN (params: train_utility) in OUT."""

import argparse

from pipeline.config import load_config
from pipeline.learn.crossfit import train_utility


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--train", required=True, help="training split's shard folder")
    ap.add_argument("--labels", required=True, help="the utility labels (stage utility_labels)")
    ap.add_argument("--out", required=True, help="model folder: model.pt, card.json, metrics.json, history.csv")
    ap.add_argument("--checkpoint", required=True, help="resumable checkpoint file (outside the outputs)")
    a = ap.parse_args(argv)
    m = train_utility(a.train, a.labels, a.out, load_config().train_utility, checkpoint=a.checkpoint)
    print("train_utility:", m)


if __name__ == "__main__":
    main()
