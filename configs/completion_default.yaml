# The embedded default's completion model, sized for 2 CPU cores (about 1.5 h there alone): a DCU at width 0.25
# (3.0 M parameters) on 256x128 crops below the top 100 rows, one crop per frame and epoch, batch 4, Adam 1e-3
# for 12 epochs, then halved every 3, 24 epochs. Training frames: the embedded world's train drives 1-5 (250
# frames) and the train frames of two more streets, preset-trainworld seeds 100 and 101 (600 frames, rendered on
# first use): on the embedded world alone the held-out error stopped falling at epoch 19 (1112 mm RMSE), and the
# detectors' held-out error showed the same lesson (one world's streets are learnt, not depth). The depth loss is
# the paper's L2 plus an L1 term of weight 1 m (depth_l1_weight_m): with L2 alone the unit was worse than the
# pseudo depth near the car (MAE within 10 m 169 vs 61 mm), where L2 gives small errors almost no weight. The
# last train drive of the embedded world (50 frames) is held out: the learning curve (RMSE / MAE / iRMSE on 8 of
# its frames after every epoch) is measured there, never on val. Everything else as the paper. Why these values:
# pipeline/weights/README.md. The shipped pipeline/weights/completion_default.pt was produced with:
#   OMP_NUM_THREADS=2 pipeline train completion --config configs/completion_default.yaml
name: completion_default
data:
  synth_preset: default
  synth_seed: 0
  # seeds of preset-trainworld renders whose train frames join the training (never held out)
  extra_train_worlds: [100, 101]
run:
  seed: 0
completion:
  width: 0.25
  rectification: true
  structural_loss: true
  residual: true
  rectify_threshold_m: 1.0
  loss_lambda: 1.0
  depth_l1_weight_m: 1.0
  crop_h: 128
  crop_w: 256
  top_crop: 100
  crops_per_frame: 1
  batch_size: 4
  epochs: 24
  lr: 0.001
  lr_hold_epochs: 12
  lr_step_epochs: 3
  holdout_drives: 1
  holdout_eval_frames: 8
  min_depth_m: 2.0
  device: auto
