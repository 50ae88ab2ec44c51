"""What a run produces: the log and its HDF5 writer (``log``), the summary metrics and their
names and units (``metrics``), the validity monitors (``monitors``), safe output targets and
atomic writes (``outputs``) and CSV export (``export``)."""
