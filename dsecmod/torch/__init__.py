"""PyTorch data side (docs/torch.md): `Clip` records from WebDataset shards (`shards.ShardDataset`) or straight from
converted sequences (`converted.ConvertedClips`), clip-consistent augmentation (`augment`) and the model's batch
(`collate`). Imports inside are absolute, so `import torch` here is PyTorch."""
