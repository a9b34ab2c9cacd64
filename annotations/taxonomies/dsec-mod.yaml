# The eight moving-object classes of the DSEC-MOD paper (Zhou et al., RENet). Order defines class ids.
name: dsec-mod
description: DSEC-MOD moving-object classes (paper taxonomy)
classes:
  - {id: 0, name: car, color: [0, 142, 255]}
  - {id: 1, name: truck, color: [0, 60, 200]}
  - {id: 2, name: bus, color: [120, 60, 255]}
  - {id: 3, name: train, color: [180, 0, 255]}
  - {id: 4, name: pedestrian, color: [255, 40, 40]}
  - {id: 5, name: cyclist, color: [255, 160, 0]}
  - {id: 6, name: motorcyclist, color: [255, 220, 0]}
  - {id: 7, name: others, color: [0, 200, 120]}
