"""Stage `prepare`: the meshes under ROOT -> one input manifest per split, OUT/<split>.json."""

import argparse

from pipeline.data.dataset import prepare


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--root", required=True, help="dataset root ROOT/<class>/<split>/<mesh> (params: dataset.root)")
    ap.add_argument("--out", required=True, help="folder for the <split>.json manifests")
    a = ap.parse_args(argv)
    prepare(a.root, a.out, progress=False)


if __name__ == "__main__":
    main()
