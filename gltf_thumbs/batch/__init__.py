"""Whole libraries: ``coordinator`` (discovery, incremental rule, the run),
``settings`` (the settings dict hashed and sent to workers), ``worker`` (one
model in a limited child process), ``engines`` (local processes or a Dask
cluster), ``index`` (the SQLite index)."""
