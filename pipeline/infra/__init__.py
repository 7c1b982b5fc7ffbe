"""Infrastructure every layer may use: exit codes and errors (``errors``), atomic writes, locks and
temporary files (``artifacts``), run provenance, the CSV schema (``schema``), the parallel runner for
studies (``parallel``: local process pool, or Dask when a cluster is given), repository paths, and the
plotting defaults shared by every figure. Nothing here knows the paper."""
