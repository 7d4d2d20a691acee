"""What of a mission's fence a PX4 or ArduPilot vehicle holds: parameters and the polygon that goes up by the
fence protocol, in either mission frame."""

from __future__ import annotations

from gcs.link.vehicle_fence import CEILING, RADIUS, ardupilot_fence, px4_fence, vehicle_fence
from gcs.mission.model import Fence


def test_a_cylinder_is_the_radius_and_the_ceiling_above_home_in_either_frame() -> None:
    enu = px4_fence(Fence(radius_m=8.0, z_m=(0.5, 4.0)), "enu")
    ned = px4_fence(Fence(radius_m=8.0, z_m=(-4.0, -0.5)), "ned")  # the same cylinder, z down
    for vf in (enu, ned):
        assert vf.params == {RADIUS: 8.0, CEILING: 4.0}
        assert len(vf.left_out) == 1
        assert "floor (0.5 m above home)" in vf.left_out[0]


def test_no_height_bounds_set_only_the_radius() -> None:
    vf = px4_fence(Fence(radius_m=3.0), "enu")
    assert vf.params == {RADIUS: 3.0}
    assert vf.left_out == ()


def test_a_floor_below_home_needs_no_note_but_a_ceiling_at_home_cannot_be_set() -> None:
    assert px4_fence(Fence(radius_m=3.0, z_m=(-2.0, 5.0)), "enu").left_out == ()
    vf = px4_fence(Fence(radius_m=3.0, z_m=(-5.0, 0.0)), "enu")
    assert vf.params == {RADIUS: 3.0}
    assert "GF_MAX_VER_DIST must be > 0" in vf.left_out[0]


def test_a_box_is_an_inclusion_polygon_of_its_corners_and_its_ceiling() -> None:
    vf = px4_fence(Fence(box=((-5.0, 5.0), (-2.0, 4.0), (0.0, 3.0))), "enu")
    assert vf.params == {CEILING: 3.0}
    assert vf.polygon_xy_m is not None
    assert sorted(vf.polygon_xy_m) == [(-5.0, -2.0), (-5.0, 4.0), (5.0, -2.0), (5.0, 4.0)]
    assert vf.left_out == ()
    ap = ardupilot_fence(Fence(box=((-5.0, 5.0), (-2.0, 4.0), (0.0, 3.0))), "enu")
    assert ap.or_bits == {"FENCE_TYPE": 4 | 1}  # polygon and ceiling
    assert list(ap.params) == ["FENCE_ALT_MAX", "FENCE_ENABLE"]
    assert ap.polygon_xy_m == vf.polygon_xy_m


def test_a_box_without_both_horizontal_bounds_is_its_ceiling_and_says_so() -> None:
    vf = px4_fence(Fence(box=((-5.0, 5.0), None, (0.0, 3.0))), "enu")
    assert vf.params == {CEILING: 3.0}
    assert vf.polygon_xy_m is None
    assert "no horizontal fence" in vf.left_out[0]


def test_a_polygon_goes_up_as_it_is_with_its_heights() -> None:
    square = ((0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (2.0, 6.0), (0.0, 4.0))
    vf = px4_fence(Fence(polygon=square, z_m=(-4.0, -0.5)), "ned")
    assert vf.polygon_xy_m == square
    assert vf.params == {CEILING: 4.0}
    assert "floor (0.5 m above home)" in vf.left_out[0]


def test_ardupilot_gets_the_circle_and_ceiling_bits_and_the_enable_last() -> None:
    vf = ardupilot_fence(Fence(radius_m=8.0, z_m=(-4.0, -0.5)), "ned")
    assert list(vf.params) == ["FENCE_RADIUS", "FENCE_ALT_MAX", "FENCE_ENABLE"]
    assert vf.params == {"FENCE_RADIUS": 8.0, "FENCE_ALT_MAX": 4.0, "FENCE_ENABLE": 1.0}
    assert vf.or_bits == {"FENCE_TYPE": 1 | 2}
    assert vf.int_params == {"FENCE_TYPE", "FENCE_ENABLE"}
    assert vf.action == "FENCE_ACTION"
    assert "floor (0.5 m above home)" in vf.left_out[0]
    no_ceiling = ardupilot_fence(Fence(radius_m=8.0), "enu")
    assert no_ceiling.or_bits == {"FENCE_TYPE": 2}
    assert "FENCE_ALT_MAX" not in no_ceiling.params


def test_the_autopilot_picks_the_parameter_set() -> None:
    fence = Fence(radius_m=5.0)
    assert vehicle_fence(fence, "enu", ardupilot=False).params == {RADIUS: 5.0}
    assert vehicle_fence(fence, "enu", ardupilot=True).params == {"FENCE_RADIUS": 5.0, "FENCE_ENABLE": 1.0}
    box = Fence(box=((-5.0, 5.0), None, None))
    assert vehicle_fence(box, "enu", ardupilot=True).params == {}  # nothing to hold
    assert "no horizontal fence" in vehicle_fence(box, "enu", ardupilot=True).left_out[0]
