"""Raw DSEC, read exactly as it lies on disk (and written in the same format)."""

from dsecmod.dsec.calibration import Calibration, Camera, read_calibration, write_calibration
from dsecmod.dsec.events import EventStream, EventWriter, write_events
from dsecmod.dsec.frames import FrameTiming, read_frame_timing
from dsecmod.dsec.rectify import RectifyMap
from dsecmod.dsec.sequence import Sequence, SequenceSummary
from dsecmod.events.record import Events

__all__ = [
    "Calibration",
    "Camera",
    "EventStream",
    "EventWriter",
    "Events",
    "FrameTiming",
    "RectifyMap",
    "Sequence",
    "SequenceSummary",
    "read_calibration",
    "read_frame_timing",
    "write_calibration",
    "write_events",
]
