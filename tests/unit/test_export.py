"""``gcs export``: the planned trajectory as a polyline within the tolerance, in QGC, WPL, KML and GeoJSON.

Round trips: the exported .plan and .waypoints re-read with gcs's own readers give points on the trajectory
whose polyline holds every densely sampled trajectory point within the tolerance; KML and GeoJSON parse
(xml.etree, json) to the same coordinates.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import gcs
from gcs.errors import MissionError
from gcs.export import distance_to_polyline, export, polyline, simplify
from gcs.mission import Home, load_mission, parse_mission
from gcs.mission.loader import geodetic_to_local

ROOT = Path(__file__).resolve().parents[2]
SQUARE = ROOT / "missions" / "square.yaml"
NED = """frame: ned
home: {lat: -35.3632, lon: 149.1652, alt: 584.0}
planner: {speed: 3.0}
waypoints:
  - {x: 0, y: 0, z: -2, yaw_deg: 0}
  - {x: 10, y: 5, z: -6, yaw_deg: 120}
  - {x: 0, y: 12, z: -4, yaw_deg: -90}
"""


def _dense(traj: gcs.planning.Trajectory) -> np.ndarray:
    return np.asarray(traj.position(np.linspace(traj.start_time, traj.end_time, 20001)))


def _enu(mission: gcs.mission.Mission, pos: np.ndarray) -> np.ndarray:
    return pos[:, [1, 0, 2]] * [1, 1, -1] if mission.frame == "ned" else pos


def test_douglas_peucker_keeps_what_it_must() -> None:
    pts = np.array([[0, 0, 0], [1, 0.05, 0], [2, 0, 0], [3, 1, 0], [4, 0, 0]], dtype=float)
    assert simplify(pts, 0.1).tolist() == [0, 2, 3, 4]
    assert simplify(pts, 0.01).tolist() == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("tolerance", [0.5, 0.1, 0.01])
def test_polyline_is_within_tolerance_of_the_whole_trajectory(tolerance: float) -> None:
    traj = gcs.plan(SQUARE).trajectory
    line = polyline(traj, tolerance)
    error = distance_to_polyline(_dense(traj), line.pos_m)
    assert float(np.max(error)) <= tolerance
    assert line.max_error_m <= tolerance
    assert set(np.round(traj.waypoint_times, 9)) <= set(np.round(line.t_s, 9))  # the waypoints are kept
    assert len(line.t_s) < {0.5: 12, 0.1: 25, 0.01: 80}[tolerance]


@pytest.mark.parametrize("fmt", ["plan", "waypoints"])
@pytest.mark.parametrize("source", ["square", "ned"])
def test_plan_and_waypoints_round_trip_through_our_readers(tmp_path: Path, fmt: str, source: str) -> None:
    mission = load_mission(SQUARE) if source == "square" else parse_mission(NED, source="ned.yaml")
    text, line, _ = export(mission, fmt, tolerance_m=0.05)  # type: ignore[arg-type]
    out = tmp_path / f"back.{fmt}"
    out.write_text(text)
    back = load_mission(out)
    assert back.home == mission.home
    pts = np.array([w.pos_m for w in back.waypoints])
    assert pts.shape == line.pos_m.shape
    traj = gcs.plan(mission).trajectory
    dense = _enu(mission, _dense(traj))
    assert float(np.max(np.linalg.norm(pts - _enu(mission, line.pos_m), axis=1))) < 1e-3  # on the curve
    assert float(np.max(distance_to_polyline(dense, pts))) <= 0.05 + 1e-3
    # the yaw: heading written, yaw read back (ENU), the trajectory's yaw at each point
    yaw_enu = line.yaw_rad if mission.frame == "enu" else math.pi / 2 - line.yaw_rad
    got = np.array([w.yaw_rad for w in back.waypoints])
    assert np.max(np.abs(np.remainder(got - yaw_enu + math.pi, 2 * math.pi) - math.pi)) < 1e-6


def _local(mission: gcs.mission.Mission, lon_lat_alt: list[list[float]]) -> np.ndarray:
    assert mission.home is not None
    return np.array(
        [geodetic_to_local(lat, lon, alt, "amsl", mission.home, "enu") for lon, lat, alt in lon_lat_alt]
    )


@pytest.mark.parametrize("source", ["square", "ned"])
def test_geojson_and_kml_parse_to_the_trajectory(source: str) -> None:
    mission = load_mission(SQUARE) if source == "square" else parse_mission(NED, source="ned.yaml")
    traj = gcs.plan(mission).trajectory
    dense = _enu(mission, _dense(traj))
    text, _, _ = export(mission, "geojson", tolerance_m=0.1)
    doc = json.loads(text)
    assert doc["type"] == "FeatureCollection"
    geometry = doc["features"][0]["geometry"]
    assert geometry["type"] == "LineString"
    pts = _local(mission, geometry["coordinates"])
    assert float(np.max(distance_to_polyline(dense, pts))) <= 0.1 + 1e-3
    assert doc["features"][1]["geometry"]["coordinates"] == pytest.approx(
        [mission.home.lon_deg, mission.home.lat_deg, mission.home.alt_m]
    )  # type: ignore[union-attr]
    kml, _, _ = export(mission, "kml", tolerance_m=0.1)
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.fromstring(kml)
    ls = root.find(".//k:LineString", ns)
    assert ls is not None
    assert ls.findtext("k:altitudeMode", namespaces=ns) == "absolute"
    coords = [
        [float(v) for v in c.split(",")] for c in (ls.findtext("k:coordinates", namespaces=ns) or "").split()
    ]
    assert np.max(np.abs(_local(mission, coords) - pts)) < 1e-3


def test_home_zermatt_independent_point() -> None:
    # An exported point, converted back by hand through the home: the export is geodetic about the home.
    mission = parse_mission("home: {lat: 46.017, lon: 7.750, alt: 1673}\nwaypoints:\n"
                            "  - {x: 0, y: 0, z: 0}\n  - {x: -7134.8, y: -4556.3, z: 2852.4}\n")  # fmt: skip
    text, _, _ = export(mission, "geojson", tolerance_m=1.0)
    lon, lat, alt = json.loads(text)["features"][0]["geometry"]["coordinates"][-1]
    # MathWorks' published pair (Zermatt → Matterhorn): ENU (-7134.8, -4556.3, 2852.4) is 45.976, 7.658, 4531
    assert (lat, lon) == pytest.approx((45.976, 7.658), abs=5e-4)  # published to 3 decimals
    assert alt == pytest.approx(4531.0, abs=0.1)  # the ENU values are published to 0.1 m
    assert Home(46.017, 7.750, 1673.0) == mission.home


def test_a_hover_is_one_point_and_the_export_reads_back(tmp_path: Path) -> None:
    mission = parse_mission("home: {lat: 47.3977, lon: 8.5456, alt: 488}\nwaypoints:\n"
                            "  - {x: 0, y: 0, z: 1, t: 0}\n  - {x: 0, y: 0, z: 1, t: 2}\n"
                            "  - {x: 2, y: 0, z: 1, t: 5}\n  - {x: 2, y: 0, z: 1, t: 7}\n")  # fmt: skip
    text, line, _ = export(mission, "waypoints", tolerance_m=0.1)
    assert line.t_s[0] == 0.0
    assert line.t_s[-1] == 7.0
    out = tmp_path / "hover.waypoints"
    out.write_text(text)
    back = load_mission(out)  # no zero-length segment
    assert back.waypoints[0].pos_m == pytest.approx((0, 0, 1), abs=1e-4)
    assert back.waypoints[-1].pos_m == pytest.approx((2, 0, 1), abs=1e-4)


def test_export_needs_a_home() -> None:
    mission = parse_mission("waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n", source="m.yaml")
    with pytest.raises(MissionError, match=r"m\.yaml:1:1: home: exporting needs the mission's home"):
        export(mission, "kml")


def _gcs(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {"PYTHONPATH": str(ROOT), "PATH": ""}
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *args], capture_output=True, text=True,
                          timeout=120, check=False, cwd=cwd, env=env)  # fmt: skip


def test_cli_export_writes_and_refuses_cleanly(tmp_path: Path) -> None:
    ok = _gcs("export", str(SQUARE), "--to", "waypoints", "--tolerance", "0.05", cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    assert "wrote square-trajectory.waypoints" in ok.stdout
    assert (tmp_path / "square-trajectory.waypoints").read_text().startswith("QGC WPL 110")
    bad_tol = _gcs("export", str(SQUARE), "--to", "kml", "--tolerance", "0", "-o", "x.kml", cwd=tmp_path)
    assert bad_tol.returncode == 2
    assert "--tolerance must be in" in bad_tol.stderr
    nohome = tmp_path / "nohome.yaml"
    nohome.write_text("waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n")
    refused = _gcs("export", str(nohome), "--to", "geojson", "-o", "x.geojson", cwd=tmp_path)
    assert refused.returncode == 2
    assert "exporting needs the mission's home" in refused.stderr
    missing_dir = _gcs("export", str(SQUARE), "--to", "plan", "-o", "no/such/dir/x.plan", cwd=tmp_path)
    assert missing_dir.returncode == 1
    for r in (bad_tol, refused, missing_dir):
        assert "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["nohome.yaml", "square-trajectory.waypoints"]


# ----- the fence --------------------------------------------------------------------------------------------
POLYGON = ROOT / "missions" / "polygon_fence.yaml"


def _shoelace(xy: np.ndarray) -> float:
    return 0.5 * float(np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1]))


@pytest.mark.parametrize("frame", ["enu", "ned"])
def test_a_polygon_fence_is_exported_to_plan_geojson_and_kml(tmp_path: Path, frame: str) -> None:
    mission = load_mission(POLYGON)
    if frame == "ned":  # the same ground outline and route written in NED: (x, y, z) → (y, x, −z)
        text = POLYGON.read_text().replace("frame: enu", "frame: ned")
        text = text.replace("[[-1, -1], [7, -1], [7, 2], [2, 2], [2, 7], [-1, 7]]",
                            "[[-1, -1], [-1, 7], [2, 7], [2, 2], [7, 2], [7, -1]]")  # fmt: skip
        text = text.replace("z: [0, 4]", "z: [-4, 0]")
        for x, y, z in [
            ("0.5", "0.5", "1.5"),
            ("0.5", "5.5", "2.0"),
            ("0.5", "1.0", "2.0"),
            ("5.5", "0.5", "1.5"),
        ]:
            text = text.replace(f"{{x: {x}, y: {y}, z: {z}", f"{{x: {y}, y: {x}, z: -{z}")
        mission = parse_mission(text, source="ned.yaml")
    assert mission.fence is not None
    outline = mission.fence.horizontal_polygon()
    assert outline is not None
    east_north = np.array(outline) if frame == "enu" else np.array(outline)[:, ::-1]
    expected = {tuple(v) for v in np.round(east_north, 6)}
    # .plan: re-read by gcs's own reader, the same polygon (east, north of home) to a millimetre
    plan, _, _ = export(mission, "plan")
    assert json.loads(plan)["geoFence"]["circles"] == []
    out = tmp_path / "back.plan"
    out.write_text(plan)
    back = load_mission(out).fence
    assert back is not None
    assert back.polygon is not None
    assert back.z_m is None  # a QGC geofence has no floor or ceiling
    assert {tuple(v) for v in np.round(back.polygon, 3)} == {tuple(v) for v in np.round(east_north, 3)}
    # GeoJSON: a closed counter-clockwise ring [lon, lat]
    doc = json.loads(export(mission, "geojson")[0])
    (fence,) = [f for f in doc["features"] if f["geometry"]["type"] == "Polygon"]
    (ring,) = fence["geometry"]["coordinates"]
    assert ring[0] == ring[-1]
    local = _local(mission, [[lon, lat, mission.home.alt_m] for lon, lat in ring[:-1]])  # type: ignore[union-attr]
    assert {tuple(v) for v in np.round(local[:, :2], 3)} == {tuple(v) for v in np.round(east_north, 3)}
    assert _shoelace(local[:, :2]) > 0
    assert len(expected) == len(ring) - 1
    assert fence["properties"]["shape"] == "polygon"
    assert fence["properties"]["margin_m"] == 0.3
    # KML: a Polygon placemark, the same ring
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.fromstring(export(mission, "kml")[0])
    text_coords = root.findtext(".//k:Polygon//k:coordinates", namespaces=ns) or ""
    kml_ring = [[float(v) for v in c.split(",")] for c in text_coords.split()]
    np.testing.assert_allclose(kml_ring, ring, atol=1e-9)


def test_box_and_cylinder_fences_are_exported_as_qgc_reads_them(tmp_path: Path) -> None:
    square = load_mission(SQUARE)
    out = tmp_path / "square.plan"
    out.write_text(export(square, "plan")[0])
    back = load_mission(out).fence
    assert back is not None
    assert back.radius_m == 8.0  # the cylinder: a circle about home
    assert json.loads(export(square, "geojson")[0])["features"][2:] == []  # no outline to draw
    boxed = SQUARE.read_text().replace("{cylinder: {radius: 8, z: [0, 4]}, margin: 0.3}",
                                       "{box: {x: [-1, 5], y: [-2, 6], z: [0, 4]}}")  # fmt: skip
    mission = parse_mission(boxed, source="boxed.yaml")
    out.write_text(export(mission, "plan")[0])
    back = load_mission(out).fence
    assert back is not None
    assert back.box is not None
    np.testing.assert_allclose([back.box[0], back.box[1]], [(-1, 5), (-2, 6)], atol=1e-3)
    assert back.box[2] is None
