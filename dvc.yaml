# The data-versioned DAG. One stage = one script; params sections as in params.yaml.
stages:
  synthesize:
    cmd: python stages/synthesize.py
    deps:
      - stages/synthesize.py
      - pipeline/synthetic.py
      - pipeline/meshio.py
    params:
      - synthetic
    outs:
      - data/synthetic

  prepare:
    cmd: python stages/prepare.py
    deps:
      - stages/prepare.py
      - pipeline/dataset.py
      - pipeline/meshio.py
      - ${dataset.root}
    params:
      - dataset
    outs:
      - data/manifest

  render:
    foreach:
      - train
      - test
    do:
      cmd: python stages/render.py --split ${item}
      deps:
        - stages/render.py
        - data/manifest/${item}.json
        - pipeline/build.py
        - pipeline/dataset.py
        - pipeline/depth.py
        - pipeline/entropy.py
        - pipeline/meshio.py
        - pipeline/normalize.py
        - pipeline/process.py
        - pipeline/render.py
        - pipeline/rig.py
        - pipeline/shards.py
        - pipeline/voxelize.py
      params:
        - voxels
        - views
        - render.renderer
        - render.shard_size
        - render.format
      outs:
        - data/shards/${item}:
            persist: true   # finished shards survive an interrupted run; render resumes

  verify:
    cmd: python stages/verify.py
    deps:
      - stages/verify.py
      - pipeline/verify.py
      - data/shards/train
      - data/shards/test
    metrics:
      - data/metrics/dataset.json:
          cache: false

artifacts:
  shards-train:
    path: data/shards/train
    type: dataset
    desc: MORE training split - voxel grids, 60 depth views and entropy maps per object (schema 1)
  shards-test:
    path: data/shards/test
    type: dataset
    desc: MORE test split - voxel grids, 60 depth views and entropy maps per object (schema 1)
