"""Read a fleet YAML file into a :class:`~gcs.fleet.model.Fleet`, every mistake located.

The fleet file is walked as a node tree with the mission loader's reader (:mod:`gcs.mission.loader`), so a
problem reads ``fleet.yaml:7:5: vehicles[1].sysid: expected ...`` and all problems are reported together
(a :class:`~gcs.errors.MissionError`, exit 2). A vehicle's mission is a file beside the fleet file (any
format :func:`gcs.mission.load_mission` reads; its problems are located in that file) or written inline: its
keys, with the fleet's ``frame`` and ``home``, make a mission document validated by the mission loader and
located in the fleet file. See docs/fleets.md.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from gcs.errors import FleetError, MissionError
from gcs.fleet.model import DEFAULT_SEPARATION_M, Fleet, FleetVehicle
from gcs.mission.files import load_mission
from gcs.mission.loader import (
    MAX_COORD_M,
    MAX_TIME_S,
    NodeReader,
    compose_located,
    issue_at,
    parse_mission_node,
    read_source,
)
from gcs.mission.model import Frame, Home, Mission

_TOP_KEYS = ("name", "separation_m", "frame", "home", "vehicles")
_INLINE_KEYS = ("waypoints", "planner", "vehicle", "fence")  # an inline mission's keys
_VEHICLE_KEYS = ("id", "sysid", "connect", "mission", "start_s", "offset", *_INLINE_KEYS)
_STR_TAG = "tag:yaml.org,2002:str"
_MAP_TAG = "tag:yaml.org,2002:map"
MAX_VEHICLES = 100
MAX_ID_CHARS = 64
MAX_SEPARATION_M = 1000.0
MAX_SYSID = 255
HOME_TOLERANCE_DEG = 1.0e-7  # two homes closer than this (about 1 cm) and ...
HOME_TOLERANCE_M = 0.01  # ... this in altitude are the same origin
_ID = re.compile(r"^[A-Za-z0-9_-]+$")
_NOT_MISSIONS = (".plan", ".waypoints")


def is_fleet_file(path: str | Path) -> bool:
    """Whether ``path`` is a fleet file: a YAML document whose top level is a mapping with ``vehicles``.

    A file that cannot be read or is not YAML is not a fleet (the mission loader then says what is wrong).
    """
    if Path(path).suffix.lower() in _NOT_MISSIONS:
        return False
    try:
        return is_fleet_text(read_source(path), str(path))
    except MissionError:
        return False


def _cannot_name_vehicles(text: str) -> bool:
    """True when no YAML scalar in ``text`` can be ``vehicles``: it is not written out and there are no
    escapes (only double-quoted scalars spell characters indirectly, and only with a backslash)."""
    return "vehicles" not in text and "\\" not in text


def is_fleet_text(text: str, source: str = "<string>") -> bool:
    """Whether YAML ``text`` is a fleet document (see :func:`is_fleet_file`); invalid YAML is not.

    A text that cannot name ``vehicles`` is not composed at all (a 20,000-waypoint mission took seconds).
    """
    if _cannot_name_vehicles(text):
        return False
    try:
        root = compose_located(text, source)
    except MissionError:
        return False
    return isinstance(root, yaml.MappingNode) and any(
        isinstance(k, yaml.ScalarNode) and k.value == "vehicles" for k, _ in root.value
    )


def load_fleet(path: str | Path) -> Fleet:
    """Read and validate the fleet file at ``path``; mission files are relative to its folder.

    Raises :class:`~gcs.errors.FleetError` (a MissionError) listing every problem found, each located.
    """
    try:
        text = read_source(path)
    except MissionError as exc:
        raise FleetError(list(exc.issues)) from None
    return parse_fleet(text, source=str(path))


def parse_fleet(text: str, *, source: str = "<string>", base_dir: str | Path | None = None) -> Fleet:
    """Validate fleet YAML ``text``; ``source`` names it in messages, ``base_dir`` is where mission files
    are looked up (default: the folder of ``source``, or the working directory for ``<...>`` sources)."""
    if base_dir is None:
        base_dir = Path(source).parent if not source.startswith("<") else Path.cwd()
    reader = _FleetReader(source, Path(base_dir))
    try:
        fleet = reader.fleet(compose_located(text, source))
    except MissionError as exc:  # a YAML syntax error, or stopped after too many problems
        raise FleetError(list(exc.issues)) from None
    if reader.issues or fleet is None:
        raise FleetError(reader.issues or [issue_at(source, 1, 1, "", "empty fleet")])
    return fleet


@dataclass(frozen=True)
class _Entry:
    """A vehicle read, with the node its mission came from (for frame and home messages)."""

    vehicle: FleetVehicle
    path: str
    mission_node: yaml.Node
    mission_field: str  # "mission" or "waypoints"
    fields: dict[str, yaml.Node]


class _FleetReader(NodeReader):
    def __init__(self, source: str, base_dir: Path) -> None:
        super().__init__(source)
        self.base_dir = base_dir

    def fleet(self, root: yaml.Node | None) -> Fleet | None:
        if root is None:
            self.fail(None, "", "the file is empty; expected a fleet mapping with 'vehicles'")
            return None
        top = self.mapping(root, "", _TOP_KEYS, required=("vehicles",))
        if top is None:
            return None
        name = self.optional(top, "name", "", self.name, None)
        separation = self.optional(
            top, "separation_m", "",
            lambda n, p: self.number(n, p, lo=0, lo_open=True, hi=MAX_SEPARATION_M, what="a distance in m"),
            DEFAULT_SEPARATION_M,
        )  # fmt: skip
        frame = self.optional(top, "frame", "", lambda n, p: self.choice(n, p, ("enu", "ned")), None)
        home = self.home(top["home"]) if "home" in top else None
        # What an inline mission shares with the fleet: its frame and home, when valid.
        assert isinstance(root, yaml.MappingNode)
        keep = {"frame"} if frame is not None else set()
        keep |= {"home"} if home is not None else set()
        shared: list[tuple[yaml.Node, yaml.Node]] = [
            (k, v) for k, v in root.value if isinstance(k, yaml.ScalarNode) and k.value in keep
        ]
        if "vehicles" not in top:
            return None
        entries = self.vehicles(top["vehicles"], shared)
        if entries is None or self.issues or ("name" in top and name is None) or separation is None:
            return None
        if ("home" in top and home is None) or ("frame" in top and frame is None):
            return None
        frame_value = self.shared_frame(entries, frame)
        shared_home = self.shared_home(entries, home)
        if frame_value is None or self.issues:
            return None
        if name is None:
            name = Path(self.source).stem if not self.source.startswith("<") else "fleet"
        return Fleet(
            name=name,
            vehicles=tuple(e.vehicle for e in entries),
            separation_m=separation,
            frame=frame_value,
            home=shared_home,
            source=self.source,
        )

    # -- vehicles --------------------------------------------------------------------------------
    def vehicles(self, node: yaml.Node, shared: list[tuple[yaml.Node, yaml.Node]]) -> list[_Entry] | None:
        if not isinstance(node, yaml.SequenceNode):
            self.fail(node, "vehicles", "expected a list of vehicles")
            return None
        if not node.value:
            self.fail(node, "vehicles", "expected at least 1 vehicle, got none")
            return None
        if len(node.value) > MAX_VEHICLES:
            self.fail(node, "vehicles", f"expected at most {MAX_VEHICLES} vehicles, got {len(node.value)}")
            return None
        entries = [self.fleet_vehicle(i, item, shared) for i, item in enumerate(node.value)]
        valid = [e for e in entries if e is not None]
        self.unique(valid)  # duplicates among the valid ones are reported with the other problems
        return valid if len(valid) == len(entries) else None

    def fleet_vehicle(
        self, i: int, node: yaml.Node, shared: list[tuple[yaml.Node, yaml.Node]]
    ) -> _Entry | None:
        path = f"vehicles[{i}]"
        fields = self.mapping(node, path, _VEHICLE_KEYS, required=("id",))
        if fields is None:
            return None
        ok = True
        vid = self.vehicle_id(fields["id"], f"{path}.id") if "id" in fields else None
        sysid = self.optional(fields, "sysid", path, self.sysid, None)
        connect = self.optional(fields, "connect", path, self.connection, None)
        if "sysid" not in fields and "connect" not in fields:
            self.fail(node, path, "expected 'sysid' (1..255) or 'connect' (a connection string), or both: "
                                  "how the vehicle is reached")  # fmt: skip
            ok = False
        ok = ok and ("sysid" not in fields or sysid is not None)
        ok = ok and ("connect" not in fields or connect is not None)
        start_s = self.optional(fields, "start_s", path, self.time, 0.0)
        offset = self.optional(fields, "offset", path, self.offset, (0.0, 0.0, 0.0))
        inline = [k for k in _INLINE_KEYS if k in fields]
        mission: Mission | None = None
        if "mission" in fields and inline:
            self.fail(fields[inline[0]], f"{path}.{inline[0]}",
                      "a vehicle has either 'mission' (a file) or an inline mission ('waypoints' and "
                      "optional 'planner', 'vehicle', 'fence'), not both")  # fmt: skip
        elif "mission" in fields:
            mission = self.mission_file(fields["mission"], f"{path}.mission")
        elif "waypoints" in fields:
            mission = self.inline_mission(node, fields, path, vid or f"vehicle{i}", shared)
        elif inline:
            self.fail(node, path, f"an inline mission needs 'waypoints' (got {', '.join(inline)})")
        else:
            self.fail(node, path, "missing 'mission' (a mission file) or 'waypoints' (an inline mission)")
        if not ok or vid is None or mission is None or start_s is None or offset is None:
            return None
        field = "mission" if "mission" in fields else "waypoints"
        vehicle = FleetVehicle(
            id=vid,
            mission=mission,
            sysid=sysid,
            connect=connect,
            start_s=start_s,
            offset_m=offset,
            line=node.start_mark.line + 1,
        )
        return _Entry(vehicle, path, fields[field], field, fields)

    def time(self, node: yaml.Node, path: str) -> float | None:
        return self.number(node, path, lo=0, hi=MAX_TIME_S, what="a time in s")

    def vehicle_id(self, node: yaml.Node, path: str) -> str | None:
        """A vehicle id: letters, digits, '_' and '-' (it names the vehicle's MCAP namespace ``/ID/...``)."""
        value = self.string(node, path)
        if value is None:
            return None
        if not _ID.match(value) or len(value) > MAX_ID_CHARS:
            self.fail(node, path, f"expected an id of 1 to {MAX_ID_CHARS} letters, digits, '_' or '-' "
                                  f"(it names the vehicle's log namespace), got '{value[:80]}'")  # fmt: skip
            return None
        return value

    def sysid(self, node: yaml.Node, path: str) -> int | None:
        value = self.number(node, path, lo=1, hi=MAX_SYSID, what=f"a MAVLink system id 1..{MAX_SYSID}")
        if value is None:
            return None
        if value != int(value):
            self.fail(node, path, f"expected a whole number 1..{MAX_SYSID}, got {value:g}")
            return None
        return int(value)

    def connection(self, node: yaml.Node, path: str) -> str | None:
        from gcs.link.errors import LinkError  # the link package imports pymavlink: only for a fleet
        from gcs.link.transport import parse_connection

        value = self.string(node, path)
        if value is None:
            return None
        try:
            parse_connection(value)
        except LinkError as exc:
            self.fail(node, path, str(exc))
            return None
        return value

    def offset(self, node: yaml.Node, path: str) -> tuple[float, float, float] | None:
        if not isinstance(node, yaml.SequenceNode) or len(node.value) != 3:
            self.fail(node, path, "expected [x, y, z] in m (the mission's translation in the fleet's frame)")
            return None
        xyz = [
            self.number(item, f"{path}[{k}]", lo=-MAX_COORD_M, hi=MAX_COORD_M, what="a distance in m")
            for k, item in enumerate(node.value)
        ]
        x, y, z = xyz
        if x is None or y is None or z is None:
            return None
        return (x, y, z)

    def mission_file(self, node: yaml.Node, path: str) -> Mission | None:
        value = self.string(node, path)
        if value is None:
            return None
        try:
            file = self.base_dir / value
            exists = file.is_file()
        except (OSError, ValueError) as exc:
            self.fail(node, path, f"expected a mission file, got '{value[:80]}': {exc}")
            return None
        if not exists:
            self.fail(node, path, f"expected a mission file; {str(file)[:200]} does not exist")
            return None
        if is_fleet_file(file):
            self.fail(node, path, f"{str(file)[:200]} is a fleet file, not a mission")
            return None
        try:
            return load_mission(file)
        except MissionError as exc:  # located in the mission file
            self.issues.extend(exc.issues)
            return None

    def inline_mission(
        self,
        node: yaml.Node,
        fields: dict[str, yaml.Node],
        path: str,
        name: str,
        shared: list[tuple[yaml.Node, yaml.Node]],
    ) -> Mission | None:
        """The vehicle's own mission keys with the fleet's frame and home, validated as a mission file."""
        mark = fields["id"].start_mark if "id" in fields else node.start_mark
        pairs: list[tuple[yaml.Node, yaml.Node]] = [
            (yaml.ScalarNode(_STR_TAG, "name", mark, mark), yaml.ScalarNode(_STR_TAG, name, mark, mark)),
            *shared,
        ]
        assert isinstance(node, yaml.MappingNode)
        pairs += [(k, v) for k, v in node.value if isinstance(k, yaml.ScalarNode) and k.value in _INLINE_KEYS]
        document = yaml.MappingNode(_MAP_TAG, pairs, node.start_mark, node.end_mark)
        try:
            return parse_mission_node(document, source=self.source)
        except MissionError as exc:
            for issue in exc.issues:
                loc = issue.location
                field = f"{path}.{loc.field}" if loc.field else path
                self.issues.append(issue_at(loc.file, loc.line, loc.column, field, issue.message))
            return None

    # -- the fleet as a whole --------------------------------------------------------------------
    def unique(self, entries: list[_Entry]) -> bool:
        """Ids, system ids and connection strings each name one vehicle."""
        ok = True
        for what, key in (("id", "id"), ("sysid", "sysid"), ("connect", "connect")):
            seen: dict[object, int] = {}
            for i, e in enumerate(entries):
                value = getattr(e.vehicle, key)
                if value is None:
                    continue
                if value in seen:
                    message = f"duplicate {what} {value!r}: vehicles[{seen[value]}] has it too"
                    self.fail(e.fields[key], f"{e.path}.{what}", message)
                    ok = False
                else:
                    seen[value] = i
        return ok

    def shared_frame(self, entries: list[_Entry], frame: str | None) -> Frame | None:
        """The fleet's frame: its own, else its first vehicle's; every mission must be in it."""
        want: Frame = entries[0].vehicle.mission.frame
        if frame is not None:
            want = "ned" if frame == "ned" else "enu"
        whose = "the fleet's (frame)" if frame is not None else f"{entries[0].path}'s"
        ok = True
        for e in entries:
            got = e.vehicle.mission.frame
            if got != want:
                self.fail(e.mission_node, f"{e.path}.{e.mission_field}",
                          f"the mission's frame is {got.upper()}, {whose} {want.upper()}: "
                          "the vehicles of a fleet share one frame")  # fmt: skip
                ok = False
        return want if ok else None

    def shared_home(self, entries: list[_Entry], home: Home | None) -> Home | None:
        """The fleet's home: its own, else its vehicles' (who must agree); None when nobody gives one."""
        reference, whose = home, "the fleet's home"
        for e in entries:
            h = e.vehicle.mission.home
            if h is None:
                continue
            if reference is None:
                reference, whose = h, f"{e.path}'s home"
                continue
            if not same_home(h, reference):
                self.fail(
                    e.mission_node,
                    f"{e.path}.{e.mission_field}",
                    f"the mission's home ({_home_text(h)}) is not {whose} ({_home_text(reference)}): "
                    "the vehicles of a fleet share one origin (leave it out or give the same)",
                )
        return reference


def same_home(a: Home, b: Home) -> bool:
    """Whether two homes are one origin (within :data:`HOME_TOLERANCE_DEG` and :data:`HOME_TOLERANCE_M`)."""
    return (
        math.isclose(a.lat_deg, b.lat_deg, rel_tol=0.0, abs_tol=HOME_TOLERANCE_DEG)
        and math.isclose(a.lon_deg, b.lon_deg, rel_tol=0.0, abs_tol=HOME_TOLERANCE_DEG)
        and math.isclose(a.alt_m, b.alt_m, rel_tol=0.0, abs_tol=HOME_TOLERANCE_M)
    )


def _home_text(h: Home) -> str:
    return f"lat {h.lat_deg:.7f}, lon {h.lon_deg:.7f}, alt {h.alt_m:g}"
