"""Batch parameter sweeps: sweep files, a process pool or Dask cluster, resumable results (issue 6)."""
