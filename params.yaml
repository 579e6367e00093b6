# Every knob of the pipeline, one section per stage (see dvc.yaml).

dataset:
  # A ModelNet-style folder ROOT/<class>/<train|test>/<name>.off. The default is the
  # embedded synthetic dataset that the `synthesize` stage makes; point it at a real
  # ModelNet10/40 folder (absolute, or relative to this file) to build that instead.
  root: data/synthetic
  # Any other layout: a CSV (header path,class,split[,object_id][,up]) or JSON Lines file under
  # root, its paths relative to root (docs/pipeline.md "Your own meshes"); null: the tree.
  listing: null
  up: z             # the meshes' up axis: z (ModelNet) or y (ShapeNet's OBJ), turned to the project's +Z up;
                    # glTF/GLB is +Y up by its spec and always turned; a listing row's up wins

synthetic:          # the embedded default dataset (stage: synthesize)
  seed: 0
  train_per_class: 30
  test_per_class: 10

frame:              # stage: render; how a mesh is put into the unit cube (README: "Conventions")
  normalize: cube   # cube: bounding box, largest extent 1 (the paper); yaw: invariant to turns
                    # about +Z (footprint's enclosing circle and height; README "Pose")

voxels:             # stage: render
  grid: 50          # voxels per side over the unit cube (voxel size 1/grid)
  pad: 3            # empty voxels added on every side: 50 + 2*3 = 56
  fill: false       # false: surface occupancy (the paper); true: solid

views:              # stage: render; the camera rig (README: "Conventions")
  n_rings: 5        # polar angles 30, 60, 90, 120, 150 degrees from +Z
  n_azimuths: 12    # 0, 30, ..., 330 degrees from +X, counter-clockwise
  image_size: 224
  projection: perspective   # or orthographic
  yfov_deg: 60.0    # perspective field of view
  distance: 2.0     # camera distance from the origin (unit cube never clips)
  ortho_half_extent: 0.9    # orthographic half height, object units
  rig: grid         # grid (the paper's n_rings x n_azimuths, needed by the entropy map, view
                    # selection and pose), circle-12 (MVCNN), dodecahedron-20 (RotationNet,
                    # View-GCN) or a camera file (.csv x,y,z[,up_x,up_y,up_z] or .json):
                    # docs/consumers.md

render:             # stage: render
  renderer: raster  # raster (z-buffer, all views in one compiled pass), open3d (Embree ray casting;
                    # the same pixels, README "Depth backends") or pyrender (OpenGL via EGL)
  shard_size: 0     # objects per shard; 0: auto (parquet 2048, ~200 MB per views shard on
                    # ModelNet10; npz: what fits 256 MB decoded, 89 at 224 px) - README "Shard format"
  format: parquet   # parquet or npz
  jobs: 0           # worker processes, 0 = all cores (does not change the output)
  backend: local    # local, or dask (the per-object work on a Dask cluster; same bytes)
  scheduler: null   # tls://HOST:PORT of the Dask scheduler, for backend: dask (docs/scale-out.md)
  ship_meshes: true # dask: send mesh bytes with each task (false: workers read dataset.root)
  solo_faces: 250000  # meshes with more triangles run one at a time, alone (README "Heavy input")
  write_shards: driver  # driver (it writes every shard) or workers (a task writes a whole shard; same bytes)
  channels: [depth] # depth (the paper's 8-bit, always), and any of metric_depth (16-bit z),
                    # normals, shaded, mask, rgb (the surface's colour), from the same raster pass (docs/shards.md "Cameras and channels")
  points: 2048      # surface points with outward normals per object, the objects column points
                    # (area-weighted, seeded by the mesh's sha256; 0: none) - docs/shards.md "Points"
  rgb_shading: none # the rgb channel's light: none (the albedo), headlight (the shaded channel's
                    # Lambertian term, in linear light), four-suns (the Objaverse-XL script's suns)
                    # or a list of {direction: [x, y, z], irradiance: E, colour: [r, g, b]}
                    # through the glTF BRDF - docs/conventions.md "Light"
  antialias: true   # rgb and shaded as area averages (mip-mapped textures, 8x8 samples where an edge
                    # crosses, alpha = coverage); false: one point sample per pixel - docs/conventions.md "Colour"
  strict: false     # a material file that cannot be used (missing MTL, texture) rejects the object; false: its
                    # surfaces get the default material, named in the objects column missing_materials

# Training (stages: train_entropy, train_classifier). Defaults in code are the paper's
# (pipeline/config/__init__.py); the values here are the embedded default's, chosen to train on
# 2 CPU cores in minutes. README "Training" gives the paper settings as one override.
train_entropy:
  epochs: 8
  batch: 16
  lr: 0.0005        # paper: 0.00005 (needs far more epochs)
  schedule: plateau # plateau (ReduceLROnPlateau on the validation MAE, the paper) or onecycle
  lr_factor: 0.3
  lr_min: 3.0e-07
  patience: 3
  filters: 8
  hidden: 512
  conv_dropout: 0.25
  fc_dropout: 0.5
  pool: 4           # average-pooling size (the paper does not give it)
  val_fraction: 0.1
  seed: 0
  workers: 0        # DataLoader worker processes (the objects are small)
  precision: fp32   # fp32, or auto: bf16 autocast on a CPU with native bf16 (AVX-512 BF16/AMX), fp16
                    # on a GPU, else fp32; or bf16. With the sparse first layers bf16 is slower on a
                    # CPU (README "Training"), so fp32 here

train_classifier:
  backbone: mobilenet_v2   # mobilenet_v2 or vgg16 (the paper's), or convnet (small, for CPUs)
  width: 32         # convnet only: channels of its first stage
  weights: null     # path to a torchvision ImageNet state dict; null = from scratch
  input_size: 64    # classifier input size; paper: 224 (views are resized once into .cache/views)
  coarse_size: 0    # progressive resizing: the first epochs train on views of this size (0: none)
  coarse_share: 0.0 #   the first floor(coarse_share * epochs) of them, not validated
  epochs: 3
  batch: 32
  views_per_object: 0      # views drawn per training object each epoch (0: all 60)
  lr: 0.001         # paper: 0.0001
  schedule: plateau # plateau (ReduceLROnPlateau on the validation loss, the paper) or onecycle
  weight_decay: 0.0
  lr_factor: 0.5
  lr_min: 1.0e-08
  patience: 2
  train_fraction: 1.0      # the fraction of the training views (or objects) trained on; fractions: below
  subsample: views  # what train_fraction keeps: views (the paper's Table 3, every object keeps one) or objects
  val_fraction: 0.1
  val_views: 0      # views validated per held-out object each epoch, drawn once (0: all 60)
  val_epochs: 0     # validate the last val_epochs epochs only (0: every epoch); the kept model is of them
  test_views: 0     # views tested per test object, drawn once (0: all 60); evaluate tests all 60 anyway
  seed: 0
  threads: 0        # torch CPU threads (0: one per core); never changes the model
  precision: auto   # as train_entropy.precision; the classifier is ~2x faster in bf16 on such a CPU
  label_smoothing: 0.0     # of both heads' cross-entropy
  aug_scale: 0.0    # augmentation of training views (pipeline/learn/augment.py): zoom by 1 + U(-s, s),
  aug_shift: 0.0    #   shift by U(-s, s) of the view width,
  aug_depth: 0.0    #   foreground depth codes stretched by 1 + U(-s, s),
  aug_erase: 0.0    #   one rectangle erased with this probability (all 0: none, the paper)

fractions:          # extra classifiers trained on a fraction of the training views (train_fraction@*,
                    # Table 3 as the paper measures it) and of the training objects (train_object_fraction@*)
  third: 0.3333
  tenth: 0.1
  twentieth: 0.05

utility_labels:     # stage: utility_labels (README "View selection"): out-of-sample view utilities
  folds: 2          # cross-fitting: one classifier per fold, trained on the other folds' objects
  epochs: 3         # of each fold's classifier (the rest of its config: train_classifier's)
  input_size: 0     # its views' size, to train and to label (0: train_classifier.input_size)
  yaw_weight: 0.5   # utility = (1 - w) P(true class) + w P(right yaw), per view
  seed: 0

train_utility:      # stage: train_utility: the entropy 3D CNN trained on the utility labels
  epochs: 8
  batch: 16
  lr: 0.0005
  schedule: plateau
  lr_factor: 0.3
  lr_min: 3.0e-07
  patience: 3
  filters: 8
  hidden: 512
  conv_dropout: 0.25
  fc_dropout: 0.5
  pool: 4
  val_fraction: 0.1 # and seed: the classifier's, so both hold out the same objects
  seed: 0
  workers: 0
  precision: fp32

train_shape:        # stage: train_shape: the shape network (class, yaw, entropy and utility maps from the
                    # voxels) on the training objects turned by every azimuth step (README "The shape network")
  epochs: 6
  batch: 32
  lr: 0.001
  schedule: onecycle
  lr_factor: 0.3
  lr_min: 1.0e-07
  patience: 2
  weight_decay: 0.0
  trunks: 1         # 1: every head on one trunk; 2: the maps on one, class and yaw on another
  width: 8          # channels of the first 3D convolution (then 2x, 4x)
  hidden: 256
  dropout: 0.3
  turns_per_object: 4      # turned copies of each training object per epoch (of 12)
  map_weight: 1.0   # of the two map heads' L1 losses, each in units of its targets' spread
  val_fraction: 0.1 # and seed: the classifier's, so both hold out the same objects
  seed: 0
  jobs: 0           # processes voxelizing the turned copies (0: all cores; never changes the model)
  precision: auto   # bf16 autocast on a CPU with native bf16, else fp32

select:             # how `predict` and `evaluate` choose the views to classify (README "View selection")
  strategy: utility # utility (the predicted utility map; chosen on validation objects), peaks (local
                    # maxima of the entropy map, the paper), spread (entropy), fixed (mean utility), coverage
  k: 12             # views to use; 0 = as many as the map has peaks
  min_distance: 2   # spread, utility, fixed: rig steps (ring or azimuth) between chosen views
  vote: logprob     # class from the chosen views: logprob (summed log-probabilities; chosen on validation)
                    # or majority (the paper)
  yaw_fusion: sum   # pose from the views' whole yaw distributions, summed (chosen on validation:
                    # docs/selection.md "Adaptive views"), product, or vote (the paper's majority)
  stop_class: 0.999 # adaptive views: take the chosen views in order, stop once the class posterior
  stop_yaw: 0.5     # reaches stop_class and the yaw posterior stop_yaw (chosen on validation); 0: all k
  shape_class: 1.0  # the shape network's class and yaw as the prior the views update: the weight of its
  shape_yaw: 0.0    #   class log-probabilities, of its yaw (as that many views); 0 and 0: the views alone,
                    #   the paper. Chosen on validation with the thresholds (docs/selection.md "The shape network")
  half_turn_iou: 0.9  # a grid matching its half turn with this IoU leaves that tie unsplit (0: never)

evaluate:           # stage: evaluate (Tables 3-5, Fig. 8)
  rotations: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]   # test objects turned by k x 30 deg about +Z
  continuous_turns: 2                                # + random (seeded) turns in [0, 360) per object
  curve_k: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]   # view counts of the selection curve
  noise: [0.02, 0.04, 0.06, 0.08, 0.10]              # sigma of vertex noise, normalized units
  random_baseline: true                              # the turned and noisy meshes: also vote over as
                                                     # many random views of each (the baseline)
  max_objects: null # evaluate only the first N test objects (null: all)
  seed: 0
