# DenseLiDAR as the paper trains it (section III-C): one full-width DCU (~48 M parameters), 512x256 crops
# below the top 100 rows, batch 12, Adam 1e-3 halved every 5 epochs after 10, 25 epochs, lambda 1.
# The last train drive is held out for the learning curve. Meant for a GPU (bf16 autocast); on a real KITTI
# tree: --data /path/to/kitti (depth_completion layout), where min_depth_m may be set to the sensor's.
name: completion_paper
completion:
  width: 1.0
  rectification: true
  structural_loss: true
  residual: true
  rectify_threshold_m: 1.0
  loss_lambda: 1.0
  crop_h: 256
  crop_w: 512
  top_crop: 100
  batch_size: 12
  epochs: 25
  lr: 0.001
  lr_hold_epochs: 10
  lr_step_epochs: 5
  holdout_drives: 1
  holdout_eval_frames: 8
  min_depth_m: 2.0
  loader_workers: 4
  device: auto
