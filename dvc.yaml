# The data-versioned DAG. One stage = one module (stages/NAME.py, run as python -m stages.NAME
# from the repository root), given its paths here; params sections as in params.yaml. The code
# deps (stages/, pipeline/) are generated from each script's imports: python scripts/stage_deps.py.
# Checkpoints, the rendered-object cache and the decoded-view cache live in .cache/ (not
# outputs: derived, keyed by what made them, never versioned).
stages:
  synthesize:
    cmd: python -m stages.synthesize --out data/synthetic
    deps:
      - stages/synthesize.py
      - pipeline/__init__.py
      - pipeline/config/__init__.py
      - pipeline/config/evaluation.py
      - pipeline/core/__init__.py
      - pipeline/core/errors.py
      - pipeline/core/fileio.py
      - pipeline/core/jit.py
      - pipeline/data/__init__.py
      - pipeline/data/synthetic.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/antialias.py
      - pipeline/geometry/attributes.py
      - pipeline/geometry/brdf.py
      - pipeline/geometry/channels.py
      - pipeline/geometry/color.py
      - pipeline/geometry/coverage.py
      - pipeline/geometry/lights.py
      - pipeline/geometry/materials.py
      - pipeline/geometry/meshio.py
      - pipeline/geometry/raster.py
      - pipeline/geometry/render.py
      - pipeline/geometry/rig.py
      - pipeline/geometry/screen.py
      - pipeline/geometry/shading.py
      - pipeline/geometry/srgb.py
      - pipeline/geometry/texture.py
      - pipeline/geometry/voxelize.py
      - stages/__init__.py
    params:
      - synthetic
    outs:
      - data/synthetic

  prepare:
    cmd: python -m stages.prepare --root ${dataset.root} --out data/manifest
    deps:
      - stages/prepare.py
      - pipeline/__init__.py
      - pipeline/config/__init__.py
      - pipeline/config/evaluation.py
      - pipeline/core/__init__.py
      - pipeline/core/errors.py
      - pipeline/core/fileio.py
      - pipeline/core/jit.py
      - pipeline/data/__init__.py
      - pipeline/data/dataset.py
      - pipeline/data/listing.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/antialias.py
      - pipeline/geometry/attributes.py
      - pipeline/geometry/brdf.py
      - pipeline/geometry/channels.py
      - pipeline/geometry/color.py
      - pipeline/geometry/coverage.py
      - pipeline/geometry/lights.py
      - pipeline/geometry/materials.py
      - pipeline/geometry/meshio.py
      - pipeline/geometry/raster.py
      - pipeline/geometry/render.py
      - pipeline/geometry/rig.py
      - pipeline/geometry/screen.py
      - pipeline/geometry/shading.py
      - pipeline/geometry/srgb.py
      - pipeline/geometry/texture.py
      - pipeline/geometry/voxelize.py
      - stages/__init__.py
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
      cmd: >-
        python -m stages.render --manifest data/manifest/${item}.json --out data/shards/${item}
        --object-cache .cache/objects
      deps:
        - stages/render.py
        - pipeline/__init__.py
        - pipeline/config/__init__.py
        - pipeline/config/evaluation.py
        - pipeline/core/__init__.py
        - pipeline/core/errors.py
        - pipeline/core/fileio.py
        - pipeline/core/jit.py
        - pipeline/data/__init__.py
        - pipeline/data/build.py
        - pipeline/data/card.py
        - pipeline/data/cluster.py
        - pipeline/data/dataset.py
        - pipeline/data/fingerprint.py
        - pipeline/data/listing.py
        - pipeline/data/lock.py
        - pipeline/data/objects.py
        - pipeline/data/plan.py
        - pipeline/data/process.py
        - pipeline/data/shards.py
        - pipeline/data/store.py
        - pipeline/data/tasks.py
        - pipeline/geometry/__init__.py
        - pipeline/geometry/antialias.py
        - pipeline/geometry/attributes.py
        - pipeline/geometry/brdf.py
        - pipeline/geometry/cameras.py
        - pipeline/geometry/channels.py
        - pipeline/geometry/color.py
        - pipeline/geometry/coverage.py
        - pipeline/geometry/depth.py
        - pipeline/geometry/entropy.py
        - pipeline/geometry/lights.py
        - pipeline/geometry/materials.py
        - pipeline/geometry/meshio.py
        - pipeline/geometry/normalize.py
        - pipeline/geometry/raster.py
        - pipeline/geometry/render.py
        - pipeline/geometry/rig.py
        - pipeline/geometry/screen.py
        - pipeline/geometry/shading.py
        - pipeline/geometry/srgb.py
        - pipeline/geometry/surface.py
        - pipeline/geometry/texture.py
        - pipeline/geometry/voxelize.py
        - stages/__init__.py
        - data/manifest/${item}.json
      params:
        - frame
        - voxels
        - views
        - render.renderer
        - render.shard_size
        - render.format
        - render.channels
        - render.points
        - render.rgb_shading
        - render.antialias
        - render.strict
      outs:
        - data/shards/${item}:
            persist: true   # finished shards survive an interrupted run; render resumes

  card:
    cmd: python -m stages.card data/shards
    deps:
      - stages/card.py
      - pipeline/__init__.py
      - pipeline/config/__init__.py
      - pipeline/config/evaluation.py
      - pipeline/core/__init__.py
      - pipeline/core/errors.py
      - pipeline/core/fileio.py
      - pipeline/core/jit.py
      - pipeline/data/__init__.py
      - pipeline/data/card.py
      - pipeline/data/dataset.py
      - pipeline/data/listing.py
      - pipeline/data/shards.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/antialias.py
      - pipeline/geometry/attributes.py
      - pipeline/geometry/brdf.py
      - pipeline/geometry/cameras.py
      - pipeline/geometry/channels.py
      - pipeline/geometry/color.py
      - pipeline/geometry/coverage.py
      - pipeline/geometry/depth.py
      - pipeline/geometry/lights.py
      - pipeline/geometry/materials.py
      - pipeline/geometry/meshio.py
      - pipeline/geometry/raster.py
      - pipeline/geometry/render.py
      - pipeline/geometry/rig.py
      - pipeline/geometry/screen.py
      - pipeline/geometry/shading.py
      - pipeline/geometry/srgb.py
      - pipeline/geometry/texture.py
      - pipeline/geometry/voxelize.py
      - stages/__init__.py
      - data/shards/train
      - data/shards/test
    outs:
      - data/shards/README.md:
          cache: false

  verify:
    cmd: python -m stages.verify data/shards/train data/shards/test --metrics data/metrics/dataset.json
    deps:
      - stages/verify.py
      - pipeline/__init__.py
      - pipeline/config/__init__.py
      - pipeline/config/evaluation.py
      - pipeline/core/__init__.py
      - pipeline/core/errors.py
      - pipeline/core/fileio.py
      - pipeline/core/jit.py
      - pipeline/data/__init__.py
      - pipeline/data/dataset.py
      - pipeline/data/listing.py
      - pipeline/data/shards.py
      - pipeline/data/verify.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/antialias.py
      - pipeline/geometry/attributes.py
      - pipeline/geometry/brdf.py
      - pipeline/geometry/cameras.py
      - pipeline/geometry/channels.py
      - pipeline/geometry/color.py
      - pipeline/geometry/coverage.py
      - pipeline/geometry/depth.py
      - pipeline/geometry/entropy.py
      - pipeline/geometry/lights.py
      - pipeline/geometry/materials.py
      - pipeline/geometry/meshio.py
      - pipeline/geometry/raster.py
      - pipeline/geometry/render.py
      - pipeline/geometry/rig.py
      - pipeline/geometry/screen.py
      - pipeline/geometry/shading.py
      - pipeline/geometry/srgb.py
      - pipeline/geometry/texture.py
      - pipeline/geometry/voxelize.py
      - stages/__init__.py
      - data/shards/train
      - data/shards/test
    metrics:
      - data/metrics/dataset.json:
          cache: false

  train_entropy:
    cmd: >-
      python -m stages.train_entropy --train data/shards/train --test data/shards/test
      --out data/models/entropy --checkpoint .cache/checkpoints/entropy.pt
    deps:
      - stages/train_entropy.py
      - pipeline/__init__.py
      - pipeline/config/__init__.py
      - pipeline/config/evaluation.py
      - pipeline/core/__init__.py
      - pipeline/core/errors.py
      - pipeline/core/fileio.py
      - pipeline/core/heap.py
      - pipeline/core/jit.py
      - pipeline/core/timing.py
      - pipeline/data/__init__.py
      - pipeline/data/dataset.py
      - pipeline/data/listing.py
      - pipeline/data/shards.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/antialias.py
      - pipeline/geometry/attributes.py
      - pipeline/geometry/brdf.py
      - pipeline/geometry/cameras.py
      - pipeline/geometry/channels.py
      - pipeline/geometry/color.py
      - pipeline/geometry/coverage.py
      - pipeline/geometry/depth.py
      - pipeline/geometry/lights.py
      - pipeline/geometry/materials.py
      - pipeline/geometry/meshio.py
      - pipeline/geometry/raster.py
      - pipeline/geometry/render.py
      - pipeline/geometry/rig.py
      - pipeline/geometry/screen.py
      - pipeline/geometry/shading.py
      - pipeline/geometry/srgb.py
      - pipeline/geometry/texture.py
      - pipeline/geometry/voxelize.py
      - pipeline/learn/__init__.py
      - pipeline/learn/augment.py
      - pipeline/learn/checkpoints.py
      - pipeline/learn/loop.py
      - pipeline/learn/models.py
      - pipeline/learn/pose.py
      - pipeline/learn/rngstate.py
      - pipeline/learn/sparseconv.py
      - pipeline/learn/splits.py
      - pipeline/learn/torchdata.py
      - pipeline/learn/train.py
      - pipeline/learn/utility.py
      - pipeline/learn/viewcache.py
      - stages/__init__.py
      - stages/_args.py
      - data/shards/train
      - data/shards/test
    params:   # all but workers, which never changes the model
      - train_entropy.epochs
      - train_entropy.batch
      - train_entropy.lr
      - train_entropy.schedule
      - train_entropy.lr_factor
      - train_entropy.lr_min
      - train_entropy.patience
      - train_entropy.filters
      - train_entropy.hidden
      - train_entropy.conv_dropout
      - train_entropy.fc_dropout
      - train_entropy.pool
      - train_entropy.val_fraction
      - train_entropy.seed
      - train_entropy.precision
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
    cmd: >-
      python -m stages.train_classifier --train data/shards/train --test data/shards/test
      --out data/models/classifier --checkpoint .cache/checkpoints/classifier.pt --view-cache .cache/views
    deps:
      - stages/train_classifier.py
      - pipeline/__init__.py
      - pipeline/config/__init__.py
      - pipeline/config/evaluation.py
      - pipeline/core/__init__.py
      - pipeline/core/errors.py
      - pipeline/core/fileio.py
      - pipeline/core/heap.py
      - pipeline/core/jit.py
      - pipeline/core/timing.py
      - pipeline/data/__init__.py
      - pipeline/data/dataset.py
      - pipeline/data/listing.py
      - pipeline/data/shards.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/antialias.py
      - pipeline/geometry/attributes.py
      - pipeline/geometry/brdf.py
      - pipeline/geometry/cameras.py
      - pipeline/geometry/channels.py
      - pipeline/geometry/color.py
      - pipeline/geometry/coverage.py
      - pipeline/geometry/depth.py
      - pipeline/geometry/lights.py
      - pipeline/geometry/materials.py
      - pipeline/geometry/meshio.py
      - pipeline/geometry/raster.py
      - pipeline/geometry/render.py
      - pipeline/geometry/rig.py
      - pipeline/geometry/screen.py
      - pipeline/geometry/shading.py
      - pipeline/geometry/srgb.py
      - pipeline/geometry/texture.py
      - pipeline/geometry/voxelize.py
      - pipeline/learn/__init__.py
      - pipeline/learn/augment.py
      - pipeline/learn/checkpoints.py
      - pipeline/learn/loop.py
      - pipeline/learn/models.py
      - pipeline/learn/pose.py
      - pipeline/learn/rngstate.py
      - pipeline/learn/sparseconv.py
      - pipeline/learn/splits.py
      - pipeline/learn/torchdata.py
      - pipeline/learn/train.py
      - pipeline/learn/utility.py
      - pipeline/learn/viewcache.py
      - stages/__init__.py
      - stages/_args.py
      - data/shards/train
      - data/shards/test
    params:   # all but threads, which never changes the model
      - train_classifier.backbone
      - train_classifier.width
      - train_classifier.weights
      - train_classifier.input_size
      - train_classifier.coarse_size
      - train_classifier.coarse_share
      - train_classifier.epochs
      - train_classifier.batch
      - train_classifier.views_per_object
      - train_classifier.lr
      - train_classifier.schedule
      - train_classifier.weight_decay
      - train_classifier.lr_factor
      - train_classifier.lr_min
      - train_classifier.patience
      - train_classifier.val_fraction
      - train_classifier.val_views
      - train_classifier.val_epochs
      - train_classifier.test_views
      - train_classifier.seed
      - train_classifier.precision
      - train_classifier.label_smoothing
      - train_classifier.aug_scale
      - train_classifier.aug_shift
      - train_classifier.aug_depth
      - train_classifier.aug_erase
      - train_classifier.train_fraction
      - train_classifier.subsample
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

  train_fraction:
    foreach: ${fractions}
    do:
      cmd: >-
        python -m stages.train_classifier --train data/shards/train --test data/shards/test
        --out data/models/classifier-f${key} --checkpoint .cache/checkpoints/classifier-f${key}.pt
        --view-cache .cache/views --fraction ${item} --subsample views
      deps:
        - stages/train_classifier.py
        - pipeline/__init__.py
        - pipeline/config/__init__.py
        - pipeline/config/evaluation.py
        - pipeline/core/__init__.py
        - pipeline/core/errors.py
        - pipeline/core/fileio.py
        - pipeline/core/heap.py
        - pipeline/core/jit.py
        - pipeline/core/timing.py
        - pipeline/data/__init__.py
        - pipeline/data/dataset.py
        - pipeline/data/listing.py
        - pipeline/data/shards.py
        - pipeline/geometry/__init__.py
        - pipeline/geometry/antialias.py
        - pipeline/geometry/attributes.py
        - pipeline/geometry/brdf.py
        - pipeline/geometry/cameras.py
        - pipeline/geometry/channels.py
        - pipeline/geometry/color.py
        - pipeline/geometry/coverage.py
        - pipeline/geometry/depth.py
        - pipeline/geometry/lights.py
        - pipeline/geometry/materials.py
        - pipeline/geometry/meshio.py
        - pipeline/geometry/raster.py
        - pipeline/geometry/render.py
        - pipeline/geometry/rig.py
        - pipeline/geometry/screen.py
        - pipeline/geometry/shading.py
        - pipeline/geometry/srgb.py
        - pipeline/geometry/texture.py
        - pipeline/geometry/voxelize.py
        - pipeline/learn/__init__.py
        - pipeline/learn/augment.py
        - pipeline/learn/checkpoints.py
        - pipeline/learn/loop.py
        - pipeline/learn/models.py
        - pipeline/learn/pose.py
        - pipeline/learn/rngstate.py
        - pipeline/learn/sparseconv.py
        - pipeline/learn/splits.py
        - pipeline/learn/torchdata.py
        - pipeline/learn/train.py
        - pipeline/learn/utility.py
        - pipeline/learn/viewcache.py
        - stages/__init__.py
        - stages/_args.py
        - data/shards/train
        - data/shards/test
      params:   # train_classifier's, but train_fraction (${item}), subsample (views) and threads
        - train_classifier.backbone
        - train_classifier.width
        - train_classifier.weights
        - train_classifier.input_size
        - train_classifier.coarse_size
        - train_classifier.coarse_share
        - train_classifier.epochs
        - train_classifier.batch
        - train_classifier.views_per_object
        - train_classifier.lr
        - train_classifier.schedule
        - train_classifier.weight_decay
        - train_classifier.lr_factor
        - train_classifier.lr_min
        - train_classifier.patience
        - train_classifier.val_fraction
        - train_classifier.val_views
        - train_classifier.val_epochs
        - train_classifier.test_views
        - train_classifier.seed
        - train_classifier.precision
        - train_classifier.label_smoothing
        - train_classifier.aug_scale
        - train_classifier.aug_shift
        - train_classifier.aug_depth
        - train_classifier.aug_erase
        - fractions.${key}
      outs:
        - data/models/classifier-f${key}/model.pt
        - data/models/classifier-f${key}/card.json:
            cache: false
        - data/models/classifier-f${key}/history.csv:
            cache: false
        - data/models/classifier-f${key}/confusion.csv:
            cache: false
      metrics:
        - data/models/classifier-f${key}/metrics.json:
            cache: false

  train_object_fraction:
    foreach: ${fractions}
    do:
      cmd: >-
        python -m stages.train_classifier --train data/shards/train --test data/shards/test
        --out data/models/classifier-o${key} --checkpoint .cache/checkpoints/classifier-o${key}.pt
        --view-cache .cache/views --fraction ${item} --subsample objects
      deps:
        - stages/train_classifier.py
        - pipeline/__init__.py
        - pipeline/config/__init__.py
        - pipeline/config/evaluation.py
        - pipeline/core/__init__.py
        - pipeline/core/errors.py
        - pipeline/core/fileio.py
        - pipeline/core/heap.py
        - pipeline/core/jit.py
        - pipeline/core/timing.py
        - pipeline/data/__init__.py
        - pipeline/data/dataset.py
        - pipeline/data/listing.py
        - pipeline/data/shards.py
        - pipeline/geometry/__init__.py
        - pipeline/geometry/antialias.py
        - pipeline/geometry/attributes.py
        - pipeline/geometry/brdf.py
        - pipeline/geometry/cameras.py
        - pipeline/geometry/channels.py
        - pipeline/geometry/color.py
        - pipeline/geometry/coverage.py
        - pipeline/geometry/depth.py
        - pipeline/geometry/lights.py
        - pipeline/geometry/materials.py
        - pipeline/geometry/meshio.py
        - pipeline/geometry/raster.py
        - pipeline/geometry/render.py
        - pipeline/geometry/rig.py
        - pipeline/geometry/screen.py
        - pipeline/geometry/shading.py
        - pipeline/geometry/srgb.py
        - pipeline/geometry/texture.py
        - pipeline/geometry/voxelize.py
        - pipeline/learn/__init__.py
        - pipeline/learn/augment.py
        - pipeline/learn/checkpoints.py
        - pipeline/learn/loop.py
        - pipeline/learn/models.py
        - pipeline/learn/pose.py
        - pipeline/learn/rngstate.py
        - pipeline/learn/sparseconv.py
        - pipeline/learn/splits.py
        - pipeline/learn/torchdata.py
        - pipeline/learn/train.py
        - pipeline/learn/utility.py
        - pipeline/learn/viewcache.py
        - stages/__init__.py
        - stages/_args.py
        - data/shards/train
        - data/shards/test
      params:   # train_classifier's, but train_fraction (${item}), subsample (objects) and threads
        - train_classifier.backbone
        - train_classifier.width
        - train_classifier.weights
        - train_classifier.input_size
        - train_classifier.coarse_size
        - train_classifier.coarse_share
        - train_classifier.epochs
        - train_classifier.batch
        - train_classifier.views_per_object
        - train_classifier.lr
        - train_classifier.schedule
        - train_classifier.weight_decay
        - train_classifier.lr_factor
        - train_classifier.lr_min
        - train_classifier.patience
        - train_classifier.val_fraction
        - train_classifier.val_views
        - train_classifier.val_epochs
        - train_classifier.test_views
        - train_classifier.seed
        - train_classifier.precision
        - train_classifier.label_smoothing
        - train_classifier.aug_scale
        - train_classifier.aug_shift
        - train_classifier.aug_depth
        - train_classifier.aug_erase
        - fractions.${key}
      outs:
        - data/models/classifier-o${key}/model.pt
        - data/models/classifier-o${key}/card.json:
            cache: false
        - data/models/classifier-o${key}/history.csv:
            cache: false
        - data/models/classifier-o${key}/confusion.csv:
            cache: false
      metrics:
        - data/models/classifier-o${key}/metrics.json:
            cache: false

  utility_labels:
    cmd: >-
      python -m stages.utility_labels --train data/shards/train --out data/utility
      --checkpoints .cache/checkpoints --view-cache .cache/views
    deps:
      - stages/utility_labels.py
      - pipeline/__init__.py
      - pipeline/config/__init__.py
      - pipeline/config/evaluation.py
      - pipeline/core/__init__.py
      - pipeline/core/errors.py
      - pipeline/core/fileio.py
      - pipeline/core/heap.py
      - pipeline/core/jit.py
      - pipeline/core/timing.py
      - pipeline/data/__init__.py
      - pipeline/data/dataset.py
      - pipeline/data/listing.py
      - pipeline/data/shards.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/antialias.py
      - pipeline/geometry/attributes.py
      - pipeline/geometry/brdf.py
      - pipeline/geometry/cameras.py
      - pipeline/geometry/channels.py
      - pipeline/geometry/color.py
      - pipeline/geometry/coverage.py
      - pipeline/geometry/depth.py
      - pipeline/geometry/lights.py
      - pipeline/geometry/materials.py
      - pipeline/geometry/meshio.py
      - pipeline/geometry/raster.py
      - pipeline/geometry/render.py
      - pipeline/geometry/rig.py
      - pipeline/geometry/screen.py
      - pipeline/geometry/shading.py
      - pipeline/geometry/srgb.py
      - pipeline/geometry/texture.py
      - pipeline/geometry/voxelize.py
      - pipeline/learn/__init__.py
      - pipeline/learn/augment.py
      - pipeline/learn/checkpoints.py
      - pipeline/learn/crossfit.py
      - pipeline/learn/loop.py
      - pipeline/learn/models.py
      - pipeline/learn/pose.py
      - pipeline/learn/rngstate.py
      - pipeline/learn/sparseconv.py
      - pipeline/learn/splits.py
      - pipeline/learn/torchdata.py
      - pipeline/learn/train.py
      - pipeline/learn/utility.py
      - pipeline/learn/viewcache.py
      - stages/__init__.py
      - data/shards/train
    params:   # the fold classifiers: train_classifier's config but epochs, train_fraction, subsample and test_views (no test pass)
      - utility_labels
      - train_classifier.backbone
      - train_classifier.width
      - train_classifier.weights
      - train_classifier.input_size
      - train_classifier.coarse_size
      - train_classifier.coarse_share
      - train_classifier.batch
      - train_classifier.views_per_object
      - train_classifier.lr
      - train_classifier.schedule
      - train_classifier.weight_decay
      - train_classifier.lr_factor
      - train_classifier.lr_min
      - train_classifier.patience
      - train_classifier.val_fraction
      - train_classifier.val_views
      - train_classifier.val_epochs
      - train_classifier.seed
      - train_classifier.precision
      - train_classifier.label_smoothing
      - train_classifier.aug_scale
      - train_classifier.aug_shift
      - train_classifier.aug_depth
      - train_classifier.aug_erase
    outs:
      - data/utility

  train_utility:
    cmd: >-
      python -m stages.train_utility --train data/shards/train --labels data/utility/labels.parquet
      --out data/models/utility --checkpoint .cache/checkpoints/utility.pt
    deps:
      - stages/train_utility.py
      - pipeline/__init__.py
      - pipeline/config/__init__.py
      - pipeline/config/evaluation.py
      - pipeline/core/__init__.py
      - pipeline/core/errors.py
      - pipeline/core/fileio.py
      - pipeline/core/heap.py
      - pipeline/core/jit.py
      - pipeline/core/timing.py
      - pipeline/data/__init__.py
      - pipeline/data/dataset.py
      - pipeline/data/listing.py
      - pipeline/data/shards.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/antialias.py
      - pipeline/geometry/attributes.py
      - pipeline/geometry/brdf.py
      - pipeline/geometry/cameras.py
      - pipeline/geometry/channels.py
      - pipeline/geometry/color.py
      - pipeline/geometry/coverage.py
      - pipeline/geometry/depth.py
      - pipeline/geometry/lights.py
      - pipeline/geometry/materials.py
      - pipeline/geometry/meshio.py
      - pipeline/geometry/raster.py
      - pipeline/geometry/render.py
      - pipeline/geometry/rig.py
      - pipeline/geometry/screen.py
      - pipeline/geometry/shading.py
      - pipeline/geometry/srgb.py
      - pipeline/geometry/texture.py
      - pipeline/geometry/voxelize.py
      - pipeline/learn/__init__.py
      - pipeline/learn/augment.py
      - pipeline/learn/checkpoints.py
      - pipeline/learn/crossfit.py
      - pipeline/learn/loop.py
      - pipeline/learn/models.py
      - pipeline/learn/pose.py
      - pipeline/learn/rngstate.py
      - pipeline/learn/sparseconv.py
      - pipeline/learn/splits.py
      - pipeline/learn/torchdata.py
      - pipeline/learn/train.py
      - pipeline/learn/utility.py
      - pipeline/learn/viewcache.py
      - stages/__init__.py
      - stages/_args.py
      - data/shards/train
      - data/utility/labels.parquet
    params:   # all but workers, which never changes the model
      - train_utility.epochs
      - train_utility.batch
      - train_utility.lr
      - train_utility.schedule
      - train_utility.lr_factor
      - train_utility.lr_min
      - train_utility.patience
      - train_utility.filters
      - train_utility.hidden
      - train_utility.conv_dropout
      - train_utility.fc_dropout
      - train_utility.pool
      - train_utility.val_fraction
      - train_utility.seed
      - train_utility.precision
    outs:
      - data/models/utility/model.pt
      - data/models/utility/card.json:
          cache: false
    metrics:
      - data/models/utility/metrics.json:
          cache: false
    plots:
      - data/models/utility/history.csv:
          cache: false

  train_shape:
    cmd: >-
      python -m stages.train_shape --train data/shards/train --test data/shards/test
      --manifest data/manifest/train.json --labels data/utility/labels.parquet
      --out data/models/shape --checkpoint .cache/checkpoints/shape.pt --turn-cache .cache/turns
    deps:
      - stages/train_shape.py
      - pipeline/__init__.py
      - pipeline/config/__init__.py
      - pipeline/config/evaluation.py
      - pipeline/core/__init__.py
      - pipeline/core/errors.py
      - pipeline/core/fileio.py
      - pipeline/core/heap.py
      - pipeline/core/jit.py
      - pipeline/core/timing.py
      - pipeline/data/__init__.py
      - pipeline/data/dataset.py
      - pipeline/data/fingerprint.py
      - pipeline/data/listing.py
      - pipeline/data/process.py
      - pipeline/data/shards.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/antialias.py
      - pipeline/geometry/attributes.py
      - pipeline/geometry/brdf.py
      - pipeline/geometry/cameras.py
      - pipeline/geometry/channels.py
      - pipeline/geometry/color.py
      - pipeline/geometry/coverage.py
      - pipeline/geometry/depth.py
      - pipeline/geometry/entropy.py
      - pipeline/geometry/lights.py
      - pipeline/geometry/materials.py
      - pipeline/geometry/meshio.py
      - pipeline/geometry/normalize.py
      - pipeline/geometry/raster.py
      - pipeline/geometry/render.py
      - pipeline/geometry/rig.py
      - pipeline/geometry/screen.py
      - pipeline/geometry/shading.py
      - pipeline/geometry/srgb.py
      - pipeline/geometry/surface.py
      - pipeline/geometry/texture.py
      - pipeline/geometry/voxelize.py
      - pipeline/learn/__init__.py
      - pipeline/learn/augment.py
      - pipeline/learn/checkpoints.py
      - pipeline/learn/crossfit.py
      - pipeline/learn/loop.py
      - pipeline/learn/models.py
      - pipeline/learn/pose.py
      - pipeline/learn/rngstate.py
      - pipeline/learn/shape.py
      - pipeline/learn/sparseconv.py
      - pipeline/learn/splits.py
      - pipeline/learn/torchdata.py
      - pipeline/learn/train.py
      - pipeline/learn/turns.py
      - pipeline/learn/utility.py
      - pipeline/learn/viewcache.py
      - stages/__init__.py
      - stages/_args.py
      - data/manifest/train.json
      - data/shards/train
      - data/shards/test
      - data/utility/labels.parquet
    params:   # all but jobs, which never changes the model
      - train_shape.epochs
      - train_shape.batch
      - train_shape.lr
      - train_shape.schedule
      - train_shape.lr_factor
      - train_shape.lr_min
      - train_shape.patience
      - train_shape.weight_decay
      - train_shape.trunks
      - train_shape.width
      - train_shape.hidden
      - train_shape.dropout
      - train_shape.turns_per_object
      - train_shape.map_weight
      - train_shape.val_fraction
      - train_shape.seed
      - train_shape.precision
    outs:
      - data/models/shape/model.pt
      - data/models/shape/card.json:
          cache: false
    metrics:
      - data/models/shape/metrics.json:
          cache: false
    plots:
      - data/models/shape/history.csv:
          cache: false

  evaluate:
    cmd: >-
      python -m stages.evaluate --test data/shards/test --manifest data/manifest/test.json --models data/models
      --out data/eval
    deps:
      - stages/evaluate.py
      - pipeline/__init__.py
      - pipeline/config/__init__.py
      - pipeline/config/evaluation.py
      - pipeline/core/__init__.py
      - pipeline/core/errors.py
      - pipeline/core/figures.py
      - pipeline/core/fileio.py
      - pipeline/core/heap.py
      - pipeline/core/jit.py
      - pipeline/core/timing.py
      - pipeline/data/__init__.py
      - pipeline/data/dataset.py
      - pipeline/data/fingerprint.py
      - pipeline/data/listing.py
      - pipeline/data/process.py
      - pipeline/data/shards.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/antialias.py
      - pipeline/geometry/attributes.py
      - pipeline/geometry/brdf.py
      - pipeline/geometry/cameras.py
      - pipeline/geometry/channels.py
      - pipeline/geometry/color.py
      - pipeline/geometry/coverage.py
      - pipeline/geometry/depth.py
      - pipeline/geometry/entropy.py
      - pipeline/geometry/lights.py
      - pipeline/geometry/materials.py
      - pipeline/geometry/meshio.py
      - pipeline/geometry/normalize.py
      - pipeline/geometry/peaks.py
      - pipeline/geometry/points.py
      - pipeline/geometry/raster.py
      - pipeline/geometry/render.py
      - pipeline/geometry/rig.py
      - pipeline/geometry/screen.py
      - pipeline/geometry/shading.py
      - pipeline/geometry/srgb.py
      - pipeline/geometry/surface.py
      - pipeline/geometry/texture.py
      - pipeline/geometry/voxelize.py
      - pipeline/learn/__init__.py
      - pipeline/learn/adaptive.py
      - pipeline/learn/augment.py
      - pipeline/learn/checkpoints.py
      - pipeline/learn/crossfit.py
      - pipeline/learn/end_to_end.py
      - pipeline/learn/evaluate.py
      - pipeline/learn/infer.py
      - pipeline/learn/loop.py
      - pipeline/learn/models.py
      - pipeline/learn/plots.py
      - pipeline/learn/pose.py
      - pipeline/learn/records.py
      - pipeline/learn/rngstate.py
      - pipeline/learn/selection.py
      - pipeline/learn/shape.py
      - pipeline/learn/sparseconv.py
      - pipeline/learn/splits.py
      - pipeline/learn/torchdata.py
      - pipeline/learn/train.py
      - pipeline/learn/turns.py
      - pipeline/learn/utility.py
      - pipeline/learn/view_tables.py
      - pipeline/learn/viewcache.py
      - stages/__init__.py
      - ${dataset.root}
      - data/manifest/test.json
      - data/shards/test
      - data/models/entropy/model.pt
      - data/models/classifier/model.pt
      - data/models/classifier/metrics.json
      - data/models/utility/model.pt
      - data/models/shape/model.pt
    params:
      - evaluate
      - select
    metrics:
      - data/eval/metrics.json:
          cache: false
    plots:
      - data/eval/confusion.csv:
          cache: false
      - data/eval/noise.csv:
          cache: false
      - data/eval/rotation.csv:
          cache: false
      - data/eval/selection_curve.csv:
          cache: false
      - data/eval/symmetric.csv:
          cache: false
      - data/eval/selection_curve.png:
          cache: false
      - data/eval/views_per_class.png:
          cache: false
      - data/eval/confusion.png:
          cache: false
      - data/eval/adaptive_sweep.csv:
          cache: false
      - data/eval/adaptive.png:
          cache: false
      - data/eval/shape_confusion.csv:
          cache: false
      - data/eval/shape_confusion.png:
          cache: false

  # Table 3 (the fraction classifiers' test figures): not upstream of evaluate, so that
  # `more-data experiment ROOT` runs without it and `--table3` (or `dvc exp run table3`) adds it
  table3:
    cmd: >-
      python -m stages.table3 --full data/models/classifier
      --fraction-model third=data/models/classifier-fthird --fraction-model tenth=data/models/classifier-ftenth
      --fraction-model twentieth=data/models/classifier-ftwentieth
      --object-fraction-model third=data/models/classifier-othird --object-fraction-model tenth=data/models/classifier-otenth
      --object-fraction-model twentieth=data/models/classifier-otwentieth --out data/table3
    deps:
      - stages/table3.py
      - pipeline/__init__.py
      - pipeline/config/__init__.py
      - pipeline/config/evaluation.py
      - pipeline/core/__init__.py
      - pipeline/core/errors.py
      - pipeline/core/figures.py
      - pipeline/core/fileio.py
      - pipeline/core/jit.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/antialias.py
      - pipeline/geometry/attributes.py
      - pipeline/geometry/brdf.py
      - pipeline/geometry/channels.py
      - pipeline/geometry/color.py
      - pipeline/geometry/coverage.py
      - pipeline/geometry/lights.py
      - pipeline/geometry/materials.py
      - pipeline/geometry/meshio.py
      - pipeline/geometry/raster.py
      - pipeline/geometry/render.py
      - pipeline/geometry/rig.py
      - pipeline/geometry/screen.py
      - pipeline/geometry/shading.py
      - pipeline/geometry/srgb.py
      - pipeline/geometry/texture.py
      - pipeline/geometry/voxelize.py
      - pipeline/learn/__init__.py
      - pipeline/learn/table3.py
      - stages/__init__.py
      - data/models/classifier/metrics.json
      - data/models/classifier-fthird/metrics.json
      - data/models/classifier-ftenth/metrics.json
      - data/models/classifier-ftwentieth/metrics.json
      - data/models/classifier-othird/metrics.json
      - data/models/classifier-otenth/metrics.json
      - data/models/classifier-otwentieth/metrics.json
    params:
      - fractions
    metrics:
      - data/table3/metrics.json:
          cache: false
    plots:
      - data/table3/train_fraction.csv:
          cache: false
      - data/table3/train_fraction_objects.csv:
          cache: false
      - data/table3/table3.png:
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

  - shape network learning curve:
      x: epoch
      y:
        data/models/shape/history.csv: [train_loss, val_loss]
  - shape network confusion matrix (the voxels alone):
      template: confusion
      x: shape
      y:
        data/eval/shape_confusion.csv: actual
  - multi-view confusion matrix:
      template: confusion
      x: predicted
      y:
        data/eval/confusion.csv: actual
  - robustness to vertex noise:
      x: sigma
      y:
        data/eval/noise.csv: class_acc
  - accuracy against the fraction of the training views (Table 3):
      x: fraction
      y:
        data/table3/train_fraction.csv: [class_acc, view_acc]
  - accuracy against the fraction of the training objects:
      x: fraction
      y:
        data/table3/train_fraction_objects.csv: [class_acc, view_acc]
  - adaptive views (accuracy against mean views per threshold pair):
      x: mean_views
      y:
        data/eval/adaptive_sweep.csv: [class_acc, pose_acc]
  - pose accuracy per rotation:
      x: rotation_deg
      y:
        data/eval/rotation.csv: pose_acc
  - view selection, class accuracy:
      x: k
      y:
        data/eval/selection_curve.csv: [peaks_class, spread_class, utility_class, fixed_class, coverage_class,
                                        random_class, true_top_class, true_utility_class]
  - view selection, pose accuracy:
      x: k
      y:
        data/eval/selection_curve.csv: [peaks_pose, spread_pose, utility_pose, fixed_pose, coverage_pose,
                                        random_pose, true_top_pose, true_utility_pose]
  - data/eval/selection_curve.png
  - data/eval/views_per_class.png
  - data/eval/confusion.png
  - data/eval/shape_confusion.png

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
  utility-model:
    path: data/models/utility/model.pt
    type: model
    desc: MORE view-utility 3D CNN (voxels 56^3 -> 60 view utilities under the view classifier)
  view-classifier:
    path: data/models/classifier/model.pt
    type: model
    desc: MORE two-head view classifier (depth view -> class, viewpoint)
