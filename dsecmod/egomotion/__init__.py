"""Ego-motion from events: the camera's rotation, its speed over its height and each box's event flow.

`contrast` holds the contrast-maximisation kernels (Gallego et al. 2018), `ego` the rotation fit to background
cells, `road` the speed-to-height ratio and pitch correction from the road's events, `measure` the one pass over a
sequence that applies them per frame. It decides nothing about objects: `dsecmod.labels.motion` does, from this.
"""

from dsecmod.egomotion.contrast import best_flow, sharpness, sum_of_squares, vote
from dsecmod.egomotion.ego import EgoMotion, fit_ego_motion, rotational_basis, smoothed_rotation
from dsecmod.egomotion.measure import MeasureSettings, MotionMeasurement, measure_motion
from dsecmod.egomotion.road import best_ground_motion, ground_motion, ground_sharpness, speed_per_height

__all__ = [
    "EgoMotion",
    "MeasureSettings",
    "MotionMeasurement",
    "best_flow",
    "best_ground_motion",
    "fit_ego_motion",
    "ground_motion",
    "ground_sharpness",
    "measure_motion",
    "rotational_basis",
    "sharpness",
    "smoothed_rotation",
    "speed_per_height",
    "sum_of_squares",
    "vote",
]
