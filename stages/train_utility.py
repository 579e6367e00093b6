"""Stage `train_utility`: the utility labels -> the utility 3D CNN (params: train_utility) in OUT."""


from pipeline.config import load_config
from pipeline.core.heap import retain_freed_memory
from pipeline.learn.crossfit import train_utility
from stages._args import training_parser


def main(argv=None):
    retain_freed_memory()   # freed activations reused, not faulted in anew at every step
    ap = training_parser(__doc__, test=False)
    ap.add_argument("--labels", required=True, help="the utility labels (stage utility_labels)")
    a = ap.parse_args(argv)
    m = train_utility(a.train, a.labels, a.out, load_config().train_utility, checkpoint=a.checkpoint)
    print("train_utility:", m)


if __name__ == "__main__":
    main()
