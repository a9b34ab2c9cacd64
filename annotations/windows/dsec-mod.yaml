# DSEC-MOD's three event windows per RGB frame (Zhou et al.): the exposure, twice the exposure, one frame
# interval. All end at the exposure end, so they nest.
name: dsec-mod
windows:
  - {name: exposure, anchor: exposure_end, duration: exposure}
  - {name: exposure2x, anchor: exposure_end, duration: 2*exposure}
  - {name: interval, anchor: exposure_end, duration: interval}
