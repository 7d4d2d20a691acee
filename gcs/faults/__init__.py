"""Fault tooling: a seeded fault-injecting UDP relay between gcs and a vehicle (loss, delay, jitter,
duplication, reordering, corruption), for tests, scripts and ``gcs relay`` (:mod:`gcs.faults.relay`), and
flights through it with the bundled vehicle (:mod:`gcs.faults.flights`, docs/reliability-link.md)."""

from gcs.faults.relay import (
    ChannelCounters,
    FaultChannel,
    Faults,
    FaultSpecError,
    Relay,
    RelayError,
    RelayStats,
    parse_address,
    parse_faults,
)

__all__ = [
    "ChannelCounters",
    "FaultChannel",
    "FaultSpecError",
    "Faults",
    "Relay",
    "RelayError",
    "RelayStats",
    "parse_address",
    "parse_faults",
]
