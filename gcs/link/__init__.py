"""The MAVLink link: transports from connection strings, a session with commands and parameters, rates,
and each autopilot's procedures behind one protocol (gcs.link.autopilot)."""

from gcs.link.autopilot import Autopilot, autopilot_for
from gcs.link.errors import (
    ArmRefused,
    CommandRejected,
    LinkError,
    LinkTimeout,
    ParamNotSet,
    UnsupportedAutopilot,
)
from gcs.link.rate import RateKeeper
from gcs.link.session import MavlinkSession, VehicleInfo, decode_param, encode_int_param
from gcs.link.transport import ConnectionSpec, open_transport, parse_connection

__all__ = [
    "ArmRefused",
    "Autopilot",
    "CommandRejected",
    "ConnectionSpec",
    "LinkError",
    "LinkTimeout",
    "MavlinkSession",
    "ParamNotSet",
    "RateKeeper",
    "UnsupportedAutopilot",
    "VehicleInfo",
    "autopilot_for",
    "decode_param",
    "encode_int_param",
    "open_transport",
    "parse_connection",
]
