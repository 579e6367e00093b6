"""Stage `card`: OUT/README.md, the dataset card of the finished splits under OUT."""

import argparse

from pipeline.data.card import write_root_card


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out", help="the dataset folder (with <split>/ folders)")
    a = ap.parse_args(argv)
    print(f"card: {write_root_card(a.out)}")


if __name__ == "__main__":
    main()
