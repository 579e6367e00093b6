# Every knob of the pipeline, one section per stage (see dvc.yaml).

dataset:
  # A ModelNet-style folder ROOT/<class>/<train|test>/<name>.off. The default is the
  # embedded synthetic dataset that the `synthesize` stage makes; point it at a real
  # ModelNet10/40 folder (absolute, or relative to this file) to build that instead.
  root: data/synthetic

synthetic:          # the embedded default dataset (stage: synthesize)
  seed: 0
  train_per_class: 8
  test_per_class: 4

voxels:             # stage: render
  grid: 50          # voxels per side over the unit cube (voxel size 1/grid)
  pad: 3            # empty voxels added on every side: 50 + 2*3 = 56
  fill: false       # false: surface occupancy (the paper); true: solid

views:              # stage: render; the camera rig (README: "Conventions")
  rings: 5          # polar angles 30, 60, 90, 120, 150 degrees from +Z
  azimuths: 12      # 0, 30, ..., 330 degrees from +X, counter-clockwise
  image_size: 224
  projection: perspective   # or orthographic
  yfov_deg: 60.0    # perspective field of view
  distance: 2.0     # camera distance from the origin (unit cube never clips)
  ortho_half_extent: 0.9    # orthographic half height, object units

render:             # stage: render
  renderer: open3d  # open3d (Embree ray casting) or pyrender (OpenGL via EGL)
  shard_size: 64    # objects per shard
  format: parquet   # parquet or npz
  jobs: 0           # worker processes, 0 = all cores (does not change the output)
