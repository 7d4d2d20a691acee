"""gcs.recorder.scene: the flight's Foxglove scene, checked against independent geometry and the schemas."""

from __future__ import annotations

import functools
import json
import math
from importlib import resources
from typing import Any

import numpy as np
import pytest
from jsonschema import Draft202012Validator

from gcs.clock import ManualClock
from gcs.mission import Home
from gcs.recorder import scene
from tests.scene_checks import local_offset_m, rotate

HOME = Home(47.3977, 8.5456, 488.0)


@functools.cache
def validator(schema: str) -> Draft202012Validator:
    text = (resources.files("gcs.recorder") / "schemas" / f"{schema}.json").read_text()
    return Draft202012Validator(json.loads(text))


class Sink:
    """What the scene records; every message validated against its schema unless ``validate`` is off."""

    def __init__(self, validate: bool = True) -> None:
        self.msgs: list[tuple[str, str, dict[str, Any]]] = []
        self.events: list[tuple[str, str]] = []
        self.validate = validate

    def record(self, topic: str, schema: str, msg: dict[str, Any]) -> None:
        if self.validate:
            errors = [e.message for e in validator(schema).iter_errors(msg)]
            assert not errors, (topic, errors[:3])
        self.msgs.append((topic, schema, msg))

    def event(self, level: str, text: str) -> None:
        self.events.append((level, text))

    def on(self, topic: str) -> list[dict[str, Any]]:
        return [m for t, _, m in self.msgs if t == topic]


def new_scene(home: Home | None = HOME, validate: bool = True) -> tuple[scene.FlightScene, Sink, ManualClock]:
    sink, clock = Sink(validate), ManualClock()
    s = scene.FlightScene(sink.record, clock, arm_length_m=0.17, mass_kg=0.5, home=home, event=sink.event)
    return s, sink, clock


def test_home_offset_matches_the_wgs84_radii_of_curvature() -> None:
    north, east, up = 80.0, -45.0, 3.0
    # a point that far from HOME by the independent small-distance formula, inverted by hand
    phi = math.radians(HOME.lat_deg)
    s = 1 - 6.69437999014e-3 * math.sin(phi) ** 2
    r_m = 6_378_137.0 * (1 - 6.69437999014e-3) / s**1.5 + HOME.alt_m  # at the home's height
    r_n = 6_378_137.0 / math.sqrt(s) + HOME.alt_m
    lat = HOME.lat_deg + math.degrees(north / r_m)
    lon = HOME.lon_deg + math.degrees(east / (r_n * math.cos(phi)))
    got = scene.home_offset_m(HOME, Home(lat, lon, HOME.alt_m + up))
    assert got == pytest.approx(math.sqrt(north**2 + east**2 + up**2), abs=2e-3)


def test_a_vehicle_home_far_from_the_missions_is_one_warning() -> None:
    s, sink, _ = new_scene()
    s.vehicle_home(HOME.lat_deg, HOME.lon_deg, HOME.alt_m)  # the same: no warning
    assert not sink.events
    assert len(sink.on(scene.TOPIC_VEHICLE_HOME)) == 1
    s2, sink2, _ = new_scene()
    far = HOME.lat_deg + 4.7 / 111_200.0  # about 4.7 m north
    for _ in range(3):
        s2.vehicle_home(far, HOME.lon_deg, HOME.alt_m)
    assert len(sink2.on(scene.TOPIC_VEHICLE_HOME)) == 1, "recorded when it changes, not each time"
    assert [lvl for lvl, _ in sink2.events] == ["warning"]
    assert "4.7 m from the mission's home" in sink2.events[0][1]
    s3, sink3, _ = new_scene()
    s3.vehicle_home(HOME.lat_deg + 0.5 / 111_200.0, HOME.lon_deg, HOME.alt_m)  # half a metre: fine
    assert not sink3.events


def test_without_the_vehicles_fixes_the_track_is_home_plus_local() -> None:
    s, sink, clock = new_scene()
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for k in range(400):  # 8 s at 50 Hz, moving north-east and climbing
        pos = np.array([0.5 * k * 0.02, 0.25 * k * 0.02, -0.1 * k * 0.02])
        s.telemetry(pos, q)
        clock.advance(0.02)
    fixes = sink.on(scene.TOPIC_FIX)
    assert 25 <= len(fixes) <= 31, "5 Hz after the first 2 s"
    assert [lvl for lvl, _ in sink.events] == ["info"]
    assert "no GLOBAL_POSITION_INT" in sink.events[0][1]
    tf = [m["transforms"][1] for m in sink.on(scene.TOPIC_TF)]
    by_time = {(t["timestamp"]["sec"], t["timestamp"]["nsec"]): t["translation"] for t in tf}
    for fix in fixes:
        p = by_time[(fix["timestamp"]["sec"], fix["timestamp"]["nsec"])]
        ne = local_offset_m(fix["latitude"], fix["longitude"], HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
        np.testing.assert_allclose(ne, [p["x"], p["y"]], atol=2e-3)
        assert fix["altitude"] == pytest.approx(HOME.alt_m - p["z"], abs=2e-3)
    # the vehicle's own fix wins from then on
    n = len(fixes)
    s.global_position(47.0, 8.0, 500.0)
    for _ in range(100):
        clock.advance(0.02)
        s.telemetry(np.zeros(3), q)
        if _ % 10 == 0:
            s.global_position(47.0, 8.0, 500.0)
    assert all(f["latitude"] == 47.0 for f in sink.on(scene.TOPIC_FIX)[n:])


def test_no_home_no_derived_track() -> None:
    s, sink, clock = new_scene(home=None)
    for _ in range(300):
        s.telemetry(np.zeros(3), np.array([1.0, 0, 0, 0]))
        clock.advance(0.02)
    assert not sink.on(scene.TOPIC_FIX)


def test_the_model_is_a_plus_quad_with_its_thrust_arrow_up() -> None:
    s, sink, _ = new_scene()
    s.setpoint(np.zeros(3), np.array([1.0, 0, 0, 0]), thrust_n=2 * 0.5 * 9.80665)  # twice the weight
    s.telemetry(np.zeros(3), np.array([1.0, 0, 0, 0]))
    (model,) = sink.on(scene.TOPIC_MODEL)
    e = model["entities"][0]
    assert e["frame_id"] == "base_link"
    assert e["frame_locked"]
    rotors = sorted((c["pose"]["position"]["x"], c["pose"]["position"]["y"]) for c in e["cylinders"])
    np.testing.assert_allclose(rotors, [(-0.17, 0), (0, -0.17), (0, 0.17), (0.17, 0)], atol=1e-12)
    (arrow,) = e["arrows"]
    assert arrow["shaft_length"] + arrow["head_length"] == pytest.approx(2 * scene.HOVER_ARROW_M)
    # an arrow points along its pose's x: that is body -z, up in FRD
    np.testing.assert_allclose(rotate(arrow["pose"]["orientation"], np.array([1.0, 0, 0])), [0, 0, -1],
                               atol=1e-12)  # fmt: skip
    sp = sink.on(scene.TOPIC_SETPOINT_POSE)
    assert len(sp) == 1
    assert sp[0]["frame_id"] == "map_ned"


def test_every_tf_holds_the_static_swap_and_the_body() -> None:
    s, sink, _ = new_scene()
    s.static()
    s.telemetry(np.array([1.0, 2.0, -3.0]), np.array([0.5, 0.5, 0.5, 0.5]))
    first, second = sink.on(scene.TOPIC_TF)
    assert [t["child_frame_id"] for t in first["transforms"]] == ["map_ned"]
    assert [t["child_frame_id"] for t in second["transforms"]] == ["map_ned", "base_link"]
    body = second["transforms"][1]
    assert body["parent_frame_id"] == "map_ned"
    assert [body["translation"][k] for k in "xyz"] == [1.0, 2.0, -3.0]
    assert [body["rotation"][k] for k in "xyzw"] == [0.5, 0.5, 0.5, 0.5]


def test_a_long_flight_path_is_thinned_but_spans_it_all() -> None:
    s, sink, clock = new_scene(validate=False)
    q = np.array([1.0, 0, 0, 0])
    n = 3 * scene.MAX_PATH_POINTS
    for k in range(n):  # one point every 0.1 s
        s.telemetry(np.array([float(k), 0.0, -1.0]), q)
        clock.advance(scene.PATH_POINT_PERIOD_S)
    s.flush_path()
    points = sink.on(scene.TOPIC_PATH)[-1]["entities"][0]["lines"][0]["points"]
    assert len(points) <= scene.MAX_PATH_POINTS
    xs = [p["x"] for p in points]
    assert xs == sorted(xs)
    assert xs[0] == 0.0
    assert xs[-1] >= n - 1 - 4, "to (nearly) the end"
    paths = sink.on(scene.TOPIC_PATH)
    assert len(paths) >= n * scene.PATH_POINT_PERIOD_S / scene.PATH_PERIOD_S - 1


def test_a_position_setpoint_shows_its_heading_and_the_thrust_its_acceleration_takes() -> None:
    s, sink, _ = new_scene()
    yaw = math.radians(30.0)
    s.setpoint_position(np.zeros(3), yaw, np.array([3.0, 0.0, -4.0]))  # NED: forward and up
    s.telemetry(np.zeros(3), np.array([1.0, 0, 0, 0]))
    (pose,) = sink.on(scene.TOPIC_SETPOINT_POSE)
    # body x (forward) at heading 30° from north, in NED
    fwd = rotate(pose["pose"]["orientation"], np.array([1.0, 0, 0]))
    np.testing.assert_allclose(fwd, [math.cos(yaw), math.sin(yaw), 0.0], atol=1e-12)
    arrow = sink.on(scene.TOPIC_MODEL)[0]["entities"][0]["arrows"][0]
    ratio = math.hypot(3.0, 4.0 + 9.80665) / 9.80665  # |a - g| / g with g = (0, 0, 9.81) in NED
    assert arrow["shaft_length"] + arrow["head_length"] == pytest.approx(scene.HOVER_ARROW_M * ratio)


def test_a_position_of_zero_zero_is_no_fix() -> None:
    # ArduPilot's GLOBAL_POSITION_INT before its GPS has a fix: not a point off Africa on the map
    s, sink, clock = new_scene()
    for _ in range(150):  # 3 s of 0, 0 at 50 Hz: the track is derived instead
        s.global_position(0.0, 0.0, 0.0)
        s.telemetry(np.zeros(3), np.array([1.0, 0, 0, 0]))
        clock.advance(0.02)
    fixes = sink.on(scene.TOPIC_FIX)
    assert fixes
    assert all(abs(f["latitude"] - HOME.lat_deg) < 1e-6 for f in fixes)
    s.vehicle_home(0.0, 0.0, 0.0)
    assert not sink.on(scene.TOPIC_VEHICLE_HOME)
    assert not [t for lvl, t in sink.events if lvl == "warning"]
