# The embedded default's SLAM experiment (the paper's section VI-C, Table 6) on the synthetic world:
#   pipeline run slam --seq 00 --config configs/slam_default.yaml
# ORB-SLAM3 (pyorbslam3) monocular, stereo and RGB-D with sparse LiDAR depth and DenseLiDAR depth before and
# after post-processing; 5 runs per mode on CPU (the paper used 25); ORB-SLAM2's KITTI settings for the ORB
# extractor and ThDepth; frames fed at the sequence's rate as ORB-SLAM's KITTI examples do. The vocabulary is
# the project's own DBoW2 tree (k 10, L 6, like ORBvoc.txt) built once from the synthetic world's other sequence and cached;
# give ORB-SLAM's ORBvoc.txt with slam.vocabulary (or $PYORBSLAM3_VOCAB) to use that instead.
name: slam_default
data:
  synth_preset: default
  synth_seed: 0
completion:
  # the shipped weights (pipeline/weights/completion_default.pt) are used when this is null
  weights: null
  device: auto
  pp_mode: dynamic
slam:
  vocabulary: null
  vocab_k: 10
  vocab_levels: 6
  vocab_images: 60
  vocab_seed: 0
  runs: 5
  modes: [mono, stereo, rgbd_sparse, rgbd_dense, rgbd_dense_pp]
  max_lost_frac: 0.2
  timeout_s: 3600.0
  pace: true
  pace_factor: 1.0
  n_features: 2000
  scale_factor: 1.2
  n_levels: 8
  ini_th_fast: 20
  min_th_fast: 7
  th_depth: 35.0
  th_far_points: null
  settings_file: null
  max_frames: null
