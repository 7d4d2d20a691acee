"""Test rigs for gcs: what tests, scripts and benchmarks run the product and its vehicles with.

Not part of the product: ``pip install`` ships only ``gcs`` and ``sim`` (pyproject.toml), and nothing
under gcs/ or sim/ imports this package (tests/unit/test_package_boundary.py). It is importable from the
repository's root: pytest puts the root on ``sys.path`` (``pythonpath = ["."]``), the scripts insert it.

- :mod:`rig.ports`: the bundled vehicle's per-instance UDP ports, free instances and free ports;
- :mod:`rig.procs`: ``gcs`` subprocesses (the bundled vehicle, ``gcs fly``) started and stopped;
- :mod:`rig.watch`: a second ground station's view of a vehicle on its GCS link;
- :mod:`rig.flights`: flights through the fault relay (docs/reliability-link.md);
- :mod:`rig.hostile`: hostile datagrams and flights under attack (docs/reliability-hostile.md);
- :mod:`rig.sitl`: the real autopilots' SITLs (ArduCopter, PX4 with SIH), started and stopped;
- :mod:`rig.fuzz_missions`, :mod:`rig.planner_robustness`: generated missions and their checks, for
  ``scripts/`` (the large runs) and the tests (bounded runs).
"""
