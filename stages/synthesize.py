"""Stage `synthesize`: write the embedded synthetic dataset to data/synthetic."""

import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.params import load_params  # noqa: E402
from pipeline.synthetic import write_dataset  # noqa: E402

OUT = Path("data/synthetic")

if __name__ == "__main__":
    p = load_params().get("synthetic", {})
    tmp = OUT.with_name(".synthetic.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    paths = write_dataset(tmp, seed=int(p.get("seed", 0)),
                          per_split={"train": int(p.get("train_per_class", 8)), "test": int(p.get("test_per_class", 4))})
    shutil.rmtree(OUT, ignore_errors=True)
    tmp.rename(OUT)
    print(f"synthesize: {len(paths)} meshes in {OUT}")
