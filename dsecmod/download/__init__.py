"""dsecmod download: the DSEC files DSEC-MOD needs, fetched resumably from the official server or a mirror."""
