"""Stage `prepare`: the meshes under ROOT (a ModelNet tree, or the rows of dataset.listing) ->
one input manifest per split, OUT/<split>.json."""

import argparse

from pipeline.config import load_config
from pipeline.data.dataset import prepare


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--root", required=True, help="dataset root ROOT/<class>/<split>/<mesh> (params: dataset.root)")
    ap.add_argument("--out", required=True, help="folder for the <split>.json manifests")
    a = ap.parse_args(argv)
    cfg = load_config()
    prepare(a.root, a.out, progress=False, listing=cfg.dataset.listing, up=cfg.dataset.up)


if __name__ == "__main__":
    main()
