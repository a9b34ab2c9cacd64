# The sanity baselines (docs/baselines.md): the narrow network of cpu-fast, trained on 128x160 crops of half the
# frame (zoom 0.4-0.65: objects at the scale of prediction) and predicting whole frames at 256x320, where the
# synthetic street's small, distant road users stay a few output cells wide; 8 epochs of the six
# training sequences: ~20 CPU minutes for RENet, ~9 for RGB-only.
model:
  width: 16
  head_channels: 64
  input_size: [256, 320]
train:
  lr: 1.0e-3
  lr_steps: [6]
  lr_decay: 0.1
  epochs: 8
  batch_size: 4
  crop_size: [128, 160]
  zoom: [0.4, 0.65]
  shuffle_buffer: 200
