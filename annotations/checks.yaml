# Thresholds of `dsecmod labels check` (dsecmod/labels/check/). A user file given with --config overlays these
# keys; an unknown key is an error. Pixel values are in the labels' frame (labels.yaml frame_space, 640x480).

# --- boxes -----------------------------------------------------------------------------------------------------
box_outside_tolerance_px: 2.0     # box-outside: a corner further than this outside [0, W] x [0, H]
min_box_w_px: 2.0                 # box-degenerate: narrower than this (the release's narrowest box is 2 px)
min_box_h_px: 3.0                 # box-degenerate: lower than this (the release's lowest box is 3 px)
duplicate_iou: 0.9                # near-duplicate: IoU above this between boxes of two tracks in one frame

# --- tracks ----------------------------------------------------------------------------------------------------
min_track_frames: 15              # track-short: moving tracks with fewer frames (the release has no tube under 15)
max_track_gap_frames: 0           # track-gap: missing frames inside a track tolerated (0: tubes are contiguous)
jump_min_iou: 0.3                 # track-jump: IoU below this between consecutive boxes of a track
jump_max_size_ratio: 2.0          # track-resize: box area changes by more than this factor between consecutive boxes

# --- sequences -------------------------------------------------------------------------------------------------
min_moving_classes: 3             # few-moving-classes: DSEC-MOD has at least 3 moving classes per sequence
split: dsec-mod                   # split-overlap: the split of annotations/splits/ to check against

# --- events (only with a raw sequence or a converted folder) ---------------------------------------------------
event_window: interval            # window of the dsec-mod preset (exposure, exposure2x, interval) whose events count
empty_box_max_active_fraction: 0.02  # box-no-events: a moving box with at most this fraction of its pixels
                                     # holding an event in the window (a fraction, not a count: hot pixels
                                     # cannot hide an empty box)
missed_cell_px: 8                 # missed-cluster: events are counted on a grid of cells of this size
missed_background_frames: 20      # background of a cell: its counts in up to this many frames before and after,
                                  # leaving out the frames where a box (of frame f-1, f or f+1) touches it
missed_background_percentile: 90  # ... and taking this percentile of them (ego motion sweeps edges over cells)
missed_ratio: 1.5                 # a cell is dense when its count exceeds missed_ratio x background ...
missed_min_excess_per_px: 1.0     # ... plus this many events per pixel
missed_cluster_min_events: 8000   # a cluster of dense cells is reported with at least this many events above the
                                  # background ...
missed_cluster_min_area_px: 2048  # ... and at least this area; clusters touching a box of frame f or f-1 are not
                                  # reported

# --- motion (only with the raw events: --sequence, or --converted whose source is still there) ----------------
motion_labelled_fraction: 0.5     # moving-looks-static / static-looks-moving: a track is labelled moving when at
                                  # least this fraction of its boxes is (else labelled static)
motion_threshold: 3.5             # labels motion decides a track moving when its score exceeds this, static when
                                  # below (the default of `labels motion`, MotionConfig.threshold) ...
motion_uncertain_band: 0.1        # ... and uncertain (no finding) within this log ratio of it (its uncertain_band)
