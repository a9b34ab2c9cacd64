"""dsecmod export: training shards (WebDataset), the RENet layout."""
