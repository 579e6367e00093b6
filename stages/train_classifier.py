"""Stage `train_classifier` (and `train_fraction@*` and `train_object_fraction@*`, with
--fraction and --subsample): the shards -> the two-head view classifier (params:
train_classifier) in OUT."""

from dataclasses import replace

from pipeline.config import SUBSAMPLES, load_config
from pipeline.core.heap import retain_freed_memory
from pipeline.learn.train import train_classifier
from stages._args import training_parser


def main(argv=None):
    retain_freed_memory()   # freed activations reused, not faulted in anew at every step
    ap = training_parser(__doc__)
    ap.add_argument("--view-cache", required=True, help="folder of decoded training views, shared by the "
                                                        "classifier stages (outside the outputs)")
    ap.add_argument("--fraction", type=float, default=None, help="train on this fraction of the training "
                                                                 "views or objects (instead of "
                                                                 "train_classifier.train_fraction)")
    ap.add_argument("--subsample", choices=SUBSAMPLES, default=None,
                    help="what the fraction keeps: views (the paper's Table 3) or objects (instead of "
                         "train_classifier.subsample)")
    a = ap.parse_args(argv)
    cfg = load_config().train_classifier
    if a.fraction is not None:
        cfg = replace(cfg, train_fraction=a.fraction)
    if a.subsample is not None:
        cfg = replace(cfg, subsample=a.subsample)
    m = train_classifier(a.train, a.test, a.out, cfg, checkpoint=a.checkpoint, cache_dir=a.view_cache)
    print(f"train_classifier ({a.out}):", m)


if __name__ == "__main__":
    main()
