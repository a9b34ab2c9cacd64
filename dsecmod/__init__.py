"""dsecmod: build DSEC-MOD moving-object detection data from raw DSEC."""

__version__ = "0.1.0"  # the one place the version is written: pyproject.toml reads it from here
