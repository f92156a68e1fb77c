# The N study: the default detectors (configs/detection_default.yaml) at the paper's N = 1024 frustum points
# and M = 512 object points, everything else equal, for the sparse and dense_pp inputs. At N = 256 a car with
# 256 or more scan points gets the same frustum for every input; at N = 1024 far more frustums receive
# depth-map points (the report's `fill`). About four times the CPU time of the default per epoch.
#   OMP_NUM_THREADS=1 pipeline train detection --config configs/detection_n1024.yaml --input sparse --seed <k>
#   pipeline run detection --config configs/detection_n1024.yaml --inputs sparse,dense_pp --weights DIR
# Its training and frustum folders carry the same names as the default's under one --out (results/detection/train/
# <input>/seed<k>, frustums/<split>/<input>): the two recipes evict each other's caches there (never reuse them:
# the stage identities differ). Give it its own --out to keep both, at the price of its own depth maps.
# Measured (sessions 15-16, one thread, beside another training on the 2 cores): 110-265 s an epoch (about 66-116
# frustums/s), 47-68 minutes a detector. The shipped ones: pipeline/weights/detection_n1024/<input>/seed<k>.pt,
# scored by `run detection` beside the default detectors (its N study; pipeline/weights/README.md).
name: detection_n1024
data:
  synth_preset: default
  synth_seed: 0
  extra_train_worlds: [100, 101]
detection:
  inputs: [sparse, dense_pp]
  dense_policy: sparse_fill
  width: 0.25
  n_points: 1024
  m_points: 512
  epochs: 30
  batch_size: 32
  lr: 0.001
  lr_decay: 0.5
  decay_every: 4
  jitter: 0.1
  augment_per_box: 2
  class_balance: 0.5
  fill_dropout: 0.5
  holdout_frames: 50
  patience: 4
  min_delta: 0.01
  min_epochs: 16
  smooth_epochs: 3
  stop_on: box_error
  seeds: [0, 1, 2]
  min_box_height_px: 25.0
  min_points: 5
  seed: 0
  device: auto
