"""The bundled models as sanity baselines: training from shards, predictions, scoring, the synthetic sanity run."""
