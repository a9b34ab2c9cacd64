# A schedule and a narrow network that train in minutes on a CPU (sanity runs on synthetic data, not the paper).
model:
  width: 16
  head_channels: 64
  input_size: [96, 96]
train:
  lr: 1.0e-3
  lr_steps: [8]
  lr_decay: 0.1
  epochs: 10
  batch_size: 4
