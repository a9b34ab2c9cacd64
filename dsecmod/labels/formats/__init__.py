"""Label formats: one module per format, each with `read(src, sequence, taxonomy) -> ImportResult` and/or
`write(sets, out, taxonomy) -> list[str]` (the warnings: what the format cannot hold)."""
