# The embedded default's F-PointNet detectors, sized for 2 CPU cores: F-PointNet v1 at width 0.25 with
# N = 256 frustum points and M = 128 object points (the paper's model is width 1.0, N 1024, M 512), trained
# 10 epochs on the synthetic world's train split (5 jittered frustums per box) with Adam 1e-3 halved every
# 4 epochs. These are also the defaults of the detection section. Depth inputs take the paper's
# points: the scan's points first, filled up to N with points of the depth map (dense_policy sparse_fill).
# The shipped weights pipeline/weights/detection/<input>.pt were produced with (one at a time, see
# pipeline/weights/detection/README.md):
#   OMP_NUM_THREADS=1 pipeline train detection --config configs/detection_default.yaml --input sparse
#   OMP_NUM_THREADS=1 pipeline train detection --config configs/detection_default.yaml --input dense
#   OMP_NUM_THREADS=1 pipeline train detection --config configs/detection_default.yaml --input dense_pp
# and `make run` evaluates them with: pipeline run detection --split val
name: detection_default
data:
  synth_preset: default
  synth_seed: 0
detection:
  inputs: [sparse, dense, dense_pp]
  dense_policy: sparse_fill
  width: 0.25
  n_points: 256
  m_points: 128
  epochs: 10
  batch_size: 32
  lr: 0.001
  lr_decay: 0.5
  decay_every: 4
  jitter: 0.1
  augment_per_box: 5
  min_box_height_px: 25.0
  min_points: 5
  seed: 0
  device: auto
