# The windows of the RENet release's event images: fixed 15, 30 and 50 ms ending at the image timestamp.
name: renet-release
windows:
  - {name: w15ms, anchor: image_time, duration: 15ms}
  - {name: w30ms, anchor: image_time, duration: 30ms}
  - {name: w50ms, anchor: image_time, duration: 50ms}
