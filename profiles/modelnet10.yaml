# The real-data profile: a full ModelNet10 (or any ModelNet-style folder) on a 2-core CPU.
# Run from the repository root:
#
#     more-data experiment /path/to/ModelNet10            # the paper's system, evaluated
#     more-data experiment /path/to/ModelNet10 --table3   # and Table 3 (six fraction classifiers)
#
# = dvc exp run -S dataset.root=/path/to/ModelNet10 -S <every key below>. The keys are
# params.yaml's; anything not named here keeps its params.yaml value. Every choice below was
# made on a validation part (10%) of the train split only, never on the test split; what each
# run measured is in docs/results.md (the current run) and docs/history.md (the earlier ones).

train_entropy:          # the sparse first layers + fused Adam: ~3x the objects/s of plain layers
  epochs: 4
  batch: 16
  lr: 0.0005
  schedule: onecycle
  workers: 0
  precision: fp32       # bf16 is slower for this network (a study: docs/history.md)

train_classifier:
  backbone: convnet     # 44 M multiply-adds per 56x56 view
  width: 32
  input_size: 56        # 224 / 4: the view cache holds exact 4x4 block means
  coarse_size: 32       # progressive resizing: the first 4 of 12 epochs on 32x32 views (224 / 7),
  coarse_share: 0.34    #   a third of the multiply-adds; 8 of 12 lost on validation (0.905)
  epochs: 12            # on either kind of CPU (what differs by CPU is under cpu:, below)
  batch: 64
  views_per_object: 20  # of 60, drawn anew each epoch
  val_views: 12         # of 60 per held-out object, drawn once: validation stays a fixed cost
  val_epochs: 3         # the last 3 only: the last epoch has been the best of every classifier
  test_views: 12        # of 60 per test object, drawn once (Table 3's figures); evaluate tests all 60
  lr: 0.003
  schedule: onecycle
  weight_decay: 0.0     # validation: 0.05 (AdamW) 0.922, 0 0.924 (docs/history.md)
  # precision: by CPU, below (cpu:)
  # augmentation and label smoothing lost on validation (mild 0.913, strong 0.901, none 0.924):
  # left at params.yaml's 0

utility_labels:         # 2 fold classifiers of 6 epochs each: utilities of every training object
  folds: 2
  epochs: 6
  input_size: 32        # every fold epoch and the labelling on 32x32 views (the coarse cache)

train_utility:          # as train_entropy: the same network on the utility labels
  epochs: 4
  batch: 16
  lr: 0.0005
  schedule: onecycle
  workers: 0
  precision: fp32

train_shape:            # the shape network on the training meshes turned by every azimuth step (cached)
  epochs: 12            # one of the 12 turns of every object per epoch, drawn anew
  batch: 32
  lr: 0.001
  schedule: onecycle
  trunks: 1             # one trunk for all heads: better on every validation figure than two, at half the
                        # cost (docs/history.md)
  width: 16
  hidden: 256
  turns_per_object: 1
  # precision: by CPU, below (cpu:)

evaluate:               # 4 discrete + 4 continuous turns and 5 noise levels per test mesh
  rotations: [0, 3, 6, 9]   # the turns of the paper's rig that keep the cube's scale
  continuous_turns: 4       # + 4 random (seeded) turns in [0, 360) per test mesh

# What differs by CPU, explicit: `more-data experiment` applies the keys of this machine's
# kind (bf16: AVX-512 BF16 or AMX; fp32: anything else; --cpu forces one), prints which,
# and records it in data/experiment-times.json; the values land in the run's params.
cpu:
  bf16:
    train_classifier:
      precision: bf16   # bf16 autocast + channels-last (~2x fp32 on such a CPU)
    train_shape:
      precision: bf16   # ~1.6x fp32 (a study: docs/history.md)
  fp32:
    train_classifier:
      precision: fp32
    train_shape:
      precision: fp32
