"""Typed errors of the MAVLink link."""

from __future__ import annotations

from gcs.errors import GcsError
from gcs.exitcode import ExitCode


class LinkError(GcsError):
    """The link cannot be opened or used (bad connection string, socket error)."""

    exit_code = ExitCode.LINK


class LinkTimeout(LinkError):
    """Nothing (or not the expected answer) arrived in time."""

    exit_code = ExitCode.LINK_TIMEOUT


class CommandRejected(LinkError):
    """The vehicle answered a command with a result other than ACCEPTED."""

    exit_code = ExitCode.COMMAND_REJECTED

    def __init__(self, command: str, result: int, result_name: str) -> None:
        self.command = command
        self.result = result
        self.result_name = result_name
        super().__init__(f"{command} rejected by the vehicle: {result_name} ({result})")


class ParamNotSet(LinkError):
    """A PARAM_SET was answered, but the vehicle reports a different value (refused, clamped, read-only)."""

    exit_code = ExitCode.COMMAND_REJECTED

    def __init__(self, param_id: str, wanted: float, reported: float) -> None:
        self.param_id = param_id
        self.wanted = wanted
        self.reported = reported
        super().__init__(f"parameter {param_id}: set to {wanted:g}, the vehicle reports {reported:g}")


class ArmRefused(CommandRejected):
    """Arming refused (for good, or temporarily for too long), with the vehicle's own reasons: its recent
    STATUSTEXTs ("PreArm: …", "Arming denied: …") and PX4's EVENT ids (their text needs PX4's metadata)."""

    def __init__(self, rejection: CommandRejected, said: list[str], event_ids: list[int]) -> None:
        why = f"; the vehicle says: {' | '.join(said)}" if said else ""
        if event_ids:
            why += f"; its EVENTs: {', '.join(f'0x{eid:08x}' for eid in event_ids)}"
        LinkError.__init__(self, f"{rejection}{why}")
        self.command = rejection.command
        self.result = rejection.result
        self.result_name = rejection.result_name
        self.said = said
        self.event_ids = event_ids


class UnsupportedAutopilot(LinkError):
    """The heartbeat names an autopilot gcs cannot fly (neither PX4 nor ArduPilot)."""

    exit_code = ExitCode.PREFLIGHT

    def __init__(self, autopilot: int) -> None:
        self.autopilot = autopilot
        super().__init__("this flight needs a PX4 (OFFBOARD) or ArduPilot (GUIDED) vehicle; the heartbeat "
                         f"says autopilot {autopilot}")  # fmt: skip
