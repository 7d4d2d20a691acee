"""The recorder's JSON Schemas themselves (was ``gcs/recorder/schemas/_selfcheck.py``, a script in the
product package; now a test, issue 13).

For every ``*.json`` in ``gcs/recorder/schemas`` it checks that the file is a valid JSON Schema (for the
draft that ``jsonschema.validators.validator_for`` picks: the ``$schema`` it names, else the latest,
2020-12), that its ``title`` is its file name, that it is self-contained (every ``$ref`` is local), that the
hand-written valid examples below pass and that every invalid example fails. Our own ``gcs.*`` schemas must
also list every top-level property as required and forbid additional properties.
"""

from __future__ import annotations

import base64
import copy
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from jsonschema.validators import validator_for

from gcs.planning.polynomial import PiecewisePolynomial
from gcs.planning.trajectory import Trajectory

HERE = Path(__file__).resolve().parents[2] / "gcs" / "recorder" / "schemas"

Json = dict[str, Any]


# -- building blocks -------------------------------------------------------------------------------------
def time(sec: int = 1_700_000_000, nsec: int = 250_000_000) -> Json:
    return {"sec": sec, "nsec": nsec}


def vector3(x: float = 1.0, y: float = 2.0, z: float = 3.0) -> Json:
    return {"x": x, "y": y, "z": z}


def quaternion() -> Json:
    return {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def pose() -> Json:
    return {"position": vector3(), "orientation": quaternion()}


def color() -> Json:
    return {"r": 1.0, "g": 0.5, "b": 0.0, "a": 1.0}


def with_changes(base: Json, change: Callable[[Json], None]) -> Json:
    """A deep copy of ``base`` after ``change`` mutated it."""
    out = copy.deepcopy(base)
    change(out)
    return out


def dropped(base: Json, key: str) -> Json:
    return {k: v for k, v in base.items() if k != key}


# -- Foxglove examples -----------------------------------------------------------------------------------
POSE_IN_FRAME: Json = {"timestamp": time(), "frame_id": "map", "pose": pose()}

POSES_IN_FRAME: Json = {"timestamp": time(), "frame_id": "map", "poses": [pose(), pose()]}

FRAME_TRANSFORM: Json = {
    "timestamp": time(),
    "parent_frame_id": "map",
    "child_frame_id": "base_link",
    "translation": vector3(),
    "rotation": quaternion(),
}

SCENE_ENTITY: Json = {
    "timestamp": time(),
    "frame_id": "map",
    "id": "trajectory",
    "lifetime": {"sec": 0, "nsec": 0},
    "frame_locked": False,
    "metadata": [{"key": "mission", "value": "square"}],
    "arrows": [
        {
            "pose": pose(),
            "shaft_length": 1.0,
            "shaft_diameter": 0.1,
            "head_length": 0.3,
            "head_diameter": 0.2,
            "color": color(),
        }
    ],
    "cubes": [{"pose": pose(), "size": vector3(1, 1, 1), "color": color()}],
    "spheres": [{"pose": pose(), "size": vector3(0.5, 0.5, 0.5), "color": color()}],
    "cylinders": [
        {"pose": pose(), "size": vector3(1, 1, 2), "bottom_scale": 1.0, "top_scale": 0.5, "color": color()}
    ],
    "lines": [
        {
            "type": 0,
            "pose": pose(),
            "thickness": 0.05,
            "scale_invariant": False,
            "points": [vector3(0, 0, 0), vector3(1, 0, 0), vector3(1, 1, 0)],
            "color": color(),
            "colors": [],
            "indices": [],
        }
    ],
    "triangles": [
        {
            "pose": pose(),
            "points": [vector3(0, 0, 0), vector3(1, 0, 0), vector3(0, 1, 0)],
            "color": color(),
            "colors": [],
            "indices": [0, 1, 2],
        }
    ],
    "texts": [
        {
            "pose": pose(),
            "billboard": True,
            "font_size": 12.0,
            "scale_invariant": True,
            "color": color(),
            "text": "WP 1",
        }
    ],
    "models": [
        {
            "pose": pose(),
            "scale": vector3(1, 1, 1),
            "color": color(),
            "override_color": False,
            "url": "package://gcs/quad.glb",
            "media_type": "",
            "data": "",
        }
    ],
}

SCENE_UPDATE: Json = {
    "deletions": [{"timestamp": time(), "type": 1, "id": ""}],
    "entities": [SCENE_ENTITY],
}

LOG: Json = {
    "timestamp": time(),
    "level": 2,
    "message": "armed",
    "name": "gcs",
    "file": "gcs/vehicle.py",
    "line": 42,
}

LOCATION_FIX: Json = {
    "timestamp": time(),
    "frame_id": "gps",
    "latitude": 47.397742,
    "longitude": 8.545594,
    "altitude": 488.0,
    "position_covariance": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 4.0],
    "position_covariance_type": 2,
    "color": color(),
}

# -- gcs examples ----------------------------------------------------------------------------------------
# A MAVLink 2 HEARTBEAT frame from the ground station (sysid 254, compid 1), exactly as on the wire.
HEARTBEAT_WIRE = bytes.fromhex("fd09000000fe0100000000000000020c000303fcdb")

MAVLINK: Json = {
    "name": "HEARTBEAT",
    "msgid": 0,
    "sysid": 254,
    "compid": 1,
    "seq": 0,
    "fields": {
        "type": 2,
        "autopilot": 12,
        "base_mode": 0,
        "custom_mode": 0,
        "system_status": 3,
        "mavlink_version": 3,
    },
    "raw_b64": base64.b64encode(HEARTBEAT_WIRE).decode("ascii"),
    "direction": "out",
    "signed": False,
}

AXIS: Json = {"breaks_s": [0.0, 2.0], "coefficients": [[0.0, 0.0, 3.0, -2.0]]}

TRAJECTORY: Json = {
    "format": "gcs.trajectory/1",
    "basis": "monomial in normalised local time, ascending powers",
    "frame": "enu",
    "units": {"x": "m", "y": "m", "z": "m", "yaw": "rad", "t": "s"},
    "method": "min_snap",
    "yaw_method": "min_accel",
    "waypoint_times_s": [0.0, 2.0],
    "durations_s": [2.0],
    "axes": {name: copy.deepcopy(AXIS) for name in ("x", "y", "z", "yaw")},
    "metadata": {"mission": "hover", "cost": 1.5},
}

SETPOINT: Json = {
    "timestamp": time(),
    "mode": "attitude",
    "t_traj_s": 1.25,
    "pos_ned_m": [1.0, 2.0, -3.0],
    "vel_ned_mps": [0.1, 0.0, 0.0],
    "acc_ned_mps2": [0.0, 0.0, 0.0],
    "yaw_rad": 0.5,
    "yaw_rate_radps": 0.0,
    "q_wxyz": [1.0, 0.0, 0.0, 0.0],
    "body_rate_radps": [0.0, 0.0, 0.0],
    "thrust_norm": 0.45,
}

TELEMETRY: Json = {
    "timestamp": time(),
    "pos_ned_m": [1.0, 2.0, -3.0],
    "vel_ned_mps": [0.0, 0.0, 0.0],
    "q_wxyz": [1.0, 0.0, 0.0, 0.0],
    "body_rate_radps": [0.0, 0.0, 0.0],
    "mode": "OFFBOARD",
    "armed": True,
}

STATE_ESTIMATE: Json = {
    **dropped(dropped(TELEMETRY, "mode"), "armed"),
    "cov_diag": [0.01, 0.01, 0.02, 0.001, 0.001, 0.002],
}

TRACKING_ERROR: Json = {
    "timestamp": time(),
    "pos_error_m": [0.3, -0.4, 0.0],
    "norm_m": 0.5,
    "vel_error_mps": [0.0, 0.1, 0.0],
    "phase": "trajectory",
}

DISTURBANCE: Json = {
    "timestamp": time(),
    "disturbance_ned_mps2": [0.5, -0.2, 0.1],
    "thrust_scale": 0.95,
    "hover_thrust": 0.52,
    "drag_n_per_mps": 0.2,
    "disturbance_sd_mps2": [0.1, 0.1, 0.05],
    "thrust_scale_sd": 0.01,
}

WIND: Json = {
    "timestamp": time(),
    "air_vel_mps": [0.5, 3.2, -0.1],
    "mean_mps": [0.0, 3.0, 0.0],
    "turbulence_mps": [0.3, 0.2, -0.1],
    "gust_mps": [0.2, 0.0, 0.0],
    "frame": "ned",
}

GROUND_TRUTH: Json = {
    "timestamp": time(),
    "pos_m": [1.0, 2.0, 3.0],
    "vel_mps": [0.0, 0.0, 0.0],
    "q_wxyz": [1.0, 0.0, 0.0, 0.0],
    "body_rate_radps": [0.0, 0.0, 0.0],
    "rotor_speed_radps": [900.0, 900.0, 900.0, 900.0],
    "frame": "enu",
}


def _set(path: tuple[str | int, ...], value: Any) -> Callable[[Json], None]:
    def change(doc: Json) -> None:
        node: Any = doc
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return change


def _delete(path: tuple[str | int, ...]) -> Callable[[Json], None]:
    def change(doc: Json) -> None:
        node: Any = doc
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]

    return change


# schema title -> (valid examples, invalid examples); every invalid one must fail validation.
EXAMPLES: dict[str, tuple[list[Json], list[Json]]] = {
    "foxglove.PoseInFrame": (
        [POSE_IN_FRAME],
        [
            dropped(POSE_IN_FRAME, "pose"),
            with_changes(POSE_IN_FRAME, _delete(("pose", "orientation", "w"))),
        ],
    ),
    "foxglove.PosesInFrame": (
        [POSES_IN_FRAME, {**POSES_IN_FRAME, "poses": []}],
        [
            with_changes(POSES_IN_FRAME, _set(("timestamp", "nsec"), 1_000_000_000)),
            {**POSES_IN_FRAME, "poses": pose()},
        ],
    ),
    "foxglove.FrameTransform": (
        [FRAME_TRANSFORM],
        [
            dropped(FRAME_TRANSFORM, "child_frame_id"),
            with_changes(FRAME_TRANSFORM, _set(("rotation", "w"), "1")),
        ],
    ),
    "foxglove.FrameTransforms": (
        [{"transforms": [FRAME_TRANSFORM, FRAME_TRANSFORM]}, {"transforms": []}],
        [
            {},
            {"transforms": FRAME_TRANSFORM},
            {"transforms": [dropped(FRAME_TRANSFORM, "parent_frame_id")]},
        ],
    ),
    "foxglove.SceneUpdate": (
        [SCENE_UPDATE, {"deletions": [], "entities": []}],
        [
            {"entities": []},
            with_changes(SCENE_UPDATE, _delete(("entities", 0, "models"))),
            with_changes(SCENE_UPDATE, _set(("entities", 0, "lines", 0, "type"), 3)),
            with_changes(SCENE_UPDATE, _set(("deletions", 0, "type"), 2)),
        ],
    ),
    "foxglove.Log": (
        [LOG, {**LOG, "level": 5}],
        [{**LOG, "level": 6}, dropped(LOG, "line"), {**LOG, "line": -1}],
    ),
    "foxglove.LocationFix": (
        [LOCATION_FIX, dropped(LOCATION_FIX, "color")],
        [
            {**LOCATION_FIX, "position_covariance": [0.0] * 8},
            {**LOCATION_FIX, "position_covariance_type": 4},
            dropped(LOCATION_FIX, "altitude"),
        ],
    ),
    "gcs.MavlinkMessage": (
        [MAVLINK, {**MAVLINK, "direction": "in", "signed": True, "fields": {}}],
        [
            {**MAVLINK, "sysid": 256},
            {**MAVLINK, "seq": -1},
            {**MAVLINK, "direction": "sideways"},
            {**MAVLINK, "raw_b64": "not base64!"},
            dropped(MAVLINK, "signed"),
            {**MAVLINK, "extra": 1},
        ],
    ),
    "gcs.Trajectory": (
        [TRAJECTORY],
        [
            {**TRAJECTORY, "format": "gcs.trajectory/2"},
            {**TRAJECTORY, "waypoint_times_s": [0.0]},
            {**TRAJECTORY, "frame": "ecef"},
            with_changes(TRAJECTORY, _delete(("axes", "yaw"))),
            with_changes(TRAJECTORY, _set(("axes", "x", "coefficients"), [0.0, 1.0])),
        ],
    ),
    "gcs.Setpoint": (
        [SETPOINT, {**SETPOINT, "mode": "position", "thrust_norm": 1.0}],
        [
            {**SETPOINT, "thrust_norm": 1.5},
            {**SETPOINT, "mode": "velocity"},
            {**SETPOINT, "q_wxyz": [1.0, 0.0, 0.0]},
            dropped(SETPOINT, "yaw_rate_radps"),
            {**SETPOINT, "timestamp": {"sec": 1}},
        ],
    ),
    "gcs.Telemetry": (
        [TELEMETRY],
        [{**TELEMETRY, "armed": "yes"}, dropped(TELEMETRY, "mode"), {**TELEMETRY, "pos_ned_m": [0, 0]}],
    ),
    "gcs.StateEstimate": (
        [STATE_ESTIMATE],
        [dropped(STATE_ESTIMATE, "cov_diag"), {**STATE_ESTIMATE, "mode": "OFFBOARD"}],
    ),
    "gcs.TrackingError": (
        [TRACKING_ERROR],
        [{**TRACKING_ERROR, "norm_m": -0.1}, dropped(TRACKING_ERROR, "vel_error_mps")],
    ),
    "gcs.Disturbance": (
        [DISTURBANCE],
        [
            {**DISTURBANCE, "thrust_scale": 0.0},
            dropped(DISTURBANCE, "hover_thrust"),
            {**DISTURBANCE, "disturbance_ned_mps2": [0.0, 0.0]},
        ],
    ),
    "gcs.Wind": (
        [WIND],
        [
            {**WIND, "frame": "flu"},
            {**WIND, "gust_mps": [0.0, 0.0]},
            dropped(WIND, "mean_mps"),
            {**WIND, "extra": 1},
        ],
    ),
    "gcs.GroundTruth": (
        [GROUND_TRUTH, {**GROUND_TRUTH, "frame": "ned"}],
        [
            {**GROUND_TRUTH, "rotor_speed_radps": [900.0] * 3},
            {**GROUND_TRUTH, "frame": "flu"},
            {**GROUND_TRUTH, "timestamp": {"sec": -1, "nsec": 0}},
        ],
    ),
}


# -- checks ----------------------------------------------------------------------------------------------
def refs(node: Any) -> Iterator[str]:
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "$ref" and isinstance(value, str):
                yield value
            else:
                yield from refs(value)
    elif isinstance(node, list):
        for item in node:
            yield from refs(item)


def planner_trajectory() -> Json:
    """The planner's own JSON form of a small trajectory."""
    breaks = np.array([0.0, 1.0, 3.0])
    axis = PiecewisePolynomial(breaks, np.array([[0.0, 1.0], [1.0, 2.0]]))
    traj = Trajectory(axis, axis, axis, axis, breaks, frame="ned", method="m", yaw_method="y")
    return traj.to_dict()


SCHEMA_FILES = sorted(HERE.glob("*.json"))


def test_the_schemas_are_there() -> None:
    assert len(SCHEMA_FILES) >= 15
    missing = sorted(set(EXAMPLES) - {p.stem for p in SCHEMA_FILES})
    assert not missing, f"examples exist but the schema files are missing: {missing}"


@pytest.mark.parametrize("path", SCHEMA_FILES, ids=lambda p: p.stem)
def test_a_schema_is_valid_self_contained_and_takes_its_examples(path: Path) -> None:
    name = path.stem
    schema = json.loads(path.read_text(encoding="utf-8"))
    cls = validator_for(schema)
    cls.check_schema(schema)
    assert schema.get("title") == name, "the title is the file name"
    external = [r for r in refs(schema) if not r.startswith("#")]
    assert not external, f"not self-contained: external $ref {external}"
    if name.startswith("gcs."):
        assert schema.get("additionalProperties") is False
        assert set(schema.get("required", [])) == set(schema.get("properties", {})), (
            "every top-level property of a gcs schema is required"
        )
    assert name in EXAMPLES, "no examples for this schema"
    validator = cls(schema)
    valid, invalid = EXAMPLES[name]
    if name == "gcs.Trajectory":
        valid = [*valid, planner_trajectory()]
    for i, doc in enumerate(valid):
        errors = [e.message for e in validator.iter_errors(doc)]
        assert not errors, f"valid example {i} rejected: {errors[:3]}"
    for i, doc in enumerate(invalid):
        assert not validator.is_valid(doc), f"invalid example {i} accepted"
