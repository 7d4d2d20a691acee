"""Polygon fences: the file format, the model's excess, the exact trajectory check, and ``gcs plan``.

The trajectory checks are compared with dense sampling of a distance written here (segment distance by
clipped projection, inside by the winding number), independent of :mod:`gcs.mission.polygon`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gcs.cli.main import main
from gcs.errors import MissionError
from gcs.mission import Fence, parse_mission
from gcs.mission.polygon import crossing_edges, narrowest_width_m
from gcs.planning import Trajectory, plan_mission
from gcs.planning.fence import FenceViolation, fence_check

L_SHAPE = ((0.0, 0.0), (6.0, 0.0), (6.0, 2.0), (2.0, 2.0), (2.0, 6.0), (0.0, 6.0))  # notch at x, y > 2
L_YAML = "[[0, 0], [6, 0], [6, 2], [2, 2], [2, 6], [0, 6]]"


def _text(waypoints: list[tuple[float, float]], fence: str | None, extra: str = "") -> str:
    lines = ["name: poly", *([f"fence: {fence}"] if fence else []), *([extra] if extra else []), "waypoints:"]
    lines += [f"  - {{x: {x}, y: {y}, z: 1}}" for x, y in waypoints]
    return "\n".join(lines) + "\n"


def _issues(fence: str) -> list[str]:
    with pytest.raises(MissionError) as info:
        parse_mission(_text([(1, 1), (1, 5)], fence), source="m.yaml")
    return [str(i) for i in info.value.issues]


def _signed_distance(vertices: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(+ inside) distance of ``pts`` (N, 2) to the polygon boundary, by brute force."""
    a, b = vertices, np.roll(vertices, -1, axis=0)
    best = np.full(len(pts), np.inf)
    winding = np.zeros(len(pts))
    for (ax, ay), (bx, by) in zip(a, b, strict=True):
        dx, dy = bx - ax, by - ay
        u = np.clip(((pts[:, 0] - ax) * dx + (pts[:, 1] - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
        best = np.minimum(best, np.hypot(pts[:, 0] - ax - u * dx, pts[:, 1] - ay - u * dy))
        rax, ray, rbx, rby = ax - pts[:, 0], ay - pts[:, 1], bx - pts[:, 0], by - pts[:, 1]
        winding += np.arctan2(rax * rby - ray * rbx, rax * rbx + ray * rby)  # the angle a-p-b subtends
    inside = np.abs(winding) > np.pi
    return np.where(inside, best, -best)


def _dense_excess(traj: Trajectory, vertices: tuple[tuple[float, float], ...], margin_m: float) -> float:
    t = np.linspace(traj.start_time, traj.end_time, 100_001)
    pos = traj.position(t)
    return float(np.max(margin_m - _signed_distance(np.asarray(vertices), pos[:, :2])))


# ----- the file format and the model ------------------------------------------------------------------------
def test_a_polygon_fence_loads_counter_clockwise() -> None:
    clockwise = "[[0, 6], [2, 6], [2, 2], [6, 2], [6, 0], [0, 0]]"
    for vertices in (L_YAML, clockwise):
        fence = parse_mission(
            _text([(1, 1), (1, 5)], f"{{polygon: {{vertices: {vertices}, z: [0, 3]}}}}")
        ).fence
        assert fence is not None
        assert fence.shape == "polygon"
        assert fence.z_m == (0.0, 3.0)
        assert fence.box is None
        assert fence.radius_m is None
        assert fence.horizontal_polygon() == fence.polygon
        assert set(fence.polygon or ()) == set(L_SHAPE)
        ring = np.asarray(fence.polygon)
        area = float(np.sum(ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1) * ring[:, 1]))
        assert area == pytest.approx(2 * 20.0)  # positive: counter-clockwise
    assert fence.describe().startswith("polygon (")
    assert "z in [0, 3]" in fence.describe()


def test_horizontal_polygon_of_each_shape() -> None:
    box = Fence(box=((-1.0, 5.0), (0.0, 2.0), None))
    assert box.horizontal_polygon() == ((-1.0, 0.0), (5.0, 0.0), (5.0, 2.0), (-1.0, 2.0))
    assert Fence(box=(None, None, (0.0, 3.0))).horizontal_polygon() is None
    assert Fence(box=((0.0, 1.0), None, None)).horizontal_polygon() is None
    assert Fence(radius_m=5.0).horizontal_polygon() is None


def test_excess_of_a_point_is_the_margin_less_its_signed_distance(rng: np.random.Generator) -> None:
    fence = Fence(polygon=L_SHAPE, margin_m=0.3, z_m=(0.0, 3.0))
    pts = rng.uniform(-2.0, 8.0, size=(400, 2))
    expected = 0.3 - _signed_distance(np.asarray(L_SHAPE), pts)
    got = np.array([fence.excess_m((x, y, 1.5))[0] for x, y in pts])
    np.testing.assert_allclose(got, expected, atol=1e-12)
    assert fence.excess_m((3.0, 2.5, 1.5)) == pytest.approx((0.8, "polygon edge 2 ((6,2)→(2,2))"))
    assert fence.excess_m((1.0, 1.0, 2.9)) == pytest.approx((0.2, "z max 3"))


@pytest.mark.parametrize(
    ("fence", "where"),
    [
        (
            "{polygon: {vertices: [[0, 0], [6, 0]]}}",
            "m.yaml:2:29: fence.polygon.vertices: expected a list of 3 to 1000 vertices [x, y]",
        ),
        ("{polygon: {z: [0, 3]}}", "m.yaml:2:18: fence.polygon.vertices: missing required key 'vertices'"),
        (
            "{polygon: {vertices: [[0, 0], [6, 0], [6, .nan]]}}",
            "m.yaml:2:50: fence.polygon.vertices[2][1]: expected a finite number",
        ),
        (
            "{polygon: {vertices: [[0, 0], [6, 0], 6]}}",
            "m.yaml:2:46: fence.polygon.vertices[2]: expected a vertex [x, y]",
        ),
        (
            "{polygon: {vertices: [[0, 0], [6, 0], [6, 0], [0, 6]]}}",
            "m.yaml:2:46: fence.polygon.vertices[2]: expected a vertex other than [1]",
        ),
        (
            "{polygon: {vertices: [[0, 0], [6, 0], [0, 6], [0, 0]]}}",
            "m.yaml:2:54: fence.polygon.vertices[3]: expected a vertex other than [0]",
        ),
        (
            "{polygon: {vertices: [[0, 0], [6, 6], [6, 0], [0, 6]]}}",
            "m.yaml:2:30: fence.polygon.vertices[0]: edge 0 ([0]→[1]) meets edge 2 ([2]→[3])",
        ),
        (
            "{polygon: {vertices: [[0, 0], [6, 0], [3, 0]]}}",
            "m.yaml:2:30: fence.polygon.vertices[0]: edge 0 ([0]→[1]) meets edge 1 ([1]→[2])",
        ),
        (
            "{polygon: {vertices: " + L_YAML + ", z: [3, 0]}}",
            "m.yaml:2:82: fence.polygon.z: expected min < max",
        ),
        (
            "{polygon: {vertices: " + L_YAML + "}, margin: 2.6}",
            "m.yaml:2:88: fence.margin: expected less than half the fence's narrowest size (polygon area",
        ),
        (
            "{polygon: {vertices: [[0, 0], [10, 0], [10, 1], [0, 1]]}, margin: 0.5}",
            "m.yaml:2:74: fence.margin: expected less than half the fence's narrowest size (polygon width 1",
        ),
        (
            "{polygon: {vertices: " + L_YAML + "}, box: {z: [0, 1]}}",
            "m.yaml:2:8: fence: expected exactly one of",
        ),
        ("{polygon: {vertices: " + L_YAML + ", w: 1}}", "m.yaml:2:79: fence.polygon.w: unknown key 'w'"),
    ],
)
def test_a_bad_polygon_fence_is_a_located_error(fence: str, where: str) -> None:
    issues = _issues(fence)
    assert any(i.startswith(where) for i in issues), issues


def test_simplicity_refuses_touching_but_not_reflex_corners() -> None:
    assert crossing_edges(L_SHAPE) is None  # non-convex is fine
    assert crossing_edges([(0, 0), (4, 0), (4, 4), (2, 1), (0, 4)]) is None  # a deep notch
    assert crossing_edges([(0, 0), (4, 0), (4, 2), (2, 0), (0, 2)]) == (0, 2)  # vertex 3 on edge 0
    assert crossing_edges([(0, 0), (4, 0), (4, 4), (0, 4), (2, 0)]) is not None  # vertex 4 on edge 0
    assert narrowest_width_m([(0, 0), (10, 0), (10, 1), (0, 1)]) == pytest.approx(1.0)
    assert narrowest_width_m([(0, 0), (4, 0), (0, 3)]) == pytest.approx(2.4)  # the height onto the hypotenuse


def test_up_to_1000_vertices_are_read() -> None:
    def ring(n: int) -> str:
        angles = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        return json.dumps([[round(100 * np.cos(a), 6), round(100 * np.sin(a), 6)] for a in angles])

    fence = parse_mission(_text([(1, 1), (1, 5)], f"{{polygon: {{vertices: {ring(1000)}}}}}")).fence
    assert fence is not None
    assert len(fence.polygon or ()) == 1000
    issues = _issues(f"{{polygon: {{vertices: {ring(1001)}}}}}")
    assert issues[0].startswith("m.yaml:2:29: fence.polygon.vertices: expected a list of 3 to 1000 vertices")
    assert issues[0].endswith("got 1001 vertices")


def test_a_waypoint_outside_the_polygon_less_its_margin_is_located() -> None:
    with pytest.raises(MissionError) as info:
        parse_mission(
            _text([(1, 1), (3, 3)], f"{{polygon: {{vertices: {L_YAML}}}, margin: 0.3}}"), source="m.yaml"
        )
    (issue,) = (str(i) for i in info.value.issues)
    assert issue.startswith(
        "m.yaml:5:5: waypoints[1]: (3, 3, 1) lies 1.3 m outside the fence less its margin"
    )
    assert "beyond its polygon edge" in issue


# ----- the continuous-time check ----------------------------------------------------------------------------
CASES = {
    # the turn at (1, 0.3) swings out below y = 0 between waypoints 1 and 2
    "pokes_out": ([(1, 5), (1, 0.3), (5, 0.3), (5, 1.5)], 0.3),
    # a straight line across the notch: farthest out at (3, 3), equally near two edges
    "crosses_the_notch": ([(1, 5), (5, 1)], 0.0),
    # inside the L, but cutting the inner corner within the margin of the vertex (2, 2)
    "grazes": ([(1, 5), (1.5, 3), (3, 1.5), (5, 1)], 0.3),
    "well_inside": ([(1, 5), (1, 1), (5, 1)], 0.3),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_polygon_check_matches_dense_sampling(case: str) -> None:
    waypoints, margin = CASES[case]
    traj = plan_mission(parse_mission(_text(waypoints, None)))
    fence = Fence(polygon=L_SHAPE, margin_m=margin)
    check = fence_check(traj, fence)
    dense = _dense_excess(traj, L_SHAPE, margin)
    assert check.excess_m >= dense - 1e-9  # never below what samples see
    assert check.excess_m == pytest.approx(dense, abs=1e-6)  # and exact to rounding
    assert fence.excess_m(check.pos_m) == pytest.approx((check.excess_m, check.face), abs=1e-9)
    np.testing.assert_allclose(traj.position(check.t_s), check.pos_m, atol=1e-9)
    assert check.face.startswith("polygon edge ")
    expected = {"pokes_out": check.excess_m > 1.0 + margin, "crosses_the_notch": check.excess_m > 0.99,
                "grazes": 0.0 < check.excess_m < margin, "well_inside": check.excess_m < -0.1}  # fmt: skip
    assert expected[case], check
    assert check.inside == (case == "well_inside")


def test_random_non_convex_polygons_match_dense_sampling(rng: np.random.Generator) -> None:
    """Star-shaped polygons (3 to 30 vertices, reflex ones among them) about random routes, inside and out."""
    left = 0
    for _ in range(25):
        n = int(rng.integers(3, 31))
        angle, radius = np.sort(rng.uniform(0.0, 2.0 * np.pi, n)), rng.uniform(1.2, 6.0, n)
        vertices = tuple(
            (float(r * np.cos(a)), float(r * np.sin(a))) for a, r in zip(angle, radius, strict=True)
        )
        route = [
            (float(x), float(y)) for x, y in np.round(rng.uniform(-2.2, 2.2, (int(rng.integers(2, 6)), 2)), 3)
        ]
        traj = plan_mission(parse_mission(_text(route, None, f"planner: {{speed: {rng.uniform(1, 5):.2f}}}")))
        margin = float(rng.uniform(0.0, 0.3))
        fence = Fence(polygon=vertices, margin_m=margin)  # counter-clockwise: angles ascending
        check = fence_check(traj, fence)
        dense = _dense_excess(traj, vertices, margin)
        assert check.excess_m >= dense - 1e-9  # never below what samples see
        # at most the samples' spacing above them (where two edges are equally near, a kink between samples)
        assert check.excess_m <= dense + 1e-3
        assert fence.excess_m(check.pos_m)[0] == pytest.approx(check.excess_m, abs=1e-9)  # a vertex: 2 faces
        left += check.excess_m > margin
    assert 5 <= left <= 20, left  # both kinds of trajectory were checked


def test_the_notch_crossing_is_farthest_out_at_the_corner_bisector() -> None:
    traj = plan_mission(parse_mission(_text([(1, 5), (5, 1)], None)))
    check = fence_check(traj, Fence(polygon=L_SHAPE))
    assert check.excess_m == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(check.pos_m, (3.0, 3.0, 1.0), atol=1e-6)


def test_a_polygon_fence_bounds_z_too() -> None:
    traj = plan_mission(parse_mission(_text([(1, 5), (1, 1), (5, 1)], None)))
    check = fence_check(traj, Fence(polygon=L_SHAPE, z_m=(1.2, 3.0)))
    assert check.face == "z min 1.2"
    assert check.excess_m == pytest.approx(0.2, abs=1e-9)


def test_planning_refuses_a_trajectory_leaving_the_polygon() -> None:
    fence = f"{{polygon: {{vertices: {L_YAML}, z: [0, 3]}}, margin: 0.3}}"
    with pytest.raises(FenceViolation) as info:
        plan_mission(parse_mission(_text(CASES["pokes_out"][0], fence)))
    assert "beyond its polygon edge 0 ((0,0)→(6,0)) (polygon (0,0) (6,0) (6,2)" in str(info.value)
    assert info.value.check.segment == 1


def test_a_clockwise_fence_in_ned_is_checked_the_same() -> None:
    flipped = tuple((y, x) for x, y in L_SHAPE)  # ned: x north, y east; the same ground outline
    text = _text([(5, 1), (1, 5)], f"{{polygon: {{vertices: {json.dumps([list(v) for v in flipped])}}}}}")
    text = text.replace("name: poly", "name: poly\nframe: ned").replace("z: 1", "z: -1")
    fence = parse_mission(text).fence
    assert fence is not None
    assert fence.polygon is not None
    assert fence.polygon[0] != flipped[0] or fence.polygon[1] != flipped[1]  # clockwise: reversed
    traj = plan_mission(parse_mission(text.replace(text.split("\n")[2] + "\n", "")))
    assert fence_check(traj, fence).excess_m == pytest.approx(1.0, abs=1e-9)


# ----- gcs plan ---------------------------------------------------------------------------------------------
def test_gcs_plan_exits_3_when_the_trajectory_leaves_the_polygon(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(_text(CASES["pokes_out"][0], f"{{polygon: {{vertices: {L_YAML}}}, margin: 0.3}}"))
    assert main(["plan", str(path)]) == 3
    err = capsys.readouterr().err
    assert err.startswith("gcs plan: the trajectory leaves the fence less its margin in segment 1 ")
    assert "beyond its polygon edge 0 ((0,0)→(6,0))" in err


def test_gcs_plan_locates_a_waypoint_outside_the_polygon(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(_text([(1, 1), (3, 3)], f"{{polygon: {{vertices: {L_YAML}}}}}"))
    assert main(["plan", str(path)]) == 2
    assert f"{path}:5:5: waypoints[1]: (3, 3, 1) lies 1 m outside the fence" in capsys.readouterr().err


def test_gcs_plan_shows_the_clearance_of_a_polygon_fenced_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(_text(CASES["well_inside"][0], f"{{polygon: {{vertices: {L_YAML}}}, margin: 0.3}}"))
    assert main(["plan", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["fence"]["shape"] == "polygon"
    assert info["fence"]["clearance_m"] > 0.1
    assert info["fence"]["closest_face"].startswith("polygon edge ")
