"""The harness: sweeps expanded into cases, solved (here, on a process pool or a Dask cluster) and stored."""
