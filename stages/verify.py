"""Stage `verify`: check both splits' shards; write data/metrics/dataset.json; fail on any problem."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.fileio import write_json  # noqa: E402
from pipeline.verify import summary, verify_split  # noqa: E402

if __name__ == "__main__":
    metrics, failed = {}, False
    for split in ("train", "test"):
        path = Path("data/shards") / split
        problems = verify_split(path, jobs=0)
        for p in problems:
            print(f"{path}: {p}", file=sys.stderr)
        failed |= bool(problems)
        metrics[split] = {**summary(path), "problems": len(problems)}
    Path("data/metrics").mkdir(parents=True, exist_ok=True)
    write_json(Path("data/metrics/dataset.json"), metrics)
    print("verify:", metrics)
    sys.exit(1 if failed else 0)
