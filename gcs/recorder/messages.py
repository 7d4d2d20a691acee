"""Builders of the messages the recorder writes: Foxglove's well-known types and gcs's own.

Foxglove quaternions are ``{x, y, z, w}``; gcs arrays are w, x, y, z — converted here and nowhere else in the
recorder. Every builder takes Unix-epoch nanoseconds and fills every field the schema names.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from gcs.clock import stamp
from gcs.mission import Corridor, Fence, Mission
from gcs.planning.analysis import dense_times
from gcs.planning.trajectory import Trajectory

MAP_FRAME = "map"  # ENU, z up: what Foxglove's 3D panel expects
NED_FRAME = "map_ned"
LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
_ZERO = {"sec": 0, "nsec": 0}


def vec3(v: Sequence[float] | np.ndarray) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def quat(q_wxyz: Sequence[float] | np.ndarray) -> dict[str, float]:
    return {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]), "z": float(q_wxyz[3]), "w": float(q_wxyz[0])}


def yaw_quat_wxyz(yaw_rad: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))


def pose(pos: Sequence[float] | np.ndarray, q_wxyz: Sequence[float] | np.ndarray) -> dict[str, Any]:
    return {"position": vec3(pos), "orientation": quat(q_wxyz)}


def frame_of(traj_or_frame: Trajectory | str) -> str:
    frame = traj_or_frame if isinstance(traj_or_frame, str) else traj_or_frame.frame
    return NED_FRAME if frame == "ned" else MAP_FRAME


def pose_in_frame(
    t_ns: int, frame_id: str, pos: Sequence[float] | np.ndarray, q_wxyz: Sequence[float] | np.ndarray
) -> dict[str, Any]:
    return {"timestamp": stamp(t_ns), "frame_id": frame_id, "pose": pose(pos, q_wxyz)}


def poses_in_frame(t_ns: int, frame_id: str, positions: np.ndarray, yaws: np.ndarray) -> dict[str, Any]:
    return {
        "timestamp": stamp(t_ns),
        "frame_id": frame_id,
        "poses": [pose(p, yaw_quat_wxyz(float(y))) for p, y in zip(positions, yaws, strict=True)],
    }


def frame_transform(
    t_ns: int,
    parent: str,
    child: str,
    translation: Sequence[float] | np.ndarray,
    q_wxyz: Sequence[float] | np.ndarray,
) -> dict[str, Any]:
    return {
        "timestamp": stamp(t_ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": vec3(translation),
        "rotation": quat(q_wxyz),
    }


def ned_in_map(t_ns: int) -> dict[str, Any]:
    """The static transform that shows NED missions in Foxglove's z-up map: x↔y swapped, z flipped."""
    s = math.sqrt(0.5)
    return frame_transform(t_ns, MAP_FRAME, NED_FRAME, (0.0, 0.0, 0.0), (0.0, s, s, 0.0))


def log(
    t_ns: int, level: str, message: str, name: str = "gcs", file: str = "", line: int = 0
) -> dict[str, Any]:
    return {
        "timestamp": stamp(t_ns),
        "level": LOG_LEVELS[level],
        "message": message,
        "name": name,
        "file": file,
        "line": int(line),
    }


def location_fix(t_ns: int, frame_id: str, lat_deg: float, lon_deg: float, alt_m: float) -> dict[str, Any]:
    return {
        "timestamp": stamp(t_ns),
        "frame_id": frame_id,
        "latitude": float(lat_deg),
        "longitude": float(lon_deg),
        "altitude": float(alt_m),
        "position_covariance": [0.0] * 9,
        "position_covariance_type": 0,
    }


def _color(r: float, g: float, b: float, a: float) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


def _entity(t_ns: int, frame_id: str, entity_id: str, **primitives: list[dict[str, Any]]) -> dict[str, Any]:
    kinds = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")
    entity: dict[str, Any] = {
        "timestamp": stamp(t_ns),
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": dict(_ZERO),
        "frame_locked": False,
        "metadata": [],
    }
    for kind in kinds:
        entity[kind] = primitives.get(kind, [])
    return entity


def _segment_cube(a: np.ndarray, b: np.ndarray, corridor: Corridor) -> dict[str, Any]:
    """A translucent cube for a corridor: the box itself, or the tube's bounding box along the segment."""
    colour = _color(0.2, 0.8, 0.3, 0.15)
    if corridor.box is not None:
        lo = [bx[0] if bx is not None else min(a[k], b[k]) - 1.0 for k, bx in enumerate(corridor.box)]
        hi = [bx[1] if bx is not None else max(a[k], b[k]) + 1.0 for k, bx in enumerate(corridor.box)]
        centre = [(lo[k] + hi[k]) / 2 for k in range(3)]
        size = [hi[k] - lo[k] for k in range(3)]
        return {"pose": pose(centre, (1.0, 0.0, 0.0, 0.0)), "size": vec3(size), "color": colour}
    w = float(corridor.width_m or 0.0)
    d = b - a
    length = float(np.linalg.norm(d))
    # Rotate the cube's x axis onto the segment: the shortest rotation from e_x to d.
    if length > 0:
        u = d / length
        axis = np.cross([1.0, 0.0, 0.0], u)
        s, c = float(np.linalg.norm(axis)), float(u[0])
        if s < 1e-12:
            q = (1.0, 0.0, 0.0, 0.0) if c > 0 else (0.0, 0.0, 0.0, 1.0)
        else:
            half = math.atan2(s, c) / 2
            ax = axis / s
            q = (math.cos(half), *(math.sin(half) * ax))
    else:
        q = (1.0, 0.0, 0.0, 0.0)
    centre = (a + b) / 2
    return {"pose": pose(centre, q), "size": vec3((length + 2 * w, 2 * w, 2 * w)), "color": colour}


def fence_entity(t_ns: int, frame_id: str, fence: Fence, extent_m: float) -> dict[str, Any]:
    """A scene entity for the mission's fence: its box, its cylinder or its polygon's walls (between its z
    bounds, or ``extent_m`` either side of the origin where it has none), translucent red."""
    colour = _color(0.9, 0.2, 0.2, 0.08)
    bounds = fence.axis_bounds()
    lo = [b[0] if b is not None else -extent_m for b in bounds]
    hi = [b[1] if b is not None else extent_m for b in bounds]
    centre = [(a + b) / 2 for a, b in zip(lo, hi, strict=True)]
    size = [b - a for a, b in zip(lo, hi, strict=True)]
    if fence.polygon is not None:
        return _polygon_fence_entity(t_ns, frame_id, fence.polygon, (lo[2], hi[2]), colour)
    if fence.radius_m is not None:
        d = 2.0 * fence.radius_m
        cyl = {"pose": pose((0.0, 0.0, centre[2]), (1.0, 0.0, 0.0, 0.0)), "size": vec3((d, d, size[2])),
               "bottom_scale": 1.0, "top_scale": 1.0, "color": colour}  # fmt: skip
        return _entity(t_ns, frame_id, "plan/fence", cylinders=[cyl])
    cube = {"pose": pose(centre, (1.0, 0.0, 0.0, 0.0)), "size": vec3(size), "color": colour}
    return _entity(t_ns, frame_id, "plan/fence", cubes=[cube])


LINE_LOOP, LINE_LIST = 1, 2  # foxglove LineType


def _polygon_fence_entity(
    t_ns: int,
    frame_id: str,
    vertices: tuple[tuple[float, float], ...],
    z_m: tuple[float, float],
    colour: dict[str, float],
) -> dict[str, Any]:
    """The polygon's walls from ``z_m[0]`` to ``z_m[1]`` (two triangles per edge, translucent), outlined
    by a loop at the bottom and at the top and the vertical edges."""
    identity = pose((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    bottom = [vec3((x, y, z_m[0])) for x, y in vertices]
    top = [vec3((x, y, z_m[1])) for x, y in vertices]
    n = len(vertices)
    walls: list[dict[str, float]] = []
    for i in range(n):
        j = (i + 1) % n
        walls += [bottom[i], bottom[j], top[j], bottom[i], top[j], top[i]]
    edge_colour = _color(0.9, 0.2, 0.2, 0.6)

    def line(kind: int, points: list[dict[str, float]]) -> dict[str, Any]:
        return {"type": kind, "pose": identity, "thickness": 0.03, "scale_invariant": False,
                "points": points, "color": edge_colour, "colors": [], "indices": []}  # fmt: skip

    uprights = [p for pair in zip(bottom, top, strict=True) for p in pair]
    lines = [line(LINE_LOOP, bottom), line(LINE_LOOP, top), line(LINE_LIST, uprights)]
    triangles = [{"pose": identity, "points": walls, "color": colour, "colors": [], "indices": []}]
    return _entity(t_ns, frame_id, "plan/fence", lines=lines, triangles=triangles)


def plan_scene(t_ns: int, traj: Trajectory, mission: Mission | None = None) -> dict[str, Any]:
    """``foxglove.SceneUpdate``: the planned path as a line strip, the waypoints, and the corridors."""
    frame_id = frame_of(traj)
    t = dense_times(traj, 24)
    points = [vec3(p) for p in traj.position(t)]
    identity = pose((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    line = {
        "type": 0,
        "pose": identity,
        "thickness": 0.04,
        "scale_invariant": False,
        "points": points,
        "color": _color(0.1, 0.5, 1.0, 1.0),
        "colors": [],
        "indices": [],
    }
    wp = traj.position(traj.waypoint_times)
    spheres = [
        {
            "pose": pose(p, (1.0, 0.0, 0.0, 0.0)),
            "size": vec3((0.15, 0.15, 0.15)),
            "color": _color(1, 0.6, 0, 1),
        }
        for p in wp
    ]
    entities = [
        _entity(t_ns, frame_id, "plan/path", lines=[line]),
        _entity(t_ns, frame_id, "plan/waypoints", spheres=spheres),
    ]
    if mission is not None:
        cubes = []
        for i in range(len(mission.waypoints) - 1):
            corridor = mission.segment_corridor(i)
            if corridor is not None:
                cubes.append(_segment_cube(wp[i], wp[i + 1], corridor))
        entities.append(_entity(t_ns, frame_id, "plan/corridors", cubes=cubes))
        if mission.fence is not None:
            reach = float(np.max(np.abs(traj.position(t)))) + 2.0
            entities.append(fence_entity(t_ns, frame_id, mission.fence, reach))
    return {"deletions": [], "entities": entities}


MAX_PATH_POSES = 20_000  # ~2 MB of JSON; a 0.1 s spacing covers 33 min, longer plans are sampled coarser


def planned_path(
    t_ns: int, traj: Trajectory, dt_s: float = 0.1, max_poses: int = MAX_PATH_POSES
) -> dict[str, Any]:
    """``foxglove.PosesInFrame``: the planned pose sampled every ``dt_s``, or at ``max_poses`` evenly spaced
    times when that would take more (a days-long plan at 0.1 s is millions of poses: minutes to encode,
    gigabytes of log, more than Foxglove draws)."""
    n = min(max(2, math.ceil(traj.duration / dt_s) + 1), max(2, max_poses))
    t = np.linspace(traj.start_time, traj.end_time, n)
    return poses_in_frame(t_ns, frame_of(traj), traj.position(t), traj.yaw(t))


def mavlink_record(direction: str, msg: Any, *, signed: bool = False) -> dict[str, Any]:
    """``gcs.MavlinkMessage`` of a pymavlink message: decoded fields and the exact wire bytes."""
    fields = {k: _jsonable(v) for k, v in msg.to_dict().items() if k != "mavpackettype"}
    raw = bytes(msg.get_msgbuf())
    return {
        "name": msg.get_type(),
        "msgid": int(msg.get_msgId()),
        "sysid": int(msg.get_srcSystem()),
        "compid": int(msg.get_srcComponent()),
        "seq": int(msg.get_seq()),
        "fields": fields,
        "raw_b64": base64.b64encode(raw).decode("ascii"),
        "direction": direction,
        "signed": bool(signed),
    }


def _jsonable(v: Any) -> Any:
    if isinstance(v, bytes | bytearray):
        return base64.b64encode(bytes(v)).decode("ascii")
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else (1e308 if v > 0 else -1e308)
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    return v
