"""The MAVLink procedures PX4 and ArduPilot share (gcs.link.px4 and gcs.link.ardupilot use them).

- :class:`Step`: a procedure the flight polls between its own work instead of waiting for it — each
  ``poll()`` sends what is due, checks the answer and says whether it is done. The flight keeps streaming
  setpoints (or reading telemetry) between polls.
- :class:`CommandStep`: a COMMAND_LONG sent while the setpoints keep streaming (a mode switch, a land
  command), re-sent until answered, done when the heartbeat shows its effect (today's ``send_command`` /
  ``ack_for`` pattern of the session).
- :class:`Arming`: arm, asked again while the vehicle answers TEMPORARILY_REJECTED; a refusal carries the
  vehicle's own reasons.
- :func:`write_param`: a parameter set for the flight, confirmed by the vehicle's answer.
- :class:`OffboardLoss`, :class:`AttitudeLag`: what an autopilot's parameters say that the flight needs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from gcs.clock import Clock
from gcs.link import mav
from gcs.link.errors import ArmRefused, CommandRejected

if TYPE_CHECKING:
    from gcs.link.session import MavlinkSession, VehicleInfo

RESEND_S = 0.5  # an unanswered command sent while streaming goes again this often
ARM_RETRY_S = 15.0  # a temporarily rejected arm is asked again for this long
ARM_RETRY_PERIOD_S = 1.0
ARM_REASON_WAIT_S = 0.5  # after a refusal: the reason may follow the ACK
ARM_REASONS_BEFORE_S = 1.0  # reasons said this long before the first arm are this refusal's too
ARM_REASONS_SHOWN = 5


class Step(Protocol):
    @property
    def due_s(self) -> float:
        """The flight clock's time of its next send or decision (−inf: none scheduled): a flight waiting
        on the step alone need not poll it sooner."""
        ...

    def poll(self) -> bool:
        """Advance: send or re-send what is due, check the answer; True once done. Raises the link's typed
        errors (:class:`~gcs.link.errors.CommandRejected`, ...) when the vehicle refuses."""
        ...


class CommandStep:
    """COMMAND_LONG ``command`` while the flight keeps streaming: sent at the first poll and again every
    ``RESEND_S`` until answered, done once the heartbeat shows ``reached``; a refusal raises
    :class:`CommandRejected` named ``what``. PX4 leaves OFFBOARD the moment setpoints stop
    (``COM_OF_LOSS_T``), so a command that blocked for its ACK on a lossy link would trip that failsafe by
    itself."""

    def __init__(
        self,
        session: MavlinkSession,
        clock: Clock,
        command: int,
        params: tuple[float, ...],
        what: str,
        reached: Callable[[VehicleInfo], bool],
    ) -> None:
        self.s = session
        self.clock = clock
        self.command = command
        self.params = params
        self.what = what
        self.reached = reached
        self._sent_at_s: float | None = None

    @property
    def due_s(self) -> float:
        return -math.inf if self._sent_at_s is None else self._sent_at_s + RESEND_S

    def poll(self) -> bool:
        if self._sent_at_s is None:
            self.s.latest.pop("COMMAND_ACK", None)  # an answer to an earlier command is not this one's
        result = self.s.ack_for(self.command)
        if result is not None and result != mav.MAV_RESULT_ACCEPTED:
            raise CommandRejected(self.what, result, mav.result_name(result))
        v = self.s.vehicle
        if v is not None and self.reached(v):
            return True
        now = self.clock.monotonic()
        if result is None and (self._sent_at_s is None or now - self._sent_at_s > RESEND_S):
            self.s.send_command(self.command, *self.params)
            self._sent_at_s = now
        return False


class Arming:
    """Arm (the session's ``arm``: COMPONENT_ARM_DISARM, confirmed by the heartbeat).

    "Temporarily rejected" is a check the vehicle expects to pass soon (measured: PX4 SIH refused with
    "Preflight Fail: Yaw estimate error" right after landing the flight before, its pre-arm bit set): asked
    again every ``ARM_RETRY_PERIOD_S`` for up to ``ARM_RETRY_S``. Any other refusal, or one that lasts,
    raises :class:`ArmRefused` with the vehicle's own reasons — its STATUSTEXTs and PX4's EVENT ids since a
    second before the first try, gathered for ``ARM_REASON_WAIT_S`` after the answer."""

    def __init__(self, session: MavlinkSession, clock: Clock) -> None:
        self.s = session
        self.clock = clock
        now = clock.monotonic()
        self.since_s = now - ARM_REASONS_BEFORE_S
        self.retry_until_s = now + ARM_RETRY_S
        self._next_try_s = now
        self._refusal: tuple[CommandRejected, float] | None = None

    @property
    def due_s(self) -> float:
        """The next try, or the end of the wait for the refusal's reasons."""
        return self._next_try_s if self._refusal is None else self._refusal[1] + ARM_REASON_WAIT_S

    def poll(self) -> bool:
        now = self.clock.monotonic()
        if self._refusal is not None:
            exc, at_s = self._refusal
            if now - at_s < ARM_REASON_WAIT_S:
                return False
            raise self._refused(exc)
        if now < self._next_try_s:
            return False
        try:
            self.s.arm()
            return True
        except CommandRejected as exc:
            now = self.clock.monotonic()
            temporary = exc.result == mav.MAV_RESULT_TEMPORARILY_REJECTED
            if temporary and now < self.retry_until_s:
                self._next_try_s = now + ARM_RETRY_PERIOD_S
            else:
                self._refusal = (exc, now)
            return False

    def _refused(self, exc: CommandRejected) -> ArmRefused:
        said = self.s.recent_statustext(self.since_s)[-ARM_REASONS_SHOWN:]
        ids = list(dict.fromkeys(eid for t, eid, _ in self.s.events if t >= self.since_s))
        refused = ArmRefused(exc, said, ids)
        refused.__cause__ = exc
        return refused


def write_param(session: MavlinkSession, name: str, value: float, is_int: bool) -> float:
    """PARAM_SET as an INT32 or a REAL32, confirmed by the value the vehicle answers (re-sent on silence)."""
    kind = mav.MAV_PARAM_TYPE_INT32 if is_int else mav.MAV_PARAM_TYPE_REAL32
    return session.set_param(name, value, param_type=kind, retries=5, timeout_s=0.5)


@dataclass(frozen=True)
class OffboardLoss:
    """How long the autopilot lets setpoints stop before its offboard-loss failsafe: ``param`` as read, or
    the autopilot's default when it was not readable (``read`` False)."""

    param: str
    timeout_s: float
    read: bool


@dataclass(frozen=True)
class AttitudeLag:
    """How late the autopilot's tilt follows an attitude setpoint (s), from its gains ``params``."""

    lag_s: float
    params: tuple[str, ...]
