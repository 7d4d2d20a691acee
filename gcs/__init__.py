"""gcs: waypoint missions to minimum-snap trajectories, flown over MAVLink."""

__version__ = "0.1.0"
