"""The ``gcs`` command line: thin wrappers over library calls; the only place that touches files and clocks."""
