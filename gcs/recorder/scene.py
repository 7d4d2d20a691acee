"""The flight as a Foxglove 3-D scene and map track: the frame tree, the vehicle model, the flown path, the
setpoint and the GPS track, built from what the flight already sees.

One frame tree in every log, on ``/tf`` (``foxglove.FrameTransforms``)::

    map        ENU, the mission frame (Foxglove's z up); the plan, its corridors and fence are drawn here
    └ map_ned  static: the same origin, x↔y swapped, z flipped (MAVLink's world frame)
      ├ base_link        the vehicle's body (FRD) at its reported position and attitude (the flight log)
      └ base_link_truth  the bundled vehicle's true body (the vehicle's own log)

Every ``/tf`` message carries the static ``map → map_ned`` as well, so a seek to any time finds the whole
tree in the last message. ``map_ned``'s origin is the mission origin: in the flight log the vehicle's
position less the origin gcs set at arming (the local origin horizontally, the ground it stood on); in the
bundled vehicle's own log its local frame, which is the same up to the ground height (the bundled vehicle
starts on the ground at its local origin).

Topics written by :class:`FlightScene` (rates are caps, in the recorder's clock):

- ``/tf``: at the telemetry's rate;
- ``/vehicle/model`` (``foxglove.SceneUpdate``, frame-locked to ``base_link``): arms, rotors (the front one
  red), a body, and the thrust arrow (length ∝ commanded thrust, half a metre at hover), 10 Hz;
- ``/vehicle/path`` (``foxglove.SceneUpdate``): the flown path so far as one line (a point every 0.1 s,
  thinned to at most ``MAX_PATH_POINTS``), 1 Hz — each message whole, so a seek shows it at once;
- ``/setpoint/pose`` (``foxglove.PoseInFrame``, ``map_ned``): the commanded pose, 25 Hz;
- ``/vehicle/fix`` (``foxglove.LocationFix``, ``base_link``): the vehicle's GLOBAL_POSITION_INT, 5 Hz;
  where the vehicle gives none for 2 s, the mission's home plus the local position (WGS-84 through
  ``pymap3d``), said once in ``/events``;
- ``/vehicle/home`` (``foxglove.LocationFix``): the vehicle's own HOME_POSITION, on change; a warning
  event when it lies more than ``HOME_TOLERANCE_M`` from the mission's home.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from gcs.clock import Clock
from gcs.mission import Home
from gcs.recorder import messages as m

TOPIC_TF = "/tf"
TOPIC_MODEL = "/vehicle/model"
TOPIC_PATH = "/vehicle/path"
TOPIC_SETPOINT_POSE = "/setpoint/pose"
TOPIC_FIX = "/vehicle/fix"
TOPIC_VEHICLE_HOME = "/vehicle/home"
BODY_FRAME = "base_link"
TRUTH_FRAME = "base_link_truth"

MODEL_PERIOD_S = 0.1
PATH_PERIOD_S = 1.0
PATH_POINT_PERIOD_S = 0.1
SETPOINT_PERIOD_S = 0.04
FIX_PERIOD_S = 0.2
FIX_STALE_S = 2.0  # no GLOBAL_POSITION_INT for this long: the track is derived from home + local
MAX_PATH_POINTS = 4000
HOME_TOLERANCE_M = 1.0
HOVER_ARROW_M = 0.5  # the thrust arrow's length at hover thrust
G_MPS2 = 9.80665

Vector = Sequence[float] | np.ndarray
Record = Callable[[str, str, dict[str, Any]], None]
_IDENTITY_Q = (1.0, 0.0, 0.0, 0.0)


def frame_transforms(t_ns: int, *children: tuple[str, Vector, Vector]) -> dict[str, Any]:
    """``foxglove.FrameTransforms``: the static ``map → map_ned`` and each ``(child, pos_ned, q_wxyz)``
    under ``map_ned``."""
    transforms = [m.ned_in_map(t_ns)]
    transforms += [m.frame_transform(t_ns, m.NED_FRAME, child, pos, q) for child, pos, q in children]
    return {"transforms": transforms}


def _colour(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


def vehicle_model(
    t_ns: int, frame_id: str, arm_length_m: float, thrust_ratio: float | None, *, ghost: bool = False
) -> dict[str, Any]:
    """``foxglove.SceneUpdate`` of a plus-configuration quadrotor in its body frame (FRD: x forward, z
    down), frame-locked: two arms, four rotor discs (the front one red), a body and, with ``thrust_ratio``
    (thrust / weight), an arrow along the thrust (body −z) ``HOVER_ARROW_M`` long at hover. ``ghost``: the
    truth's model, translucent green."""
    arm = float(arm_length_m)
    alpha = 0.45 if ghost else 1.0
    grey = _colour(0.3, 0.8, 0.4, alpha) if ghost else _colour(0.25, 0.25, 0.28, alpha)
    cubes = [
        {"pose": m.pose((0, 0, 0), _IDENTITY_Q), "size": m.vec3((2 * arm, 0.03, 0.02)), "color": grey},
        {"pose": m.pose((0, 0, 0), _IDENTITY_Q), "size": m.vec3((0.03, 2 * arm, 0.02)), "color": grey},
        {"pose": m.pose((0, 0, 0), _IDENTITY_Q), "size": m.vec3((0.3 * arm, 0.3 * arm, 0.06)), "color": grey},
    ]
    rotors = []
    for k, (x, y) in enumerate(((arm, 0.0), (0.0, arm), (-arm, 0.0), (0.0, -arm))):
        colour = _colour(0.9, 0.15, 0.1, 0.8 * alpha) if k == 0 else _colour(0.2, 0.5, 0.9, 0.6 * alpha)
        rotors.append({"pose": m.pose((x, y, -0.02), _IDENTITY_Q),
                       "size": m.vec3((0.9 * arm, 0.9 * arm, 0.01)),
                       "bottom_scale": 1.0, "top_scale": 1.0, "color": colour})  # fmt: skip
    arrows = []
    if thrust_ratio is not None and math.isfinite(thrust_ratio) and thrust_ratio > 0:
        length = HOVER_ARROW_M * min(float(thrust_ratio), 4.0)
        s = math.sqrt(0.5)  # +90° about y: the arrow's x axis onto body −z
        arrows.append({"pose": m.pose((0, 0, 0), (s, 0.0, s, 0.0)), "shaft_length": 0.8 * length,
                       "shaft_diameter": 0.02, "head_length": 0.2 * length, "head_diameter": 0.05,
                       "color": _colour(1.0, 0.55, 0.0, alpha)})  # fmt: skip
    entity = m._entity(t_ns, frame_id, "vehicle/truth" if ghost else "vehicle/model",
                       cubes=cubes, cylinders=rotors, arrows=arrows)  # fmt: skip
    entity["frame_locked"] = True
    return {"deletions": [], "entities": [entity]}


def path_line(t_ns: int, frame_id: str, entity_id: str, points: Sequence[Sequence[float]],
              rgba: tuple[float, float, float, float]) -> dict[str, Any]:  # fmt: skip
    """``foxglove.SceneUpdate``: one line strip through ``points``."""
    line = {"type": 0, "pose": m.pose((0, 0, 0), _IDENTITY_Q), "thickness": 0.03, "scale_invariant": False,
            "points": [m.vec3(p) for p in points], "color": _colour(*rgba), "colors": [],
            "indices": []}  # fmt: skip
    return {"deletions": [], "entities": [m._entity(t_ns, frame_id, entity_id, lines=[line])]}


def home_offset_m(a: Home, b: Home) -> float:
    """The distance (m, WGS-84) between two geodetic points."""
    import pymap3d

    n, e, d = pymap3d.geodetic2ned(b.lat_deg, b.lon_deg, b.alt_m, a.lat_deg, a.lon_deg, a.alt_m)
    return float(math.sqrt(n * n + e * e + d * d))


class FlightScene:
    """The scene topics of one flight, fed by the flight's telemetry and setpoints and written through
    ``record`` at their capped rates (module docstring). ``home``: the mission's, for the derived track and
    the home check; ``event(level, text)``: where a warning goes."""

    def __init__(
        self,
        record: Record,
        clock: Clock,
        *,
        arm_length_m: float,
        mass_kg: float,
        home: Home | None,
        event: Callable[[str, str], None] | None = None,
    ) -> None:
        self.record = record
        self.clock = clock
        self.arm_length_m = arm_length_m
        self.weight_n = mass_kg * G_MPS2
        self.home = home
        self.event = event or (lambda level, text: None)
        self.thrust_ratio: float | None = None
        self._points: list[list[float]] = []
        self._point_stride = 1  # keep every n-th path sample once thinned
        self._samples = 0
        self._next: dict[str, float] = {}
        self._last_fix_s = -math.inf
        self._first_report_s: float | None = None
        self._deriving = False
        self._vehicle_home: tuple[float, float, float] | None = None
        self.home_offset_m: float | None = None

    def _due(self, what: str, period_s: float, now_s: float) -> bool:
        """``what`` is due at most once per ``period_s``, on a schedule that does not drift with the
        caller's timing (within a microsecond of its time counts as on time)."""
        due = self._next.get(what, -math.inf)
        if now_s < due - 1e-6:
            return False
        self._next[what] = due + period_s if now_s - due < period_s else now_s + period_s
        return True

    def static(self) -> None:
        """The frame tree without the vehicle: before its first report."""
        self.record(TOPIC_TF, "foxglove.FrameTransforms", frame_transforms(self.clock.now_ns()))

    def telemetry(self, pos_ned_m: np.ndarray, q_wxyz: np.ndarray) -> None:
        """A position report (mission origin, NED) with the attitude: the body frame, the model, the path,
        and the derived GPS track when the vehicle gives none."""
        now_s, t_ns = self.clock.monotonic(), self.clock.now_ns()
        if not np.all(np.isfinite(pos_ned_m)):
            return
        self.record(TOPIC_TF, "foxglove.FrameTransforms",
                    frame_transforms(t_ns, (BODY_FRAME, pos_ned_m, q_wxyz)))  # fmt: skip
        if self._due("model", MODEL_PERIOD_S, now_s):
            self.record(TOPIC_MODEL, "foxglove.SceneUpdate",
                        vehicle_model(t_ns, BODY_FRAME, self.arm_length_m, self.thrust_ratio))  # fmt: skip
        if self._due("point", PATH_POINT_PERIOD_S, now_s):
            self._add_point(pos_ned_m)
        if self._due("path", PATH_PERIOD_S, now_s) and len(self._points) > 1:
            self.record(
                TOPIC_PATH,
                "foxglove.SceneUpdate",
                path_line(t_ns, m.NED_FRAME, "vehicle/flown", self._points, (0.95, 0.3, 0.1, 1.0)),
            )
        if self._first_report_s is None:
            self._first_report_s = now_s
        stale = now_s - max(self._last_fix_s, self._first_report_s) > FIX_STALE_S
        if self.home is not None and stale and self._due("fix", FIX_PERIOD_S, now_s):
            import pymap3d

            if not self._deriving:
                self._deriving = True
                self.event("info", f"GPS track: no GLOBAL_POSITION_INT from the vehicle for {FIX_STALE_S:g} "
                           "s; /vehicle/fix is the mission's home plus the local position")  # fmt: skip
            h = self.home
            n, e, d = (float(x) for x in pos_ned_m)
            lat, lon, alt = pymap3d.ned2geodetic(n, e, d, h.lat_deg, h.lon_deg, h.alt_m)
            self.record(
                TOPIC_FIX,
                "foxglove.LocationFix",
                m.location_fix(t_ns, BODY_FRAME, float(lat), float(lon), float(alt)),
            )

    def _add_point(self, pos_ned_m: np.ndarray) -> None:
        self._samples += 1
        if (self._samples - 1) % self._point_stride:
            return
        self._points.append([float(x) for x in pos_ned_m])
        if len(self._points) > MAX_PATH_POINTS:  # a long flight: every other point, and half as many later
            self._points = self._points[::2]
            self._point_stride *= 2

    def flush_path(self) -> None:
        """The flown path as it is now (at the end of the flight)."""
        if len(self._points) > 1:
            self.record(TOPIC_PATH, "foxglove.SceneUpdate",
                        path_line(self.clock.now_ns(), m.NED_FRAME, "vehicle/flown", self._points,
                                  (0.95, 0.3, 0.1, 1.0)))  # fmt: skip

    def setpoint(self, pos_ned_m: np.ndarray, q_wxyz: np.ndarray, thrust_n: float) -> None:
        """A setpoint sent: its pose (capped rate) and the thrust the model's arrow shows."""
        self.thrust_ratio = float(thrust_n) / self.weight_n if self.weight_n > 0 else None
        if self._due("setpoint", SETPOINT_PERIOD_S, self.clock.monotonic()):
            t_ns = self.clock.now_ns()
            self.record(TOPIC_SETPOINT_POSE, "foxglove.PoseInFrame",
                        m.pose_in_frame(t_ns, m.NED_FRAME, pos_ned_m, q_wxyz))  # fmt: skip

    def setpoint_position(self, pos_ned_m: np.ndarray, yaw_ned_rad: float, acc_ned_mps2: np.ndarray) -> None:
        """A position-mode setpoint (no attitude or thrust of gcs's): its heading, and the thrust the
        reference acceleration takes, ``m·|a − g|``, for the arrow."""
        q = np.array([math.cos(yaw_ned_rad / 2), 0.0, 0.0, math.sin(yaw_ned_rad / 2)])  # about NED down
        specific = np.asarray(acc_ned_mps2, dtype=float) - np.array([0.0, 0.0, G_MPS2])
        self.setpoint(pos_ned_m, q, float(np.linalg.norm(specific)) * self.weight_n / G_MPS2)

    def global_position(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """The vehicle's own global position (GLOBAL_POSITION_INT). Exactly (0, 0) is no position (ArduPilot
        sends it before its GPS has a fix): not recorded, and not a fix."""
        if lat_deg == 0.0 and lon_deg == 0.0:
            return
        now_s = self.clock.monotonic()
        self._last_fix_s = now_s
        self._deriving = False
        if self._due("fix", FIX_PERIOD_S, now_s):
            self.record(
                TOPIC_FIX,
                "foxglove.LocationFix",
                m.location_fix(self.clock.now_ns(), BODY_FRAME, lat_deg, lon_deg, alt_m),
            )

    def vehicle_home(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """The vehicle's HOME_POSITION: recorded when it changes; a warning once when it lies more than
        ``HOME_TOLERANCE_M`` from the mission's home (the flight flies relative to where the vehicle
        armed, so the plan over the ground is that far from where the mission file puts it)."""
        if lat_deg == 0.0 and lon_deg == 0.0:  # no home yet
            return
        key = (round(lat_deg, 7), round(lon_deg, 7), round(alt_m, 2))
        if key == self._vehicle_home:
            return
        self._vehicle_home = key
        self.record(TOPIC_VEHICLE_HOME, "foxglove.LocationFix",
                    m.location_fix(self.clock.now_ns(), BODY_FRAME, lat_deg, lon_deg, alt_m))  # fmt: skip
        if self.home is None:
            return
        offset = home_offset_m(self.home, Home(lat_deg, lon_deg, alt_m))
        first = self.home_offset_m is None
        self.home_offset_m = offset
        if offset > HOME_TOLERANCE_M and first:
            self.event("warning", f"the vehicle's home ({lat_deg:.7f}, {lon_deg:.7f}, {alt_m:.1f} m) is "
                       f"{offset:.1f} m from the mission's home ({self.home.lat_deg:.7f}, "
                       f"{self.home.lon_deg:.7f}, {self.home.alt_m:.1f} m): the plan is flown from where "
                       "the vehicle armed, not from the mission's home")  # fmt: skip
