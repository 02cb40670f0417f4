"""Stage 6, parameter sweeps: grids of points, executors (local pool, Dask), the resumable store."""
