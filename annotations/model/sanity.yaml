# The sanity baselines (docs/baselines.md): the narrow network of cpu-fast at 128x160 (objects of the synthetic
# street stay a few output cells wide), a schedule long enough to learn in ~20 CPU minutes per model.
model:
  width: 16
  head_channels: 64
  input_size: [128, 160]
train:
  lr: 1.0e-3
  lr_steps: [10]
  lr_decay: 0.1
  epochs: 14
  batch_size: 4
