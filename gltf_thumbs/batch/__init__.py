"""Whole libraries: ``coordinator`` (discovery, incremental rule, the run),
``worker`` (one model in a limited child process), ``engines`` (local
processes or a Dask cluster), ``index`` (the SQLite index)."""
