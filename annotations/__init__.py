"""Data the code loads: taxonomies, splits, illumination (YAML)."""
