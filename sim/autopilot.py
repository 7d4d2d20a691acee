"""A PX4-like flight mode and arming state machine for the bundled vehicle.

Pure: no sockets, no clocks. Time comes in as ``t_s`` (simulated seconds since boot), the vehicle's state as
:class:`~sim.interfaces.TruthState` (its ``landed`` flag is the land detector) and
:class:`~sim.interfaces.Estimate` (what position control and arming checks use). Each :meth:`Autopilot.step`
returns the :data:`~sim.interfaces.Target` for the vehicle; commands return MAVLink ``MAV_RESULT`` codes;
every transition and every rejection queues an event ``(severity, text)`` for STATUSTEXT.

Modes (PX4 main/sub mode in brackets): HOLD (AUTO/LOITER) holds the position where it was entered; TAKEOFF
(AUTO/TAKEOFF) climbs to ``MIS_TAKEOFF_ALT`` above the point of takeoff at ``MPC_TKO_SPEED`` and then holds;
LAND (AUTO/LAND) descends at ``MPC_LAND_SPEED`` and disarms ``COM_DISARM_LAND`` seconds after touchdown;
OFFBOARD (6) follows the latest external setpoint while the offboard signal is fresh.

Offboard loss: when no setpoint has been accepted for more than ``COM_OF_LOSS_T`` seconds while in OFFBOARD,
the vehicle enters failsafe with the action of ``COM_OBL_RC_ACT``: 0 Position, 1 Altitude, 2 Stabilized and
5 Hold all become *Hold* (the simulated vehicle has no RC, so a manual mode cannot be flown: PX4 falls back
to Hold the same way), 3 Return and 4 Land become *Land* (no RTL here), 6 Terminate and 7 Disarm stop the
motors. A failsafe Hold lasts ``SIM_FS_HOLD_T`` seconds (0 = for ever) and then becomes Land. Without a
valid position estimate every failsafe is Land. Any mode the user selects afterwards clears the failsafe.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from sim.fence import FenceAreas, FenceCircle, FencePolygon
from sim.interfaces import AttitudeTarget, Estimate, MotorsOff, PositionTarget, Target, TruthState, Vec

# MAV_RESULT
ACCEPTED = 0
TEMPORARILY_REJECTED = 1
DENIED = 2
UNSUPPORTED = 3
FAILED = 4

# MAV_SEVERITY
EMERGENCY, ALERT, CRITICAL, ERROR, WARNING, NOTICE, INFO, DEBUG = range(8)

# MAV_CMD
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_SET_MODE = 176
CMD_COMPONENT_ARM_DISARM = 400
FORCE_MAGIC = 21196

# MAV_LANDED_STATE
LANDED_UNDEFINED, LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = range(5)

# PX4 main modes and AUTO sub modes
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_SUB_TAKEOFF = 2
PX4_SUB_LOITER = 3
PX4_SUB_LAND = 6


class Mode(Enum):
    """Flight modes, valued by their PX4 (main mode, sub mode)."""

    HOLD = (PX4_MAIN_AUTO, PX4_SUB_LOITER)
    TAKEOFF = (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF)
    LAND = (PX4_MAIN_AUTO, PX4_SUB_LAND)
    OFFBOARD = (PX4_MAIN_OFFBOARD, 0)

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT ``custom_mode``: main mode in bits 16–23, sub mode in bits 24–31."""
        main, sub = self.value
        return main << 16 | sub << 24

    @property
    def label(self) -> str:
        return {"HOLD": "Hold", "TAKEOFF": "Takeoff", "LAND": "Land", "OFFBOARD": "Offboard"}[self.name]


def mode_from_px4(main: int, sub: int) -> Mode | None:
    """The mode for a PX4 (main, sub) pair; AUTO without a sub mode means Hold (as in PX4)."""
    if main == PX4_MAIN_OFFBOARD:
        return Mode.OFFBOARD
    if main == PX4_MAIN_AUTO:
        return {
            PX4_SUB_LOITER: Mode.HOLD,
            0: Mode.HOLD,
            PX4_SUB_TAKEOFF: Mode.TAKEOFF,
            PX4_SUB_LAND: Mode.LAND,
        }.get(sub)
    return None


INT32 = "INT32"
REAL32 = "REAL32"


@dataclass
class Param:
    """One parameter: value (float; integral for INT32), type, a one-line description."""

    value: float
    kind: str = REAL32  # INT32 | REAL32
    doc: str = ""


def default_params() -> dict[str, Param]:
    """The autopilot's own parameters with PX4's names and defaults (``SIM_*`` ones are this simulator's)."""
    return {
        "COM_OF_LOSS_T": Param(1.0, REAL32, "offboard signal timeout, s"),
        "COM_OBL_RC_ACT": Param(0, INT32, "offboard loss action: 0-2,5 hold, 3-4 land, 6-7 disarm"),
        "COM_DISARM_LAND": Param(2.0, REAL32, "disarm this long after landing, s (<0 never)"),
        "COM_DISARM_PRFLT": Param(
            10.0, REAL32, "disarm if armed on the ground without takeoff, s (<=0 never)"
        ),
        "MIS_TAKEOFF_ALT": Param(2.5, REAL32, "takeoff altitude above the takeoff point, m"),
        "MPC_TKO_SPEED": Param(1.5, REAL32, "takeoff climb speed, m/s"),
        "MPC_LAND_SPEED": Param(0.7, REAL32, "landing descent speed, m/s"),
        "SIM_FS_HOLD_T": Param(5.0, REAL32, "failsafe hold lasts this long before landing, s (0 = for ever)"),
        "GF_ACTION": Param(5, INT32, "geofence breach action: 0 none, else failsafe land"),
        "GF_MAX_HOR_DIST": Param(0.0, REAL32, "geofence cylinder radius around home, m (0 = off)"),
        "GF_MAX_VER_DIST": Param(0.0, REAL32, "geofence ceiling above home, m (0 = off)"),
    }


@dataclass(frozen=True)
class GeofenceBox:
    """An optional box geofence in local NED, metres (z down: ``down_min`` is the ceiling)."""

    north_min: float
    north_max: float
    east_min: float
    east_max: float
    down_min: float
    down_max: float = math.inf

    def contains(self, p: Vec) -> bool:
        return bool(
            self.north_min <= p[0] <= self.north_max
            and self.east_min <= p[1] <= self.east_max
            and self.down_min <= p[2] <= self.down_max
        )


def yaw_of(q_wxyz: Vec) -> float:
    """Yaw (rad, NED, clockwise from north seen from above) of a body FRD → NED quaternion."""
    w, x, y, z = (float(c) for c in q_wxyz)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_from_yaw(yaw: float) -> Vec:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


class Autopilot:
    """The state machine. ``params`` maps names to :class:`Param` and is read at each use, so PARAM_SET
    takes effect immediately; pass extra entries (vehicle, controller) and they are served too."""

    def __init__(self, params: Mapping[str, Param] | None = None, *, geofence_box: GeofenceBox | None = None):
        self.params: dict[str, Param] = default_params()
        if params:
            self.params.update(params)
        self.geofence_box = geofence_box
        self.fence_areas = FenceAreas()  # an uploaded fence (MAVLink FENCE list), set by the endpoint
        self.mode = Mode.HOLD
        self.armed = False
        self.failsafe = False
        self.failsafe_reason = ""
        self.t_s = 0.0
        self._events: list[tuple[int, str]] = []
        self._last_setpoint_t: float | None = None
        self._offboard_target: Target | None = None
        self._truth: TruthState | None = None
        self._est: Estimate | None = None
        self._hold_pos: Vec | None = None
        self._hold_yaw = 0.0
        self._mode_t0 = 0.0
        self._takeoff_z = 0.0
        self._takeoff_target_z = 0.0
        self._land_z = 0.0
        self._landed_since: float | None = None
        self._armed_t = 0.0
        self._has_flown = False
        self._fs_hold_until: float | None = None
        self.last_target: Target = MotorsOff()
        self.home_alt_m: float | None = None  # AMSL of home, for NAV_TAKEOFF's param 7 (set by the endpoint)

    # ----- parameters and events --------------------------------------------------------------------------
    def p(self, name: str) -> float:
        return float(self.params[name].value)

    def events(self) -> Iterator[tuple[int, str]]:
        """Drain the queued events, oldest first."""
        while self._events:
            yield self._events.pop(0)

    def event(self, severity: int, text: str) -> None:
        self._events.append((severity, text[:50]))

    # ----- derived state -----------------------------------------------------------------------------------
    @property
    def custom_mode(self) -> int:
        return self.mode.custom_mode

    @property
    def landed(self) -> bool:
        return self._truth.landed if self._truth is not None else True

    def offboard_signal_fresh(self, t_s: float | None = None) -> bool:
        t = self.t_s if t_s is None else t_s
        return self._last_setpoint_t is not None and t - self._last_setpoint_t <= self.p("COM_OF_LOSS_T")

    def arming_problems(self) -> list[str]:
        """Why arming would be refused now (empty: armable)."""
        problems = []
        if self._est is None or not self._est.pos_valid:
            problems.append("no valid position estimate")
        if not self.landed:
            problems.append("vehicle not landed")
        if self.failsafe:
            problems.append(f"failsafe active ({self.failsafe_reason})")
        if self._est is not None and self.geofence_breached(self._est.pos_ned_m):
            problems.append("outside geofence")
        if self.mode is Mode.OFFBOARD and not self.offboard_signal_fresh():
            problems.append("offboard mode without setpoint stream")
        return problems

    @property
    def armable(self) -> bool:
        return not self.armed and not self.arming_problems()

    @property
    def landed_state(self) -> int:
        if not self.armed or self.landed:
            return LANDED_ON_GROUND
        if self.mode is Mode.TAKEOFF:
            return LANDED_TAKEOFF
        if self.mode is Mode.LAND:
            return LANDED_LANDING
        return LANDED_IN_AIR

    # ----- commands -----------------------------------------------------------------------------------------
    def command(self, command_id: int, params: tuple[float, ...], t_s: float) -> int:
        """Handle a MAV_CMD with its seven params; returns a MAV_RESULT."""
        p = tuple(params) + (0.0,) * (7 - len(params))
        self.t_s = max(self.t_s, t_s)
        if command_id == CMD_COMPONENT_ARM_DISARM:
            # unused params may be NaN (MAVSDK sends NaN for every param it does not use)
            force = math.isfinite(p[1]) and round(p[1]) == FORCE_MAGIC
            if not math.isfinite(p[0]):
                return DENIED
            return self.arm(force=force) if p[0] >= 0.5 else self.disarm(force=force)
        if command_id == CMD_DO_SET_MODE:
            if not math.isfinite(p[1]) or not math.isfinite(p[2]):
                return DENIED
            mode = mode_from_px4(round(p[1]), round(p[2]))
            if mode is None:
                self.event(WARNING, f"Mode {round(p[1])}/{round(p[2])} not supported")
                return UNSUPPORTED
            return self.set_mode(mode)
        if command_id == CMD_NAV_TAKEOFF:
            return self.takeoff(p[6])
        if command_id == CMD_NAV_LAND:
            return self.set_mode(Mode.LAND)
        return UNSUPPORTED

    def arm(self, *, force: bool = False) -> int:
        if self.armed:
            return ACCEPTED
        problems = self.arming_problems()
        if problems and not force:
            self.event(CRITICAL, f"Arming denied: {problems[0]}")
            return TEMPORARILY_REJECTED
        self.armed = True
        self._armed_t = self.t_s
        self._has_flown = False
        self._landed_since = None
        self._capture_hold()
        self.event(INFO, "Armed" + (" (forced)" if force else ""))
        return ACCEPTED

    def disarm(self, *, force: bool = False, reason: str = "") -> int:
        if not self.armed:
            return ACCEPTED
        if not self.landed and not force:
            self.event(CRITICAL, "Disarming denied: not landed")
            return TEMPORARILY_REJECTED
        self.armed = False
        self._clear_failsafe()
        self.event(INFO, "Disarmed" + (f" ({reason})" if reason else " (forced)" if force else ""))
        if self.mode in (Mode.TAKEOFF, Mode.LAND):
            self._enter(Mode.HOLD, quiet=True)
        return ACCEPTED

    def set_mode(self, mode: Mode) -> int:
        """A user's mode request (clears a failsafe when it succeeds)."""
        if mode is Mode.OFFBOARD and not self.offboard_signal_fresh():
            self.event(WARNING, "Offboard rejected: no setpoint stream")
            return TEMPORARILY_REJECTED
        if mode is Mode.TAKEOFF:
            return self.takeoff(math.nan)
        if mode is Mode.HOLD and (self._est is None or not self._est.pos_valid):
            self.event(WARNING, "Hold rejected: no valid position estimate")
            return TEMPORARILY_REJECTED
        self._clear_failsafe()
        self._enter(mode)
        return ACCEPTED

    def takeoff(self, alt_amsl_m: float = math.nan, *, home_alt_m: float | None = None) -> int:
        """NAV_TAKEOFF to ``alt_amsl_m`` (param 7) when finite and home is known, else MIS_TAKEOFF_ALT."""
        if not self.armed:
            self.event(WARNING, "Takeoff rejected: not armed")
            return TEMPORARILY_REJECTED
        if self._est is None or not self._est.pos_valid:
            self.event(WARNING, "Takeoff rejected: no position estimate")
            return TEMPORARILY_REJECTED
        alt = self.p("MIS_TAKEOFF_ALT")
        home = self.home_alt_m if home_alt_m is None else home_alt_m
        if math.isfinite(alt_amsl_m) and home is not None:
            alt = alt_amsl_m - home
        if not alt > 0.0:
            self.event(WARNING, "Takeoff rejected: altitude below home")
            return DENIED
        self._clear_failsafe()
        z0 = float(self._est.pos_ned_m[2])
        self._takeoff_z = z0
        self._takeoff_target_z = z0 - alt
        self._enter(Mode.TAKEOFF)
        return ACCEPTED

    # ----- offboard -----------------------------------------------------------------------------------------
    def offboard_setpoint(self, target: PositionTarget | AttitudeTarget, t_s: float) -> None:
        """An accepted SET_POSITION_TARGET_LOCAL_NED / SET_ATTITUDE_TARGET: refreshes the offboard signal."""
        self._last_setpoint_t = t_s
        self._offboard_target = target

    @property
    def offboard_target(self) -> Target | None:
        return self._offboard_target

    # ----- the step -----------------------------------------------------------------------------------------
    def step(self, t_s: float, truth: TruthState, estimate: Estimate) -> Target:
        """Advance the state machine to ``t_s`` and return the vehicle's target."""
        self.t_s = t_s
        self._truth = truth
        self._est = estimate
        if self.armed:
            self._supervise(t_s, truth, estimate)
        target = self._target(t_s, estimate) if self.armed else MotorsOff()
        self.last_target = target
        return target

    def _supervise(self, t_s: float, truth: TruthState, est: Estimate) -> None:
        if not truth.landed:
            self._has_flown = True
            self._landed_since = None
        elif self._landed_since is None:
            self._landed_since = t_s
        # offboard loss
        if self.mode is Mode.OFFBOARD and not self.offboard_signal_fresh(t_s):
            self._offboard_lost()
        # failsafe hold timing out
        if self._fs_hold_until is not None and self.mode is Mode.HOLD and t_s >= self._fs_hold_until:
            self._fs_hold_until = None
            self.event(CRITICAL, "Failsafe: hold timed out, landing")
            self._enter(Mode.LAND, quiet=True)
        # geofence
        if (
            self.p("GF_ACTION") != 0
            and not (self.failsafe and self.mode is Mode.LAND)
            and self.geofence_breached(est.pos_ned_m)
        ):
            self._start_failsafe("geofence breach", Mode.LAND)
        # auto-disarm
        if self._landed_since is not None:
            landed_for = t_s - self._landed_since
            if self.mode is Mode.LAND:
                d = self.p("COM_DISARM_LAND")
                if d >= 0 and landed_for >= d:
                    self.disarm(reason="landed")
                    return
            prflt = self.p("COM_DISARM_PRFLT")
            if (
                not self._has_flown
                and prflt > 0
                and t_s - self._armed_t >= prflt
                and self.mode is not Mode.TAKEOFF
            ):
                self.disarm(reason="no takeoff")
                return
        # takeoff complete
        if self.mode is Mode.TAKEOFF and abs(float(est.pos_ned_m[2]) - self._takeoff_target_z) < 0.15:
            self.event(INFO, "Takeoff complete")
            self._enter(Mode.HOLD, quiet=True)
            if self._hold_pos is not None:
                self._hold_pos[2] = self._takeoff_target_z  # hold the takeoff altitude, not the overshoot

    def _offboard_lost(self) -> None:
        act = round(self.p("COM_OBL_RC_ACT"))
        if act in (6, 7):
            self.event(EMERGENCY, "Failsafe: offboard lost, disarming")
            self.disarm(force=True, reason="offboard lost")
            return
        mode = Mode.LAND if act in (3, 4) else Mode.HOLD
        self._start_failsafe("offboard lost", mode)

    def _start_failsafe(self, reason: str, mode: Mode) -> None:
        if self._est is None or not self._est.pos_valid:
            mode = Mode.LAND
        self.failsafe = True
        self.failsafe_reason = reason
        self.event(CRITICAL, f"Failsafe: {reason}, {mode.label.lower()}")
        self._enter(mode, quiet=True)
        hold_t = self.p("SIM_FS_HOLD_T")
        self._fs_hold_until = self.t_s + hold_t if mode is Mode.HOLD and hold_t > 0 else None

    def _clear_failsafe(self) -> None:
        if self.failsafe:
            self.event(INFO, "Failsafe cleared")
        self.failsafe = False
        self.failsafe_reason = ""
        self._fs_hold_until = None

    def geofence_breached(self, p: Vec) -> bool:
        """Whether ``p`` (NED, m) is outside the geofence (False when no fence is set): the parameter
        cylinder and ceiling, the uploaded areas (:meth:`set_fence`), the constructor's box."""
        r = self.p("GF_MAX_HOR_DIST")
        if r > 0 and math.hypot(float(p[0]), float(p[1])) > r:
            return True
        h = self.p("GF_MAX_VER_DIST")
        if h > 0 and -float(p[2]) > h:
            return True
        if not self.fence_areas.allows(float(p[0]), float(p[1])):
            return True
        return self.geofence_box is not None and not self.geofence_box.contains(p)

    def set_fence(self, polygons: Sequence[FencePolygon], circles: Sequence[FenceCircle]) -> None:
        """Enforce these uploaded areas (local NED) from now on, with the parameter fence; empty clears."""
        self.fence_areas = FenceAreas.of(polygons, circles)

    def _capture_hold(self) -> None:
        if self._est is not None:
            self._hold_pos = np.array(self._est.pos_ned_m, dtype=float)
            self._hold_yaw = yaw_of(self._est.q_wxyz)

    def _enter(self, mode: Mode, *, quiet: bool = False) -> None:
        changed = mode is not self.mode
        self.mode = mode
        self._mode_t0 = self.t_s
        if mode in (Mode.HOLD, Mode.LAND, Mode.TAKEOFF):
            self._capture_hold()
        if mode is Mode.LAND and self._est is not None:
            self._land_z = float(self._est.pos_ned_m[2])
        if changed and not quiet:
            self.event(INFO, f"Mode: {mode.label}")
        elif changed:
            self.event(NOTICE, f"Mode: {mode.label}")

    def _target(self, t_s: float, est: Estimate) -> Target:
        if self.mode is Mode.OFFBOARD and self._offboard_target is not None:
            return _without_nan(self._offboard_target, est)
        hold = self._hold_pos if self._hold_pos is not None else np.array(est.pos_ned_m, dtype=float)
        if self.mode is Mode.TAKEOFF:
            climbed = self.p("MPC_TKO_SPEED") * (t_s - self._mode_t0)
            z = max(self._takeoff_target_z, self._takeoff_z - climbed)
            vz = -self.p("MPC_TKO_SPEED") if z > self._takeoff_target_z else 0.0
            return PositionTarget(
                pos_ned_m=np.array([hold[0], hold[1], z]),
                vel_ned_mps=np.array([0.0, 0.0, vz]),
                yaw_rad=self._hold_yaw,
            )
        if self.landed and (self.mode is Mode.LAND or (self.mode is Mode.HOLD and not self._has_flown)):
            # on the ground: spin at idle, level, like PX4's ground-contact state
            return AttitudeTarget(q_wxyz=quat_from_yaw(self._hold_yaw), thrust_norm=0.0)
        if self.mode is Mode.LAND:
            v = self.p("MPC_LAND_SPEED")
            z = self._land_z + v * (t_s - self._mode_t0)
            z = min(z, float(est.pos_ned_m[2]) + 1.0)  # no wind-up below the ground
            return PositionTarget(
                pos_ned_m=np.array([hold[0], hold[1], z]),
                vel_ned_mps=np.array([0.0, 0.0, v]),
                yaw_rad=self._hold_yaw,
            )
        return PositionTarget(pos_ned_m=hold.copy(), vel_ned_mps=np.zeros(3), yaw_rad=self._hold_yaw)


def _without_nan(target: Target, est: Estimate) -> Target:
    """A position target with single axes ignored (NaN, as MAVLink type_masks leave them) made whole for the
    controller: a NaN position axis tracks the current estimate (so that axis is flown by its velocity or
    acceleration), NaN velocity and acceleration axes are zero."""
    if not isinstance(target, PositionTarget):
        return target
    vecs = (target.pos_ned_m, target.vel_ned_mps, target.acc_ned_mps2)
    if not any(v is not None and bool(np.isnan(v).any()) for v in vecs):
        return target
    pos, vel, acc = vecs
    if pos is not None:
        pos = np.where(np.isnan(pos), est.pos_ned_m, pos)
    if vel is not None:
        vel = np.nan_to_num(vel)
    if acc is not None:
        acc = np.nan_to_num(acc)
    return PositionTarget(
        pos_ned_m=pos,
        vel_ned_mps=vel,
        acc_ned_mps2=acc,
        yaw_rad=target.yaw_rad,
        yaw_rate_radps=target.yaw_rate_radps,
    )
