"""The ``gcs`` command line: thin wrappers over library calls; the only place with files and clocks."""
