"""The MAVLink link: transports from connection strings, a session with commands and parameters, rates."""

from gcs.link.errors import CommandRejected, LinkError, LinkTimeout, ParamNotSet
from gcs.link.rate import RateKeeper
from gcs.link.session import MavlinkSession, VehicleInfo, decode_param, encode_int_param
from gcs.link.transport import ConnectionSpec, open_transport, parse_connection

__all__ = [
    "CommandRejected",
    "ConnectionSpec",
    "LinkError",
    "LinkTimeout",
    "MavlinkSession",
    "ParamNotSet",
    "RateKeeper",
    "VehicleInfo",
    "decode_param",
    "encode_int_param",
    "open_transport",
    "parse_connection",
]
