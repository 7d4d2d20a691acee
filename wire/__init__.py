"""What the ground station (``gcs``) and the bundled vehicle (``sim``) agree on, written once.

A small neutral package both may import (``sim`` imports nothing of ``gcs``, and ``wire`` imports neither):
the clock protocol and its real-time implementations (:mod:`wire.clock`), MAVLink 2 framing of a datagram
(:mod:`wire.framing`), signing timestamps and key files (:mod:`wire.signing`), and the PX4-SITL-like port
plan of a vehicle instance (:mod:`wire.ports`). It depends on the standard library only.
"""
