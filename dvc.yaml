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

  train_entropy:
    cmd: python stages/train_entropy.py
    deps:
      - stages/train_entropy.py
      - pipeline/models.py
      - pipeline/train.py
      - data/shards/train
      - data/shards/test
    params:
      - train_entropy
    outs:
      - data/models/entropy/model.pt
      - data/models/entropy/card.json:
          cache: false
    metrics:
      - data/models/entropy/metrics.json:
          cache: false
    plots:
      - data/models/entropy/history.csv:
          cache: false

  train_classifier:
    cmd: python stages/train_classifier.py
    deps:
      - stages/train_classifier.py
      - pipeline/models.py
      - pipeline/train.py
      - data/shards/train
      - data/shards/test
    params:
      - train_classifier
    outs:
      - data/models/classifier/model.pt
      - data/models/classifier/card.json:
          cache: false
    metrics:
      - data/models/classifier/metrics.json:
          cache: false
    plots:
      - data/models/classifier/history.csv:
          cache: false
      - data/models/classifier/confusion.csv:
          cache: false

plots:
  - entropy learning curve:
      x: epoch
      y:
        data/models/entropy/history.csv: [train_mae, val_mae]
  - classifier learning curve:
      x: epoch
      y:
        data/models/classifier/history.csv: [train_loss, val_loss]
  - classifier confusion matrix:
      template: confusion
      x: predicted
      y:
        data/models/classifier/confusion.csv: actual

artifacts:
  shards-train:
    path: data/shards/train
    type: dataset
    desc: MORE training split - voxel grids, 60 depth views and entropy maps per object (schema 1)
  shards-test:
    path: data/shards/test
    type: dataset
    desc: MORE test split - voxel grids, 60 depth views and entropy maps per object (schema 1)
  entropy-model:
    path: data/models/entropy/model.pt
    type: model
    desc: MORE entropy-map 3D CNN (voxels 56^3 -> 60 view entropies)
  view-classifier:
    path: data/models/classifier/model.pt
    type: model
    desc: MORE two-head view classifier (depth view -> class, viewpoint)
