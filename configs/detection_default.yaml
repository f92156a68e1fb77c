# The embedded default's F-PointNet detectors, sized for 2 CPU cores: F-PointNet v1 at width 0.25 with
# N = 256 frustum points and M = 128 object points (the paper's model is width 1.0, N 1024, M 512; the N study
# is configs/detection_n1024.yaml). Training: the train split's ground-truth boxes, 5 jittered frustums per box,
# class-balanced epochs (a class of n frustums drawn with weight n^-0.5), Adam 1e-3 halved every 4 epochs; the
# last train drive (frames 250-299) is held out, and training stops when its box error (1 - the class-balanced
# share of held-out boxes at the KITTI 3D IoU) has not improved by 1 % for 4 epochs (read as a 3-epoch mean;
# at least 16, at most 30 epochs), keeping the best epoch. Three training seeds per input: the report
# gives mean +- std over them and paired-bootstrap intervals of the differences. These are also the defaults of
# the detection section. Depth inputs take the paper's points: the scan's points first, filled up to N with
# points of the depth map (dense_policy sparse_fill). The shipped weights
# pipeline/weights/detection/<input>/seed<k>.pt were produced with (see pipeline/weights/README.md):
#   OMP_NUM_THREADS=1 pipeline train detection --config configs/detection_default.yaml --input <input> --seed <k>
# and `make run` evaluates them with: pipeline run detection --split val
# Why at least 16: with at least 8, seed 2 of the sparse detector stopped at epoch 8 with its best at epoch 1
# (held-out box error 0.65) while seeds 0 and 1 found their best at epochs 13 and 12, after the lr had halved
# twice; judged on the held-out curves only.
name: detection_default
data:
  synth_preset: default
  synth_seed: 0
  # seeds of preset-trainworld renders whose train frames join the training (README, "Training that converges");
  # empty: the shipped weights were trained without them
  extra_train_worlds: []
detection:
  inputs: [sparse, dense, dense_pp]
  dense_policy: sparse_fill
  width: 0.25
  n_points: 256
  m_points: 128
  epochs: 30
  batch_size: 32
  lr: 0.001
  lr_decay: 0.5
  decay_every: 4
  jitter: 0.1
  augment_per_box: 5
  class_balance: 0.5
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
