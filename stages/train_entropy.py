"""Stage `train_entropy`: the shards -> the entropy 3D CNN (params: train_entropy) in OUT."""


from pipeline.config import load_config
from pipeline.core.heap import retain_freed_memory
from pipeline.learn.train import train_entropy
from stages._args import training_parser


def main(argv=None):
    retain_freed_memory()   # freed activations reused, not faulted in anew at every step
    ap = training_parser(__doc__)
    a = ap.parse_args(argv)
    m = train_entropy(a.train, a.test, a.out, load_config().train_entropy, checkpoint=a.checkpoint)
    print("train_entropy:", m)


if __name__ == "__main__":
    main()
