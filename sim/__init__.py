"""The bundled vehicle: the paper's quadrotor behind a PX4-like MAVLink endpoint.

Imports nothing from ``gcs``; it talks to the ground station only through MAVLink bytes.
"""
