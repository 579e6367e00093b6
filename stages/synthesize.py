"""Stage `synthesize`: write the embedded synthetic dataset to data/synthetic."""

import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import load_config  # noqa: E402
from pipeline.synthetic import write_dataset  # noqa: E402

OUT = Path("data/synthetic")

if __name__ == "__main__":
    p = load_config().synthetic
    tmp = OUT.with_name(".synthetic.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    paths = write_dataset(tmp, seed=p.seed, per_split={"train": p.train_per_class, "test": p.test_per_class})
    shutil.rmtree(OUT, ignore_errors=True)
    tmp.rename(OUT)
    print(f"synthesize: {len(paths)} meshes in {OUT}")
