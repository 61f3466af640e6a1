"""Files: atomic writes and output-path checks (``files``), the provenance of every result
folder (``provenance``)."""
