# DSEC-Detection's classes (tracks.npy class_id), with the DSEC-MOD class each maps onto.
name: dsec-det
description: DSEC-Detection (Gehrig and Scaramuzza), object_detections/left/tracks.npy
maps_to: dsec-mod
classes:
  - {id: 0, name: pedestrian, color: [255, 40, 40], maps_to: pedestrian}
  - {id: 1, name: rider, color: [255, 160, 0], maps_to: cyclist}
  - {id: 2, name: car, color: [0, 142, 255], maps_to: car}
  - {id: 3, name: bus, color: [120, 60, 255], maps_to: bus}
  - {id: 4, name: truck, color: [0, 60, 200], maps_to: truck}
  - {id: 5, name: bicycle, color: [255, 180, 60], maps_to: cyclist}
  - {id: 6, name: motorcycle, color: [255, 220, 0], maps_to: motorcyclist}
  - {id: 7, name: train, color: [180, 0, 255], maps_to: train}
