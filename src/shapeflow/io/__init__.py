"""Stage 3, files: the run-file schema (NetCDF through xarray), checksums and atomic writes."""
