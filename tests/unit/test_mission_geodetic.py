"""Geodetic waypoints (lat, lon, alt) in mission YAML: converted through the home, WGS-84 (pymap3d).

Checked against a published reference (MathWorks' geodetic2enu example, Zermatt → Matterhorn), against an
independent WGS-84 ECEF → ENU formula written here, and by a round trip geodetic → local → geodetic.
"""

from __future__ import annotations

import math

import pytest

from gcs.errors import MissionError
from gcs.mission import Home, parse_mission
from gcs.mission.loader import geodetic_to_local, local_to_geodetic

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def ecef(lat_deg: float, lon_deg: float, h_m: float) -> tuple[float, float, float]:
    """WGS-84 geodetic → ECEF (the textbook closed form)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * math.sin(lat) ** 2)
    return ((n + h_m) * math.cos(lat) * math.cos(lon), (n + h_m) * math.cos(lat) * math.sin(lon),
            (n * (1.0 - WGS84_E2) + h_m) * math.sin(lat))  # fmt: skip


def enu_independent(lat: float, lon: float, h: float, lat0: float, lon0: float, h0: float) -> list[float]:
    x, y, z = (a - b for a, b in zip(ecef(lat, lon, h), ecef(lat0, lon0, h0), strict=True))
    p, q = math.radians(lat0), math.radians(lon0)
    east = -math.sin(q) * x + math.cos(q) * y
    north = -math.sin(p) * math.cos(q) * x - math.sin(p) * math.sin(q) * y + math.cos(p) * z
    up = math.cos(p) * math.cos(q) * x + math.cos(p) * math.sin(q) * y + math.sin(p) * z
    return [east, north, up]


def test_ecef_formula_matches_the_wgs84_definition() -> None:
    assert ecef(0, 0, 0) == pytest.approx((WGS84_A, 0, 0), abs=1e-6)
    assert ecef(90, 0, 0)[2] == pytest.approx(6356752.314245, abs=1e-5)  # WGS-84 semi-minor axis b


def test_published_reference_zermatt_matterhorn() -> None:
    # MathWorks geodetic2enu documentation: Matterhorn (45.976, 7.658, 4531) from Zermatt (46.017, 7.750,
    # 1673), WGS-84 ellipsoidal heights: xEast -7134.8, yNorth -4556.3, zUp 2852.4 (printed to 5 digits).
    zermatt = Home(46.017, 7.750, 1673.0)
    e, n, u = geodetic_to_local(45.976, 7.658, 4531.0, "amsl", zermatt, "enu")
    assert (e, n, u) == pytest.approx((-7134.8, -4556.3, 2852.4), abs=0.05)
    assert [e, n, u] == pytest.approx(enu_independent(45.976, 7.658, 4531.0, 46.017, 7.750, 1673.0), abs=1e-6)
    north, east, down = geodetic_to_local(45.976, 7.658, 4531.0, "amsl", zermatt, "ned")
    assert (north, east, down) == pytest.approx((n, e, -u), abs=1e-9)


@pytest.mark.parametrize(
    ("home", "point"),
    [
        (Home(47.3977, 8.5456, 488.0), (47.3986, 8.5431, 30.0)),
        (Home(-33.8688, 151.2093, 10.0), (-33.87, 151.21, 120.0)),
        (Home(0.0, 179.999, 0.0), (0.001, -179.999, 50.0)),  # across the antimeridian
        (Home(78.2232, 15.6267, 5.0), (78.2301, 15.6, 200.0)),
    ],
)
def test_against_independent_formula_and_round_trip(home: Home, point: tuple[float, float, float]) -> None:
    lat, lon, rel = point
    for frame in ("enu", "ned"):
        pos = geodetic_to_local(lat, lon, rel, "relative", home, frame)
        enu = enu_independent(lat, lon, home.alt_m + rel, home.lat_deg, home.lon_deg, home.alt_m)
        expected = enu if frame == "enu" else [enu[1], enu[0], -enu[2]]
        assert list(pos) == pytest.approx(expected, abs=1e-6)
        back = local_to_geodetic(pos, home, frame)
        # 1 mm on the ground: 1e-3 m / 6.4e6 m rad ~ 9e-9 degrees
        assert abs(back[0] - lat) * 111_000 < 1e-3
        assert abs(math.remainder(back[1] - lon, 360)) * 111_000 * math.cos(math.radians(lat)) < 1e-3
        assert back[2] == pytest.approx(home.alt_m + rel, abs=1e-3)


HOME = "home: {lat: 47.3977, lon: 8.5456, alt: 488.0}\n"
LAST = "  - {x: 1, y: 0, z: 1}\n"


def test_yaml_geodetic_waypoints_relative_by_default_amsl_when_asked() -> None:
    m = parse_mission(
        HOME
        + """waypoints:
  - {lat: 47.3977, lon: 8.5456, alt: 1.5}
  - {lat: 47.3977, lon: 8.5456, alt: 491.0, alt_frame: amsl}
  - {x: 4, y: 0, z: 2}
"""
    )
    assert m.waypoints[0].pos_m == pytest.approx((0, 0, 1.5), abs=1e-6)
    assert m.waypoints[1].pos_m == pytest.approx((0, 0, 3.0), abs=1e-6)
    m2 = parse_mission(HOME + "frame: ned\nalt_frame: amsl\nwaypoints:\n"
                       "  - {lat: 47.3977, lon: 8.5456, alt: 489.5}\n"
                       "  - {lat: 47.3978, lon: 8.5456, alt: 489.5}\n")  # fmt: skip
    assert m2.waypoints[0].pos_m == pytest.approx((0, 0, -1.5), abs=1e-6)
    assert m2.waypoints[1].x_m == pytest.approx(11.12, abs=0.01)  # 1e-4 degree of latitude north


def test_geodetic_square_equals_the_local_square() -> None:
    local = parse_mission(HOME + "waypoints:\n  - {x: 0, y: 0, z: 1.5}\n  - {x: 4, y: 0, z: 2}\n"
                          "  - {x: 4, y: 4, z: 2}\n")  # fmt: skip
    lines = []
    for w in local.waypoints:
        lat, lon, alt = local_to_geodetic(w.pos_m, Home(47.3977, 8.5456, 488.0), "enu")
        lines.append(f"  - {{lat: {lat:.10f}, lon: {lon:.10f}, alt: {alt:.4f}, alt_frame: amsl}}\n")
    geo = parse_mission(HOME + "waypoints:\n" + "".join(lines))
    for a, b in zip(local.waypoints, geo.waypoints, strict=True):
        assert math.dist(a.pos_m, b.pos_m) < 1e-3


@pytest.mark.parametrize(
    ("text", "where", "what"),
    [
        ("waypoints:\n  - {lat: 47, lon: 8, alt: 1}\n" + LAST, "2:11", "needs the mission's home"),
        (HOME + "waypoints:\n  - {lat: 47, lon: 8, alt: 1, x: 2}\n" + LAST, "3:11",
         "either local (x, y, z) or geodetic"),
        (HOME + "waypoints:\n  - {lat: 91, lon: 8, alt: 1}\n" + LAST, "3:11", "<= 90"),
        (HOME + "waypoints:\n  - {lat: 47, lon: -180.5, alt: 1}\n" + LAST, "3:20", ">= -180"),
        (HOME + "waypoints:\n  - {lat: 47, lon: 8}\n" + LAST, "3:5", "missing required key 'alt'"),
        (HOME + "waypoints:\n  - {lat: 47, lon: 8, alt: 1, alt_frame: agl}\n" + LAST, "3:42",
         "expected one of relative, amsl"),
        (HOME + "alt_frame: msl\nwaypoints:\n  - {x: 0, y: 0, z: 1}\n" + LAST, "2:12",
         "expected one of relative, amsl"),
        (HOME + "waypoints:\n  - {lat: -47, lon: 8, alt: 1}\n" + LAST, "3:11", "km from home"),
    ],
)  # fmt: skip
def test_geodetic_errors_are_located(text: str, where: str, what: str) -> None:
    with pytest.raises(MissionError) as err:
        parse_mission(text, source="m.yaml")
    message = str(err.value)
    assert f"m.yaml:{where}:" in message, message
    assert what in message, message
