# The embedded default's F-PointNet detectors, sized for 2 CPU cores: F-PointNet v1 at width 0.25 with
# N = 256 frustum points and M = 128 object points (the paper's model is width 1.0, N 1024, M 512; the N study
# is configs/detection_n1024.yaml). Training: the train split's ground-truth boxes of the embedded world and of two
# more streets (data.extra_train_worlds: renders of preset trainworld, seeds 100 and 101), 2 jittered frustums per box,
# class-balanced epochs (a class of n frustums drawn with weight n^-0.5), Adam 1e-3 halved every 4 epochs; the
# last train drive (frames 250-299) is held out, and training stops when its box error (1 - the class-balanced
# share of held-out boxes at the KITTI 3D IoU) has not improved by 1 % for 4 epochs (read as a 3-epoch mean;
# at least 16, at most 30 epochs), keeping the best epoch. Three training seeds per input: the report
# gives mean +- std over them and paired-bootstrap intervals of the differences. These are also the defaults of
# the detection section. Depth inputs take the paper's points: the scan's points first, filled up to N with
# points of the depth map (dense_policy sparse_fill); in training, half of their frustums (fill_dropout 0.5) are
# shown as the scan alone gives them, so that their detectors also read the scan's own frustums. The shipped weights
# pipeline/weights/detection/<input>/seed<k>.pt were produced with (see pipeline/weights/README.md):
#   OMP_NUM_THREADS=1 pipeline train detection --config configs/detection_default.yaml --input <input> --seed <k>
# and `make run` evaluates them with: pipeline run detection --split val
# Why at least 16: with at least 8, seed 2 of the sparse detector stopped at epoch 8 with its best at epoch 1
# (held-out box error 0.65) while seeds 0 and 1 found their best at epochs 13 and 12, after the lr had halved
# twice; judged on the held-out curves only.
# Why the two extra worlds: trained on the embedded world's 250 train frames alone, the held-out box error of
# the three sparse seeds' kept epochs was 0.346 / 0.621 / 0.659 (the training loss as low for all three: the
# network learnt that world's streets); with the 600 train frames of trainworlds 100 and 101 beside them
# (850 frames, 12,905 frustums at 2 per box: 1.3 times the 9,853 of 5 per box on 250 frames) it is
# 0.242 / 0.217 / 0.215 (held-out frames unchanged: the embedded world's last train drive).
# Why fill dropout 0.5 (decided on the held-out drive only, by a rule written down before the last two trainings
# ended; pipeline/weights/README.md): without it the depth inputs' detectors failed on the scan's own held-out
# frustums (box error there dense 0.461 / 0.297 / 0.433, dense_pp 0.295 / 0.272 / 0.307; the sparse detectors'
# 0.242 / 0.213 / 0.217); with it dense 0.318 / 0.249 / 0.223, dense_pp 0.216 / 0.265 / 0.177, while on their own
# held-out frustums dense_pp keeps its mean (0.274 both ways) and dense moves 0.315 -> 0.335.
name: detection_default
data:
  synth_preset: default
  synth_seed: 0
  # seeds of preset-trainworld renders whose train frames join the training (README, "Training that converges");
  # rendered on first use into data/synth/trainworld-seed<k> (about 8 minutes each on one worker)
  extra_train_worlds: [100, 101]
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
