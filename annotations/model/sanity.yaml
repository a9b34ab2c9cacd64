# The sanity baselines (docs/baselines.md): the narrow network of cpu-fast, trained on 128x160 crops of half the
# frame (zoom 0.4-0.65: objects at the scale of prediction) and predicting whole frames at 256x320, where the
# synthetic street's small, distant road users stay a few output cells wide; 4 epochs of the six
# training sequences (1,184 steps): ~12 minutes on 2 CPU cores for RENet, ~4 for RGB-only.
model:
  width: 16
  head_channels: 64
  input_size: [256, 320]
train:
  lr: 1.0e-3
  lr_steps: [3]
  lr_decay: 0.1
  epochs: 4
  batch_size: 4
  crop_size: [128, 160]
  zoom: [0.4, 0.65]
  shuffle_buffer: 200
