"""The flight's preflight steps: telemetry streams, readiness, flight parameters, the origin, hover thrust.

Each takes the :class:`~gcs.offboard.flight.Flight` it prepares (its session, clock, options and summary) and
raises ``FlightAborted`` (exit 13) with the reason when the vehicle cannot be flown: nothing has moved yet.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gcs.exitcode import ExitCode
from gcs.link.errors import LinkError
from gcs.link.streams import Stream
from gcs.offboard.aborted import FlightAborted

if TYPE_CHECKING:
    from gcs.offboard.flight import Flight

SHORT_STREAM_TRIES = 4  # a needed stream still short after this many requests (1 s apart) is refused
STATUS_PERIOD_S = 1.0
GROUND_SAMPLES = 25  # reported positions averaged for the ground height (half a second at 50 Hz)
HOVER_STILL_MPS = 0.15  # the hover thrust is measured only while the vehicle is this still


def _aborted(flight: Flight, message: str) -> Exception:
    flight.event("error", message)
    return FlightAborted(message, ExitCode.PREFLIGHT)


def request_streams(flight: Flight) -> None:
    """Every message the flight uses, asked for the autopilot's way (gcs.link.streams: SET_MESSAGE_INTERVAL;
    ArduPilot's REQUEST_DATA_STREAM groups for those it refuses). An unanswered request is not fatal here:
    the rates that arrive are what counts (:func:`wait_ready`)."""
    mon = flight.streams
    flight.autopilot.request_streams(mon)
    if mon.refused:
        flight.event("info", f"message intervals refused or unanswered: {sorted(mon.refused)}")


def ask_again(flight: Flight, due: list[Stream]) -> None:
    """Ask again for streams that fell short, without waiting for an answer (the flight may be streaming)."""
    mon = flight.streams
    for st in due:
        flight.event("warning", f"{st.name} at {mon.rate_hz(st.name):.1f} Hz: asked again")
    flight.autopilot.ask_again(mon, due)


def wait_ready(flight: Flight) -> None:
    """Wait, up to ``ready_timeout_s``, until the vehicle can arm (its autopilot's readiness check,
    gcs.link.readiness) and every needed stream arrives at its rate; what is still missing is shown meanwhile
    and is the error at the end."""
    mon, clock = flight.streams, flight.clock
    start = clock.monotonic()
    deadline = start + flight.o.ready_timeout_s
    next_status = start
    ready = flight.autopilot.readiness(start)
    tries = {st.name: 1 for st in mon.streams}
    while True:
        flight._drain(0.05)
        flight._check_link()
        now = clock.monotonic()
        settled = now - start >= 1.0  # a rate needs arrivals to be measured
        short = mon.short() if settled else []
        for st in mon.due_again() if settled else []:
            tries[st.name] += mon.seen(st.name)  # one that never came is the vehicle not ready yet
            if tries[st.name] > SHORT_STREAM_TRIES:
                raise _aborted(flight, f"{st.name} arrives at {mon.rate_hz(st.name):.1f} Hz after asking "
                               f"{SHORT_STREAM_TRIES} times for {st.request_hz:g} Hz; the flight needs "
                               f"{st.min_hz:g} Hz or more (a router in between with slower streams? raise "
                               "them, or connect to the vehicle directly)")  # fmt: skip
            ask_again(flight, [st])
        lacking = ready.poll()  # PX4 left in OFFBOARD is asked for HOLD meanwhile (gcs.link.px4)
        lacking += [f"{st.name} at {st.min_hz:g} Hz (now {mon.rate_hz(st.name):.1f})" for st in short
                    if mon.seen(st.name)]  # fmt: skip
        if settled and not lacking and not short:
            break
        if now >= next_status:
            next_status = now + STATUS_PERIOD_S
            flight.status(f"waiting for the vehicle ({now - start:4.0f} s): {'; '.join(lacking) or 'rates'}")
        if now > deadline:
            raise _aborted(flight, f"the vehicle was not ready to arm within {flight.o.ready_timeout_s:g} s: "
                           f"still waiting for {'; '.join(lacking)}")  # fmt: skip
    flight.summary.streams_hz = mon.rates()
    flight.event("info", f"vehicle ready after {clock.monotonic() - start:.1f} s; telemetry "
                 f"{flight.summary.streams_hz}")  # fmt: skip


def set_flight_params(flight: Flight) -> None:
    """The failsafes (and ArduPilot's attitude-thrust option) for the flight: gcs.link.flight_params."""
    fp = flight.flight_params

    def read(name: str) -> float:
        return flight.s.read_param(name, retries=3, timeout_s=0.5)

    try:
        changes = flight.autopilot.flight_param_changes(read, fp, attitude=flight.o.mode == "attitude",
                                                        failsafe=flight.o.failsafe)  # fmt: skip
        fp.apply(changes, flight._write_param)
    except LinkError as exc:
        flight.summary.flight_params = fp.as_dict()
        raise _aborted(flight, f"flight parameters: {exc} (--failsafe keep flies with the vehicle's own "
                       "failsafes)") from exc  # fmt: skip
    for note in fp.notes:
        flight.event("info", f"flight parameters: {note}")
    flight.summary.params.update(fp.before)
    flight.summary.flight_params = fp.as_dict()


def set_origin(flight: Flight) -> None:
    """The mission origin: the local origin horizontally, the ground the vehicle stands on vertically (the
    mean of its last reported heights), so mission heights are above the arming point. The filter starts
    again in the new frame."""
    raw = list(flight.raw_positions)[-GROUND_SAMPLES:]
    if not raw:
        raise _aborted(flight, "no position reported before arming")
    ground_z = float(np.mean([p[2] for p in raw]))
    # x, y: the local origin, moved by any estimator reset seen since (Flight._follow_reset)
    flight.origin_ned = np.array([flight.origin_ned[0], flight.origin_ned[1], ground_z])
    flight.summary.origin_ned_m = flight.origin_ned.tolist()
    flight.filter = flight.new_filter()
    flight._wait(lambda: flight.filter.updates > 3, 5.0, "a position estimate after setting the origin")
    if abs(ground_z) > 0.05:
        flight.event("info", f"mission heights are above the ground the vehicle stands on: its local z there "
                     f"is {ground_z:+.2f} m")  # fmt: skip


def calibrate_hover(flight: Flight) -> None:
    """Attitude mode: the hover thrust and the steady disturbance measured in the autopilot's own hover after
    take-off. Both autopilots (and the bundled vehicle) stream their attitude and thrust setpoint
    (ATTITUDE_TARGET, the same normalised thrust gcs sends) while they hold: while the vehicle is still, the
    vertical part of that thrust is the thrust that holds this vehicle today (PX4 SIH: 0.487-0.490 where
    MPC_THR_HOVER says 0.5; ArduCopter SITL 0.37 where a fresh MOT_THST_HOVER says 0.39, learnt only slowly
    in flight), and the tilt it holds is the horizontal force it leans against (wind): the disturbance
    observer starts from it instead of learning it after gcs takes over. Medians over
    ``calibrate_hover_s``; without the stream the parameter's value is flown and the observer starts from
    no disturbance."""
    if flight.o.calibrate_hover_s <= 0:
        return
    flight.status("measuring the hover thrust")
    samples: list[tuple[float, float, float]] = []  # thrust · (vertical, north, east) of body −z
    last = first = flight.s.latest.get("ATTITUDE_TARGET")
    start = flight.clock.monotonic()
    end = start + 4.0 * flight.o.calibrate_hover_s  # bounded: stillness may not come
    while flight.clock.monotonic() < end and len(samples) < 20 * flight.o.calibrate_hover_s:
        flight._drain(0.05)
        flight._check_link()
        msg = flight.s.latest.get("ATTITUDE_TARGET")
        if msg is first and flight.clock.monotonic() - start > 1.0:
            break  # the vehicle does not stream its thrust setpoint here
        _, vel = flight.estimate_now()
        if msg is not None and msg is not last and float(np.linalg.norm(vel)) < HOVER_STILL_MPS:
            samples.append(_thrust_components(msg))
        last = msg
    if len(samples) < 10:
        flight.event("warning", "hover thrust not measured (no ATTITUDE_TARGET while still): the "
                     "parameter's value is flown")  # fmt: skip
        return
    med = np.median(np.asarray(samples), axis=0)
    hover = float(med[0])
    flight.set_hover_thrust(hover, f"measured in the hover: {hover:.4f} ({len(samples)} samples)")
    # Still: 0 = f + g·e_z + d with f = −(thrust · g / hover) · z_body, so d_xy = (g / hover) · thrust · z_b
    g = flight.vehicle.gravity_mps2
    lean = np.array([med[1], med[2], 0.0]) * (g / hover)
    flight.hover_disturbance_ned_mps2 = lean
    flight.event("info", f"hover: leaning against {np.round(lean, 3).tolist()} m/s² (NED) in the "
                 "autopilot's hold; the disturbance observer starts from it")  # fmt: skip


def _thrust_components(msg: object) -> tuple[float, float, float]:
    """ATTITUDE_TARGET's normalised thrust along up, and (signed) the north and east components of its
    body z axis (FRD → NED quaternion q1..q4 = w, x, y, z): thrust · (cos tilt, z_n, z_e)."""
    w, x, y, z = (float(c) for c in msg.q)  # type: ignore[attr-defined]
    z_n = 2 * (x * z + w * y)  # the third column of the rotation matrix
    z_e = 2 * (y * z - w * x)
    z_d = 1 - 2 * (x * x + y * y)
    thrust = float(msg.thrust)  # type: ignore[attr-defined]
    return thrust * z_d, thrust * z_n, thrust * z_e
