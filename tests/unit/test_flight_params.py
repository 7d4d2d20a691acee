"""The parameters a flight sets for itself (loss failsafes, ArduPilot's attitude-thrust option), and their
restoration in reverse order."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from gcs.link.errors import LinkTimeout, ParamNotSet
from gcs.link.flight_params import Change, FlightParams, ardupilot_changes, px4_changes

AP_DEFAULTS = {
    "FS_GCS_ENABLE": 0.0,
    "FS_GCS_TIMEOUT": 5.0,
    "FS_OPTIONS": 16.0,
    "GUID_TIMEOUT": 3.0,
    "GUID_OPTIONS": 0.0,
    "MAV_GCS_SYSID": 255.0,
}  # ArduCopter 4.7 defaults
PX4_DEFAULTS = {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 0.0, "NAV_DLL_ACT": 0.0}


def _reader(params: dict[str, float], reads: list[str] | None = None) -> Callable[[str], float]:
    def read(name: str) -> float:
        if reads is not None:
            reads.append(name)
        if name not in params:
            raise LinkTimeout(f"parameter {name}: no PARAM_VALUE")
        return params[name]

    return read


def _changes(changes: list[Change]) -> dict[str, float]:
    return {c.name: c.value for c in changes}


def test_ardupilot_gcs_failsafe_off_becomes_land() -> None:
    out = FlightParams()
    changes = ardupilot_changes(_reader(AP_DEFAULTS), out, attitude=False, failsafe=True)
    assert _changes(changes)["FS_GCS_ENABLE"] == 5
    c = next(c for c in changes if c.name == "FS_GCS_ENABLE")
    assert c.is_int


@pytest.mark.parametrize("users", [1.0, 2.0, 5.0, 7.0])
def test_ardupilot_gcs_failsafe_chosen_by_the_user_is_kept(users: float) -> None:
    params = {**AP_DEFAULTS, "FS_GCS_ENABLE": users}
    changes = ardupilot_changes(_reader(params), FlightParams(), attitude=False, failsafe=True)
    assert "FS_GCS_ENABLE" not in _changes(changes)


def test_ardupilot_guided_timeout_is_cut_to_half_a_second_and_a_shorter_one_kept() -> None:
    changes = ardupilot_changes(_reader(AP_DEFAULTS), FlightParams(), attitude=False, failsafe=True)
    c = next(c for c in changes if c.name == "GUID_TIMEOUT")
    assert c.value == 0.5
    assert not c.is_int
    for kept in (0.3, 0.5):
        params = {**AP_DEFAULTS, "GUID_TIMEOUT": kept}
        changes = ardupilot_changes(_reader(params), FlightParams(), attitude=False, failsafe=True)
        assert "GUID_TIMEOUT" not in _changes(changes)


def test_ardupilot_attitude_mode_sets_guid_options_bit_3_keeping_the_others() -> None:
    params = {**AP_DEFAULTS, "GUID_OPTIONS": float(0b1000_0101)}
    changes = ardupilot_changes(_reader(params), FlightParams(), attitude=True, failsafe=False)
    assert _changes(changes) == {"GUID_OPTIONS": float(0b1000_1101)}  # bits 0, 2, 7 kept; bit 3 added
    assert changes[0].is_int
    already = {**AP_DEFAULTS, "GUID_OPTIONS": 8.0 + 64.0}
    assert ardupilot_changes(_reader(already), FlightParams(), attitude=True, failsafe=False) == []
    position = ardupilot_changes(_reader(params), FlightParams(), attitude=False, failsafe=False)
    assert position == []  # position targets need no thrust option


def test_ardupilot_attitude_mode_without_a_readable_guid_options_is_refused() -> None:
    params = {k: v for k, v in AP_DEFAULTS.items() if k != "GUID_OPTIONS"}
    with pytest.raises(LinkTimeout, match="GUID_OPTIONS"):
        ardupilot_changes(_reader(params), FlightParams(), attitude=True, failsafe=True)


def test_without_the_failsafe_nothing_changes_but_everything_is_read() -> None:
    reads: list[str] = []
    out = FlightParams()
    assert ardupilot_changes(_reader(AP_DEFAULTS, reads), out, attitude=False, failsafe=False) == []
    assert set(reads) >= {"FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "FS_OPTIONS", "GUID_TIMEOUT", "GUID_OPTIONS",
                          "MAV_GCS_SYSID"}  # fmt: skip
    assert out.before == AP_DEFAULTS  # what the vehicle would do is known and reported
    reads.clear()
    out = FlightParams()
    assert px4_changes(_reader(PX4_DEFAULTS, reads), out, failsafe=False) == []
    assert set(reads) == set(PX4_DEFAULTS)
    assert out.before == PX4_DEFAULTS


def test_a_gcs_sysid_other_than_ours_is_noted() -> None:
    out = FlightParams()
    ardupilot_changes(_reader({**AP_DEFAULTS, "MAV_GCS_SYSID": 254.0}), out, attitude=False, failsafe=True)
    assert len([n for n in out.notes if "254" in n and "255" in n]) == 1
    out = FlightParams()
    ardupilot_changes(_reader(AP_DEFAULTS), out, attitude=False, failsafe=True)
    assert out.notes == []  # 255, gcs's own: nothing to say
    out = FlightParams()
    ardupilot_changes(_reader(AP_DEFAULTS), out, attitude=False, failsafe=True, gcs_sysid=200)
    assert any("200" in n for n in out.notes)


def test_before_4_7_the_gcs_sysid_is_sysid_mygcs() -> None:
    old = {k: v for k, v in AP_DEFAULTS.items() if k != "MAV_GCS_SYSID"} | {"SYSID_MYGCS": 250.0}
    out = FlightParams()
    ardupilot_changes(_reader(old), out, attitude=False, failsafe=True)
    assert out.before["SYSID_MYGCS"] == 250.0
    assert any("250" in n for n in out.notes)


def test_an_unreadable_gcs_failsafe_is_a_note_not_a_change() -> None:
    params = {k: v for k, v in AP_DEFAULTS.items() if k != "FS_GCS_ENABLE"}
    out = FlightParams()
    changes = ardupilot_changes(_reader(params), out, attitude=False, failsafe=True)
    assert "FS_GCS_ENABLE" not in _changes(changes)
    assert any("FS_GCS_ENABLE not readable" in n for n in out.notes)


def test_px4_offboard_loss_action_becomes_land_unless_already_safe() -> None:
    land = {"COM_OBL_RC_ACT": 4}
    for before, want in ((0.0, land), (1.0, land), (5.0, land), (3.0, {}), (4.0, {}), (6.0, {})):
        changes = px4_changes(
            _reader({**PX4_DEFAULTS, "COM_OBL_RC_ACT": before}), FlightParams(), failsafe=True
        )
        assert _changes(changes) == want, before
        assert all(c.is_int for c in changes)


def test_px4_unreadable_offboard_loss_action_is_a_note() -> None:
    out = FlightParams()
    assert px4_changes(_reader({"COM_OF_LOSS_T": 1.0}), out, failsafe=True) == []
    assert any("COM_OBL_RC_ACT not readable" in n for n in out.notes)


class Vehicle:
    """Parameters as a dict; every write recorded; names in ``refuse`` keep their value (ParamNotSet),
    names in ``silent`` are never answered (LinkTimeout)."""

    def __init__(self, params: dict[str, float]) -> None:
        self.params = dict(params)
        self.writes: list[tuple[str, float, bool]] = []
        self.refuse: set[str] = set()
        self.silent: set[str] = set()

    def read(self, name: str) -> float:
        return _reader(self.params)(name)

    def write(self, name: str, value: float, is_int: bool) -> float:
        self.writes.append((name, value, is_int))
        if name in self.silent:
            raise LinkTimeout(f"parameter {name}: no PARAM_VALUE after 6 PARAM_SETs")
        if name in self.refuse:
            raise ParamNotSet(name, value, self.params[name])
        self.params[name] = value
        return value


def test_apply_then_restore_writes_the_before_values_back_in_reverse_order() -> None:
    v = Vehicle({**AP_DEFAULTS, "GUID_OPTIONS": 1.0})
    fp = FlightParams()
    changes = ardupilot_changes(v.read, fp, attitude=True, failsafe=True)
    fp.apply(changes, v.write)
    order = [c.name for c in changes]
    assert set(order) == {"FS_GCS_ENABLE", "GUID_TIMEOUT", "GUID_OPTIONS"}
    assert fp.set == {"FS_GCS_ENABLE": 5, "GUID_TIMEOUT": 0.5, "GUID_OPTIONS": 9.0}
    assert v.params["GUID_OPTIONS"] == 9.0
    assert len(fp.notes) == 3
    assert any("was 3" in n for n in fp.notes)
    assert not fp.restored
    v.writes.clear()
    fp.restore(v.write)
    assert [w[0] for w in v.writes] == order[::-1]
    assert {n: val for n, val, _ in v.writes} == {
        "FS_GCS_ENABLE": 0.0,
        "GUID_TIMEOUT": 3.0,
        "GUID_OPTIONS": 1.0,
    }
    assert {n: is_int for n, _, is_int in v.writes} == {"FS_GCS_ENABLE": True, "GUID_TIMEOUT": False,
                                                        "GUID_OPTIONS": True}  # fmt: skip
    assert v.params == {**AP_DEFAULTS, "GUID_OPTIONS": 1.0}
    assert fp.restored
    assert fp.as_dict()["restored"] is True


def test_a_failing_write_on_restore_is_noted_and_the_rest_still_restored() -> None:
    v = Vehicle(AP_DEFAULTS)
    fp = FlightParams()
    fp.apply(ardupilot_changes(v.read, fp, attitude=False, failsafe=True), v.write)
    assert set(fp.set) == {"FS_GCS_ENABLE", "GUID_TIMEOUT"}
    v.refuse.add("GUID_TIMEOUT")
    fp.restore(v.write)
    assert not fp.restored
    assert fp.notes[-1].startswith("not restored: ")
    assert "GUID_TIMEOUT" in fp.notes[-1]
    assert v.params["FS_GCS_ENABLE"] == 0.0  # the other one went back regardless
    assert v.params["GUID_TIMEOUT"] == 0.5


def test_an_unanswered_write_on_restore_is_noted() -> None:
    v = Vehicle(PX4_DEFAULTS)
    fp = FlightParams()
    fp.apply(px4_changes(v.read, fp, failsafe=True), v.write)
    v.silent.add("COM_OBL_RC_ACT")
    fp.restore(v.write)
    assert not fp.restored
    assert "COM_OBL_RC_ACT" in fp.notes[-1]
    assert "no PARAM_VALUE" in fp.notes[-1]


def test_nothing_set_is_nothing_restored() -> None:
    v = Vehicle(PX4_DEFAULTS | {"COM_OBL_RC_ACT": 4.0})
    fp = FlightParams()
    fp.apply(px4_changes(v.read, fp, failsafe=True), v.write)
    fp.restore(v.write)
    assert v.writes == []
    assert not fp.restored
