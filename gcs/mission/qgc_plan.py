"""Read a QGroundControl plan (``.plan``: JSON, ``fileType: "Plan"``) into a :class:`Mission`.

Read: ``mission.items`` (``SimpleItem`` s; a ``ComplexItem`` — survey, corridor scan, structure scan — is an
error naming it), ``mission.plannedHomePosition`` [lat, lon, alt AMSL] (the local frame's origin),
``mission.hoverSpeed`` (multirotors) or ``cruiseSpeed`` as the planner's speed unless a DO_CHANGE_SPEED
before any position sets it (one after a waypoint is that waypoint's speed), and ``geoFence`` (one
inclusion circle about home → a cylinder fence; one east-north aligned rectangle → a box; any other
inclusion polygon → a polygon fence). The commands and frames are those of
:mod:`gcs.mission.items`. Every problem is located ``file:line:col`` at its JSON value, named by its path
(``mission.items[4]``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.errors import Location, MissionError, MissionIssue
from gcs.mission.items import GeoFence, Item, Where, build_mission

if TYPE_CHECKING:
    from gcs.mission.model import Mission

MULTIROTORS = (2, 3, 4, 13, 14, 15)  # MAV_TYPE_QUADROTOR, COAXIAL, HELICOPTER, HEXA-, OCTO-, TRICOPTER
MAX_ITEMS = 100_000

Path_ = tuple[str | int, ...]


def load_plan(path: str | Path) -> Mission:
    from gcs.mission.loader import read_source

    return parse_plan(read_source(path), source=str(path))


def _line_col(text: str, offset: int) -> tuple[int, int]:
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


def _label(path: Path_) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


class _Positions:
    """Offsets of every JSON value by its path: a walk beside :func:`json.loads` (which keeps none)."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.at: dict[Path_, int] = {}
        self._decoder = json.JSONDecoder()
        self._walk(0, ())

    def _ws(self, i: int) -> int:
        while i < len(self.text) and self.text[i] in " \t\r\n":
            i += 1
        return i

    def _walk(self, i: int, path: Path_) -> int:
        i = self._ws(i)
        self.at[path] = i
        c = self.text[i]
        if c == "{":
            i = self._ws(i + 1)
            if self.text[i] == "}":
                return i + 1
            while True:
                key, i = json.decoder.scanstring(self.text, self._ws(i) + 1)  # type: ignore[attr-defined]
                i = self._ws(i) + 1  # the colon
                i = self._ws(self._walk(i, (*path, key)))
                if self.text[i] == "}":
                    return i + 1
                i += 1  # the comma
        if c == "[":
            i = self._ws(i + 1)
            if self.text[i] == "]":
                return i + 1
            n = 0
            while True:
                i = self._ws(self._walk(i, (*path, n)))
                n += 1
                if self.text[i] == "]":
                    return i + 1
                i += 1
        _, end = self._decoder.raw_decode(self.text, i)
        return int(end)

    def where(self, path: Path_) -> Where:
        while path not in self.at and path:
            path = path[:-1]
        line, col = _line_col(self.text, self.at.get(path, 0))
        return Where(line, col, _label(path) or "plan")


class _Plan:
    def __init__(self, text: str, source: str) -> None:
        self.source = source
        self.pos = _Positions(text)
        self.issues: list[MissionIssue] = []

    def fail(self, path: Path_, message: str) -> None:
        w = self.pos.where(path)
        self.issues.append(MissionIssue(Location(self.source, w.line, w.column, w.label), message))

    def get(self, obj: Any, path: Path_, key: str, kind: type | tuple[type, ...], what: str) -> Any:
        if not isinstance(obj, dict) or key not in obj:
            self.fail(path, f"missing '{key}' ({what})")
            return None
        value = obj[key]
        if not isinstance(value, kind) or (isinstance(value, bool) and bool not in _tuple(kind)):
            self.fail((*path, key), f"expected {what}, got {_json_kind(value)}")
            return None
        return value

    def number(self, value: Any, path: Path_, what: str, *, nullable: bool = False) -> float | None:
        if nullable and (value is None or (isinstance(value, float) and math.isnan(value))):
            return math.nan
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            self.fail(path, f"expected {what}, got {_json_kind(value)}")
            return None
        return float(value)


def _tuple(kind: type | tuple[type, ...]) -> tuple[type, ...]:
    return kind if isinstance(kind, tuple) else (kind,)


def _json_kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if isinstance(value, int | float):
        return f"the number {value}"
    if isinstance(value, str):
        return f"the string {json.dumps(value[:40])}"
    return "a list" if isinstance(value, list) else "an object"


def _reject_constant(name: str) -> float:
    return {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}[name]


def parse_plan(text: str, *, source: str = "<plan>") -> Mission:
    """Validate QGC plan JSON ``text``; ``source`` names it in messages."""
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        where = Location(source, exc.lineno, exc.colno, "")
        raise MissionError(
            [MissionIssue(where, f"not a QGroundControl plan: JSON syntax error: {exc.msg}")]
        ) from None
    except RecursionError:
        raise MissionError([MissionIssue(Location(source, 1, 1, ""), "JSON nested too deeply")]) from None
    try:
        p = _Plan(text, source)
    except RecursionError:
        raise MissionError([MissionIssue(Location(source, 1, 1, ""), "JSON nested too deeply")]) from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        got = _json_kind(doc.get("fileType")) if isinstance(doc, dict) else _json_kind(doc)
        p.fail(("fileType",), f'expected a QGroundControl plan (fileType "Plan"), got {got}')
        raise MissionError(p.issues)
    mission = p.get(doc, (), "mission", dict, "the plan's mission object")
    if mission is None:
        raise MissionError(p.issues)
    mp: Path_ = ("mission",)
    home = _home(p, mission)
    raw_items = p.get(mission, mp, "items", list, "a list of mission items")
    items: list[Item] = []
    if raw_items is not None and len(raw_items) > MAX_ITEMS:
        p.fail((*mp, "items"), f"expected at most {MAX_ITEMS} items, got {len(raw_items)}")
        raw_items = None
    for i, raw in enumerate(raw_items or []):
        item = _item(p, raw, (*mp, "items", i))
        if item is not None:
            items.append(item)
    speed, speed_where = None, None
    vehicle_type = mission.get("vehicleType")
    for key in ("hoverSpeed", "cruiseSpeed") if vehicle_type in MULTIROTORS else ("cruiseSpeed",):
        if key in mission:
            speed = p.number(mission[key], (*mp, key), "a speed in m/s")
            speed_where = p.pos.where((*mp, key))
            break
    fences = _fences(p, doc.get("geoFence"))
    if p.issues:
        raise MissionError(p.issues)
    return build_mission(
        items,
        home=home,
        home_where=p.pos.where((*mp, "plannedHomePosition")),
        source=source,
        speed_mps=speed,
        speed_where=speed_where,
        fences=fences,
        whole=p.pos.where((*mp, "items")),
    )


def _home(p: _Plan, mission: dict[str, Any]) -> tuple[float, float, float] | None:
    path: Path_ = ("mission", "plannedHomePosition")
    raw = p.get(mission, path[:1], "plannedHomePosition", list, "the home [lat, lon, alt AMSL]")
    if raw is None:
        return None
    if len(raw) != 3:
        p.fail(path, f"expected [lat, lon, alt AMSL], got a list of {len(raw)}")
        return None
    whats = ("a latitude in degrees", "a longitude in degrees", "an altitude in m")
    values = [p.number(v, (*path, j), what) for j, (v, what) in enumerate(zip(raw, whats, strict=True))]
    if any(v is None for v in values):
        return None
    lat, lon, alt = (float(v) for v in values if v is not None)
    return lat, lon, alt


def _item(p: _Plan, raw: Any, path: Path_) -> Item | None:
    if not isinstance(raw, dict):
        p.fail(path, f"expected a mission item object, got {_json_kind(raw)}")
        return None
    kind = raw.get("type")
    if kind == "ComplexItem":
        what = raw.get("complexItemType", "complex item")
        p.fail(path, f"the complex item {json.dumps(str(what))} (survey, corridor and structure scans) is "
                     "not supported; in QGroundControl, replace it with its waypoints")  # fmt: skip
        return None
    if kind != "SimpleItem":
        p.fail((*path, "type"), f'expected "SimpleItem" or "ComplexItem", got {_json_kind(kind)}')
        return None
    command = p.get(raw, path, "command", int, "a MAV_CMD number")
    frame = p.get(raw, path, "frame", int, "a MAV_FRAME number")
    params = p.get(raw, path, "params", list, "the 7 parameters")
    auto = raw.get("autoContinue", True)
    if not isinstance(auto, bool):
        p.fail((*path, "autoContinue"), f"expected true or false, got {_json_kind(auto)}")
        return None
    if command is None or frame is None or params is None:
        return None
    if len(params) != 7:
        p.fail((*path, "params"), f"expected 7 parameters, got {len(params)}")
        return None
    values = [
        p.number(v, (*path, "params", j), "a number or null", nullable=True) for j, v in enumerate(params)
    ]
    if any(v is None for v in values):
        return None
    w = p.pos.where(path)
    return Item(int(command), int(frame), tuple(float(v) for v in values if v is not None),  # type: ignore[arg-type]
                bool(auto), w)  # fmt: skip


def _fences(p: _Plan, geo: Any) -> list[GeoFence]:
    if geo is None:
        return []
    gp: Path_ = ("geoFence",)
    if not isinstance(geo, dict):
        p.fail(gp, f"expected the geofence object, got {_json_kind(geo)}")
        return []
    out: list[GeoFence] = []
    for key in ("circles", "polygons"):
        if not isinstance(geo.get(key, []), list):
            p.fail((*gp, key), f"expected a list, got {_json_kind(geo[key])}")
            return []
    for j, circle in enumerate(geo.get("circles") or []):
        cp: Path_ = (*gp, "circles", j)
        if not isinstance(circle, dict) or not isinstance(circle.get("circle"), dict):
            p.fail(cp, f"expected a geofence circle object, got {_json_kind(circle)}")
            continue
        if circle.get("inclusion") is not True:
            p.fail(cp, "an exclusion circle is not supported; gcs's fence is where the vehicle must stay")
            continue
        body = circle["circle"]
        center = body.get("center")
        if not isinstance(center, list) or len(center) != 2:
            p.fail((*cp, "circle", "center"), f"expected [lat, lon], got {_json_kind(center)}")
            continue
        lat = p.number(center[0], (*cp, "circle", "center", 0), "a latitude in degrees")
        lon = p.number(center[1], (*cp, "circle", "center", 1), "a longitude in degrees")
        radius = p.number(body.get("radius"), (*cp, "circle", "radius"), "a radius in m")
        if lat is None or lon is None or radius is None:
            continue
        out.append(GeoFence(p.pos.where(cp), center=(lat, lon), radius_m=radius))
    for j, poly in enumerate(geo.get("polygons") or []):
        pp: Path_ = (*gp, "polygons", j)
        if not isinstance(poly, dict) or not isinstance(poly.get("polygon"), list):
            p.fail(pp, f"expected a geofence polygon object, got {_json_kind(poly)}")
            continue
        if poly.get("inclusion") is not True:
            p.fail(pp, "an exclusion polygon is not supported; gcs's fence is where the vehicle must stay")
            continue
        vertices: list[tuple[float, float]] = []
        for k, v in enumerate(poly["polygon"]):
            if not isinstance(v, list) or len(v) != 2:
                p.fail((*pp, "polygon", k), f"expected [lat, lon], got {_json_kind(v)}")
                break
            lat = p.number(v[0], (*pp, "polygon", k, 0), "a latitude in degrees")
            lon = p.number(v[1], (*pp, "polygon", k, 1), "a longitude in degrees")
            if lat is None or lon is None:
                break
            vertices.append((lat, lon))
        else:
            out.append(GeoFence(p.pos.where(pp), polygon=tuple(vertices)))
    return out
