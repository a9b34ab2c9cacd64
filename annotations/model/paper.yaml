# The paper's schedule (RENet, as MOC): Adam 5e-4, x0.1 at epochs 10 and 15, 30 epochs, batch 7, K = 3, 288x288.
model:
  K: 3
  input_size: [288, 288]
train:
  lr: 5.0e-4
  lr_steps: [10, 15]
  lr_decay: 0.1
  epochs: 30
  batch_size: 7
