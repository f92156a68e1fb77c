# The indoor study (the paper's Table 7, NYUv2): the default config of `pipeline run indoor`.
#
# Training choice: Table 7 has seven sample counts and two methods, fourteen trainings if each count had its
# own model; the paper does not say how it trained per count. Here ONE model per method is trained, on crops
# whose number of sampled points is drawn log-uniformly from [indoor.train_samples_min, train_samples_max]
# = [100, 10000] (drawn over the whole frame, so a count is the same density as at evaluation), and that model
# is evaluated at every count.
#
# The methods set their own switches: denselidar = rectification + structural loss + residual (the paper's
# unit), dcu = all three off (run ablation's baseline; the stand-in for DeepLiDAR). The completion switches
# below are therefore not listed. Indoor adaptations (pipeline/completion/indoor.py): no top crop, depths
# to 10 m, prediction floor 0.1 m, the dense GT as pseudo GT, IP-Basic's fill adapted to uniform samples.
#
# Size and schedule, for 2 CPU cores (a GPU, if present, is used with bf16 autocast): width 0.125 (760 k
# parameters, 3.1 MB per checkpoint, so the two shipped models take about 6.3 MB together), 224x304 crops
# (22 % of a 480x640 frame; they fit the ma protocol's 228x304 too), batch 8, one crop per frame and epoch.
# Measured on the 2-core development machine (torch on 1 thread, the cores shared with two 1-thread detector
# trainings): a training step takes 2.83 s (denselidar; dcu 2.78 s) plus 0.23 s to prepare its 8 samples
# (29 ms each: sampling, pseudo depth and rectification on the full frame), 3.07 s in all. The embedded
# world's 963 train frames less the 18 held out give 119 steps an epoch, 365 s, plus about 25 s of precise BN
# and the held-out curve: 6 epochs are about 40 minutes per method (Adam 1e-3 for 3 epochs, then halved every
# epoch). Scoring one 480x640 frame at the 7 counts (2 methods and the pseudo depth) took 4.7 s, so the 486
# val frames take about 40 minutes (ma protocol: 1.1 s a frame); --max-frames N scores fewer.
# To train: pipeline run indoor --train (writes results/indoor/train/paper/<method>/model.pt). The two units
# trained so on the embedded world ship as pipeline/weights/indoor_{denselidar,dcu}.pt, the default of run indoor
# (how they were trained: pipeline/weights/README.md).
name: indoor_default
data:
  synth_preset: indoor
  synth_seed: 0
run:
  seed: 0
completion:
  width: 0.125
  rectify_threshold_m: 1.0
  loss_lambda: 1.0
  crop_h: 224
  crop_w: 304
  top_crop: 0
  crops_per_frame: 1
  batch_size: 8
  epochs: 6
  lr: 0.001
  lr_hold_epochs: 3
  lr_step_epochs: 1
  holdout_drives: 0
  holdout_eval_frames: 18
  bn_recompute_batches: 16
  min_depth_m: 0.1
  device: auto
indoor:
  protocol: paper
  samples: [100, 300, 500, 1000, 3000, 5000, 10000]
  train_samples_min: 100
  train_samples_max: 10000
  max_depth_m: 10.0
  holdout_frames: 18
  holdout_samples: 500
