"""Stage `train_shape`: the shards, the training meshes turned about +Z and the utility labels ->
the shape network (params: train_shape) in OUT."""


from pipeline.config import load_config
from pipeline.core.heap import retain_freed_memory
from pipeline.learn.shape import train_shape
from stages._args import training_parser


def main(argv=None):
    retain_freed_memory()   # freed activations reused, not faulted in anew at every step
    ap = training_parser(__doc__)
    ap.add_argument("--manifest", required=True, help="the training split's input manifest (the meshes to turn)")
    ap.add_argument("--labels", required=True, help="the utility labels (stage utility_labels)")
    ap.add_argument("--turn-cache", required=True, help="folder of the turned voxel grids, by mesh sha256")
    a = ap.parse_args(argv)
    m = train_shape(a.train, a.test, a.manifest, a.labels, a.out, load_config().train_shape, a.turn_cache,
                    checkpoint=a.checkpoint)
    print("train_shape:", m)


if __name__ == "__main__":
    main()
