"""Stage `render@<split>`: a split's input manifest -> its shards and manifest.json in OUT."""

import argparse

from pipeline.config import load_config
from pipeline.data.build import build_split, build_summary
from pipeline.data.dataset import read_prepared
from pipeline.data.fingerprint import system_versions


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--manifest", required=True, help="the split's input manifest (stage prepare)")
    ap.add_argument("--out", required=True, help="the split's shard folder")
    ap.add_argument("--object-cache", default=None, help="folder of objects rendered before, by content "
                                                         "(outside the outputs): only new meshes are rendered")
    a = ap.parse_args(argv)
    cfg = load_config()
    m = build_split(read_prepared(a.manifest), a.out, cfg.data, cfg.render, progress=False, log=print,
                    object_cache=a.object_cache)
    print("render:", build_summary(m, a.out))
    # provenance of this machine, not of the shards (their bytes do not depend on it)
    print("render: made with", ", ".join(f"{k} {v}" for k, v in system_versions(cfg.render.renderer).items()))


if __name__ == "__main__":
    main()
