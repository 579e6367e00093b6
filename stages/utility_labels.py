"""Stage `utility_labels`: out-of-sample view utilities of the training objects (params:
utility_labels, and train_classifier for the fold classifiers) -> OUT/labels.parquet."""

import argparse

from pipeline.config import load_config
from pipeline.core.heap import retain_freed_memory
from pipeline.learn.crossfit import utility_labels


def main(argv=None):
    retain_freed_memory()   # freed activations reused, not faulted in anew at every step
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--train", required=True, help="training split's shard folder")
    ap.add_argument("--out", required=True, help="folder: labels.parquet, folds.json, metrics.json")
    ap.add_argument("--checkpoints", required=True, help="folder of the fold classifiers' checkpoints "
                                                         "(outside the outputs)")
    ap.add_argument("--view-cache", required=True, help="folder of decoded training views (as train_classifier)")
    a = ap.parse_args(argv)
    cfg = load_config()
    m = utility_labels(a.train, a.out, cfg.train_classifier, cfg.utility_labels, checkpoints=a.checkpoints,
                       cache_dir=a.view_cache)
    print("utility_labels:", m)


if __name__ == "__main__":
    main()
