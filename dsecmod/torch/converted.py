"""`ConvertedClips`: a map-style Dataset straight over converted sequences (no export), for quick experiments.
Samples, keys and record contents are those of `dsecmod export shards` with png images: the same key frames
(`key_rows`: first frame of the clip, stride S) and the same labels/meta builders."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from torch.utils.data import Dataset

from dsecmod.converted import ConvertedSequence
from dsecmod.dsec.h5 import open_h5
from dsecmod.labels.canonical import read_labels_or_empty
from dsecmod.shardformat.sample import DEFAULT_CLIP, clip_labels, key_rows, sample_key, sample_meta
from dsecmod.shardformat.sources import labelled_sequences
from dsecmod.torch.clips import Clip, Transform, make_clip, sample_rng


class ConvertedClips(Dataset[Any]):  # Clips, or what the transform makes of them
    """Every clip of K frames (key frames every `stride` rows) of the labelled sequences under `root` in part
    `part` of split `split` (None: every part). Item i is a Clip, or `transform(clip, rng)`."""

    def __init__(
        self,
        root: str | Path,
        split: str = "dsec-mod",
        part: str | None = None,
        clip: int = DEFAULT_CLIP,
        stride: int = 1,
        transform: Transform | None = None,
        seed: int = 0,
    ) -> None:
        found = labelled_sequences(root, split)
        self.sequences = [s for s in found.sequences if part is None or found.parts[s.name] == part]
        self.parts = found.parts
        self.index = [(i, int(r)) for i, s in enumerate(self.sequences) for r in key_rows(s.frames.frame, clip, stride)]
        self.clip, self.transform, self.seed, self.epoch = clip, transform, seed, 0
        self._files: dict[int, h5py.File] = {}
        self._pid = -1
        self._labels = [read_labels_or_empty(s.folder) for s in self.sequences]

    def __len__(self) -> int:
        return len(self.index)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def _events_file(self, i: int) -> h5py.File:
        """events.h5 of sequence i, opened once per process (h5py handles do not survive a fork)."""
        if self._pid != os.getpid():
            self._files, self._pid = {}, os.getpid()
        if i not in self._files:
            self._files[i] = open_h5(self.sequences[i].events_path, "converted events")
        return self._files[i]

    def clip_at(self, item: int) -> Clip:
        i, row = self.index[item]
        seq: ConvertedSequence = self.sequences[i]
        rows = np.arange(row, row + self.clip)
        table, meta = self._labels[i]
        taxonomy = meta.taxonomy if meta else "dsec-mod"
        f = self._events_file(i)
        events = {w: f[w][row : row + self.clip] for w in sorted(seq.window_names)}
        frames = seq.frames.frame[rows]
        return make_clip(
            sample_key(seq.name, int(frames[0])),
            np.stack([seq.rgb(int(r)) for r in rows]),
            events,
            clip_labels(table, frames, taxonomy),
            sample_meta(seq, self.parts[seq.name], rows, seq.window_names),
        )

    def __getitem__(self, item: int) -> Any:
        clip = self.clip_at(item)
        return clip if self.transform is None else self.transform(clip, sample_rng(self.seed, self.epoch, clip.key))
