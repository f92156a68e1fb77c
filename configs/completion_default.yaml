# The embedded default's completion model, sized for 2 CPU cores: a light DCU (width 0.125, ~0.76 M
# parameters) on 256x128 crops below the top 100 rows, with the paper's schedule compressed to 36 epochs
# (Adam 1e-3, halved every 6 epochs after 18). Everything else as the paper. The shipped weights
# pipeline/weights/completion_default.pt were produced with:
#   pipeline train completion --config configs/completion_default.yaml
name: completion_default
data:
  synth_preset: default
  synth_seed: 0
run:
  seed: 0
completion:
  width: 0.125
  rectification: true
  structural_loss: true
  residual: true
  rectify_threshold_m: 1.0
  loss_lambda: 1.0
  crop_h: 128
  crop_w: 256
  top_crop: 100
  batch_size: 4
  epochs: 36
  lr: 0.001
  lr_hold_epochs: 18
  lr_step_epochs: 6
  device: auto
