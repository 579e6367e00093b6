# The real-data profile: a full ModelNet10 (or any ModelNet-style folder) on a 2-core CPU,
# the whole DAG in under an hour (README "Real ModelNet10"). Run from the repository root:
#
#     more-data experiment /path/to/ModelNet10
#
# = dvc exp run -S dataset.root=/path/to/ModelNet10 -S <every key below>. The keys are
# params.yaml's; anything not named here keeps its params.yaml value. Chosen on a
# validation part (10%) of the train split only.

train_entropy:          # ~150 s per epoch over 3,500 objects on 2 cores
  epochs: 4
  batch: 16
  lr: 0.0005
  schedule: onecycle
  workers: 0

train_classifier:
  backbone: convnet     # 44 M multiply-adds per 56x56 view; ~650 training views/s here
  width: 32
  input_size: 56        # 224 / 4: the view cache holds exact 4x4 block means
  epochs: 8
  batch: 64
  views_per_object: 20  # of 60, drawn anew each epoch
  lr: 0.003
  schedule: onecycle
  weight_decay: 0.0

evaluate:               # ~13 end-to-end predictions per test object instead of 19: ~14 min for 899
  rotations: [0, 3, 6, 9]   # the turns of the paper's rig that keep the cube's scale
  continuous_turns: 4       # + 4 random (seeded) turns in [0, 360) per test mesh
