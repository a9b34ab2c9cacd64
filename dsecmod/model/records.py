"""The decoder's tubelet arrays as the evaluation's tubelet table (dsecmod.evaluation.predictions)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dsecmod.evaluation.predictions import empty_tubelets


def tubelet_records(tubelets: np.ndarray, sequence: str, start_frame: int, classes: Sequence[str]) -> np.ndarray:
    """(N, 4K + 2) tubelets of the clip starting at `start_frame` (0-based, as labels.csv), boxes already in the
    labels' frame (decode.tubelets_to_original) -> a `tubelet_dtype(K)` table; class index -> `classes` name
    (the model's taxonomy: load_taxonomy(config.taxonomy).classes)."""
    n = len(tubelets)
    k = (tubelets.shape[1] - 2) // 4
    table = empty_tubelets(k, n)
    table["sequence"] = sequence
    table["start_frame"] = start_frame
    table["boxes"] = tubelets[:, : 4 * k].reshape(n, k, 4)
    table["score"] = tubelets[:, 4 * k]
    table["class"] = [classes[int(c)] for c in tubelets[:, 4 * k + 1]]
    return table
