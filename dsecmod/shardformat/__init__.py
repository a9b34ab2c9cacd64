"""The shard sample format, the one schema of what `dsecmod export shards` writes and every reader (the torch
datasets, tools, `export verify`) reads: the members of a frame sample and their codecs (`images`, `chunks`), the
typed labels.json / meta.json records (`records`), which rows make a clip and how clips are assembled (`sample`),
the shard reader (`reader`, over `tar`), index.json (`manifest`) and the labelled sequences an export is made of
(`sources`). This package imports nothing heavy itself: the command line reads `images.IMAGE_FORMATS`."""
