"""Stage `verify`: check every split's shards; write the metrics file; fail on any problem."""

import argparse
import sys
from pathlib import Path

from pipeline.core.fileio import write_json
from pipeline.data.verify import summary, verify_split


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("splits", nargs="+", type=Path, help="split folders to check (their name is the split's)")
    ap.add_argument("--metrics", required=True, type=Path, help="where to write the per-split summary (JSON)")
    a = ap.parse_args(argv)
    metrics, failed = {}, False
    for path in a.splits:
        problems = verify_split(path, jobs=0)
        for p in problems:
            print(f"{path}: {p}", file=sys.stderr)
        failed |= bool(problems)
        metrics[path.name] = {**summary(path), "problems": len(problems)}
    a.metrics.parent.mkdir(parents=True, exist_ok=True)
    write_json(a.metrics, metrics)
    print("verify:", metrics)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
