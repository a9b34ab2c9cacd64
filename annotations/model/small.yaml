# The small reference RENet: ResNet-18 for both streams, 288x288, K = 3, class-agnostic (the release's one class).
model:
  name: renet
  streams: both  # rgb, events or both
  fusion_stage: every_stage  # none (one stream), input, output or every_stage
  fusion_module: bdc  # none, concat, se, cbam, eca, cross_attention or bdc
  rgb_depth: 18
  event_depth: 18
  width: 64
  K: 3
  input_size: [288, 288]
  windows: 3
  event_channels: 2
  taxonomy: moving
  etma: true
  channel_attention: true
  spatial_attention: true
  head_channels: 256
  max_objects: 32
  down_ratio: 4
