"""Checks that a flight's logs form one Foxglove scene (issue 14), computed from the logs alone.

Used by the bundled-vehicle flight tests: every frame named by a pose, a path, a scene entity or a fix is
reached from ``map`` through the ``/tf`` transforms of the two logs; the static ``map → map_ned`` is in every
``/tf`` message and is the ENU ↔ NED swap; ``base_link`` is where the telemetry says; the model, the flown
path, the GPS track and the events say what the flight did.
"""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from gcs.recorder.layout import layout
from gcs.recorder.reader import iter_records

R_EARTH_M = 6_378_137.0
E2 = 6.69437999014e-3  # WGS-84 first eccentricity squared


def records(path: Path) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    for r in iter_records(path):
        out[r.topic].append((r.log_time_ns, r.decoded()))
    return out


def rotate(q: dict[str, float], v: np.ndarray) -> np.ndarray:
    """``v`` rotated by the Foxglove quaternion ``q`` ({x, y, z, w}), written out (not gcs's code)."""
    w, x, y, z = q["w"], q["x"], q["y"], q["z"]
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip
    return r @ v


def local_offset_m(lat: float, lon: float, lat0: float, lon0: float, h0: float = 0.0) -> np.ndarray:
    """North and east of (lat0, lon0) at ``h0`` m above the ellipsoid, m: the WGS-84 radii of curvature
    there (good to a millimetre over tens of metres)."""
    phi = math.radians(lat0)
    s = 1 - E2 * math.sin(phi) ** 2
    r_meridian = R_EARTH_M * (1 - E2) / s**1.5 + h0
    r_normal = R_EARTH_M / math.sqrt(s) + h0
    return np.array(
        [math.radians(lat - lat0) * r_meridian, math.radians(lon - lon0) * r_normal * math.cos(phi)]
    )


def frame_ids(topic_msgs: dict[str, list[tuple[int, Any]]]) -> set[tuple[str, str]]:
    """(topic, frame id) of everything placed in a frame."""
    used = set()
    for topic, msgs in topic_msgs.items():
        for _, d in msgs:
            if "entities" in d:
                used |= {(topic, e["frame_id"]) for e in d["entities"]}
            elif "frame_id" in d:
                used.add((topic, d["frame_id"]))
    return used


def assert_tree(logs: list[dict[str, list[tuple[int, Any]]]]) -> set[str]:
    """The frame tree of these logs: one parent per child, rooted at ``map``; every frame used reached.
    Returns the frames."""
    parent: dict[str, str] = {}
    for topic_msgs in logs:
        for _, d in topic_msgs.get("/tf", []):
            assert "transforms" in d, "/tf carries foxglove.FrameTransforms"
            first = d["transforms"][0]
            assert (first["parent_frame_id"], first["child_frame_id"]) == ("map", "map_ned"), (
                "every /tf message repeats the static map → map_ned"
            )
            for t in d["transforms"]:
                child, par = t["child_frame_id"], t["parent_frame_id"]
                assert parent.setdefault(child, par) == par, f"{child} has two parents"
                for k in ("x", "y", "z", "w"):
                    assert math.isfinite(t["rotation"][k])
    # map_ned in map: north is map's y, east its x, down its -z (the ENU ↔ NED swap)
    static = logs[0]["/tf"][0][1]["transforms"][0]
    for ned, enu in (((1, 0, 0), (0, 1, 0)), ((0, 1, 0), (1, 0, 0)), ((0, 0, 1), (0, 0, -1))):
        np.testing.assert_allclose(rotate(static["rotation"], np.array(ned, float)), enu, atol=1e-12)
    frames = {"map", *parent}
    for f in frames:
        seen, node = set(), f
        while node != "map":
            assert node not in seen, f"a cycle through {node}"
            seen.add(node)
            assert node in parent, f"{f} does not reach map"
            node = parent[node]
    for topic_msgs in logs:
        for topic, fid in frame_ids(topic_msgs):
            assert fid in frames, f"{topic} is in frame {fid!r}, which no /tf reaches"
    return frames


def assert_flight_scene(flight_log: Path, vehicle_log: Path, summary: dict[str, Any], mode: str) -> None:
    f, v = records(flight_log), records(vehicle_log)
    frames = assert_tree([f, v])
    assert_layout_matches([f, v], layout())
    assert {"map", "map_ned", "base_link", "base_link_truth"} <= frames

    # base_link is the reported position and attitude, message for message
    tel = {d["timestamp"]["sec"] * 10**9 + d["timestamp"]["nsec"]: d for _, d in f["/telemetry"]}
    body = [t for _, d in f["/tf"] for t in d["transforms"] if t["child_frame_id"] == "base_link"]
    assert len(body) == len(f["/telemetry"]) > 100
    for t in body:
        d = tel[t["timestamp"]["sec"] * 10**9 + t["timestamp"]["nsec"]]
        np.testing.assert_allclose([t["translation"][k] for k in "xyz"], d["pos_ned_m"], atol=1e-9)
        w, x, y, z = d["q_wxyz"]
        np.testing.assert_allclose([t["rotation"][k] for k in "wxyz"], [w, x, y, z], atol=1e-9)

    # the model: frame-locked to base_link, four rotors, the thrust arrow about half a metre in the hover
    models = [d["entities"][0] for _, d in f["/vehicle/model"]]
    assert models
    assert all(e["frame_id"] == "base_link" and e["frame_locked"] for e in models)
    assert all(len(e["cylinders"]) == 4 and len(e["cubes"]) >= 2 for e in models)
    arrows = [e["arrows"][0]["shaft_length"] + e["arrows"][0]["head_length"] for e in models if e["arrows"]]
    assert len(arrows) > 10
    assert 0.35 < float(np.median(arrows)) < 0.7, "hover-ish thrust draws an arrow of about 0.5 m"

    # the flown path grows, and ends where the vehicle landed
    paths = [d["entities"][0]["lines"][0]["points"] for _, d in f["/vehicle/path"]]
    assert len(paths) > 5
    assert all(len(a) <= len(b) for a, b in itertools.pairwise(paths))
    last = f["/telemetry"][-1][1]["pos_ned_m"]
    end = paths[-1][-1]
    assert math.dist([end["x"], end["y"]], last[:2]) < 0.1
    assert max(-p["z"] for p in paths[-1]) > 1.4, "the path climbs to the mission's heights"

    # the setpoint pose follows /setpoint
    sp = [d["pose"]["position"] for _, d in f["/setpoint/pose"]]
    assert len(sp) > 100
    assert all(d["frame_id"] == "map_ned" for _, d in f["/setpoint/pose"])

    # the GPS track: the vehicle's own fixes, at the telemetry's position about the mission's home
    home = f["/home"][0][1]
    tel_t = np.array([t for t, _ in f["/telemetry"]])
    tel_p = np.array([d["pos_ned_m"] for _, d in f["/telemetry"]])
    errs = []
    for t, d in f["/vehicle/fix"]:
        ne = local_offset_m(
            d["latitude"], d["longitude"], home["latitude"], home["longitude"], home["altitude"]
        )
        k = int(np.argmin(np.abs(tel_t - t)))
        errs.append(float(np.linalg.norm(ne - tel_p[k, :2])))
    assert len(errs) > 20
    assert float(np.median(errs)) < 0.1, np.median(errs)
    assert max(errs) < 0.5, max(errs)
    assert f["/vehicle/home"], "the vehicle's HOME_POSITION is recorded"

    # the vehicle's truth is in the same map_ned: it ends where the flight log's body ends
    truth_end = [t for _, d in v["/tf"] for t in d["transforms"] if t["child_frame_id"] == "base_link_truth"][
        -1
    ]
    assert math.dist([truth_end["translation"][k] for k in "xy"], last[:2]) < 0.1

    # every phase, as started and done in order, and the vehicle's modes and arming
    events = [(d["name"], d["message"], d["level"]) for _, d in f["/events"]]
    done = [n.split(".")[-1] for n, msg, _ in events if n.startswith("gcs.flight.") and ": done in" in msg]
    want = ["connect", "telemetry", "ready", "params", "fence", "origin", "arm", "take-off"]
    want += ["hover-calibration"] if mode == "attitude" else []
    want += ["offboard", "transfer", "trajectory", "hold", "land", "touchdown", "restore"]
    assert done == want, done
    said = [msg for n, msg, _ in events if n == "gcs.vehicle"]
    assert "armed" in said
    assert "disarmed" in said
    assert said.index("armed") < said.index("disarmed")
    changes = [msg.split(" → ")[1] for msg in said if " → " in msg]
    assert changes == summary["modes"][1:], (changes, summary["modes"])
    assert not [msg for _, msg, level in events if level >= 4], "no errors in a completed flight"
    assert not [msg for _, msg, _ in events if "from the mission's home" in msg], "the homes agree"


def layout_paths(layout: dict[str, Any]) -> list[str]:
    """Every message path and topic the layout names (plots, state transitions, 3D topics, map, log)."""
    out = []
    for pid, cfg in layout["configById"].items():
        out += [p["value"] for p in cfg.get("paths", [])]
        out += list(cfg.get("topics", {}))
        out += [cfg[k] for k in ("followTopic", "topicToRender") if k in cfg]
        del pid
    return out


def resolve(msg: Any, path: str) -> Any:
    """A Foxglove message path's value in ``msg`` (``field.sub[2]``)."""
    node = msg
    for part in path.split("."):
        name, _, index = part.partition("[")
        node = node[name]
        if index:
            node = node[int(index.rstrip("]"))]
    return node


def assert_layout_matches(logs: list[dict[str, list[tuple[int, Any]]]], layout: dict[str, Any]) -> None:
    """Every topic the layout names is in these logs, and every field path resolves to a number, a string or
    a boolean in its last message."""
    topics: dict[str, Any] = {}
    for topic_msgs in logs:
        topics.update({t: msgs[-1][1] for t, msgs in topic_msgs.items()})
    for path in layout_paths(layout):
        topic = max((t for t in topics if path == t or path.startswith(t + ".")), key=len, default=None)
        assert topic is not None, f"the layout names {path}, which no log has"
        if path != topic:
            value = resolve(topics[topic], path[len(topic) + 1 :])
            assert isinstance(value, int | float | str | bool), (path, value)
