"""The Foxglove layout for gcs's logs and live view (``docs/foxglove-layout.json``, ``gcs log layout``).

Foxglove's exported layout format (``configById`` panels, a ``layout`` split tree), which its "Import
from file…" takes: a 3D scene, a map, a log of the events, the vehicle's modes, and plots of the tracking
error, the thrust and the body rates. Every topic and field it names is one the recorder writes (checked
against a flight's log in the tests); docs/recorder.md says what each panel shows.
"""

from __future__ import annotations

import json
from typing import Any

from gcs.recorder import scene

Series = tuple[str, str, str]  # message path, label, colour

PLOTS: dict[str, tuple[str, list[Series]]] = {
    "Plot!gcs-error": ("tracking error, m", [
        ("/tracking_error.norm_m", "|error|", "#e6550d"),
        ("/tracking_error.pos_error_m[0]", "north", "#3182bd"),
        ("/tracking_error.pos_error_m[1]", "east", "#31a354"),
        ("/tracking_error.pos_error_m[2]", "down", "#756bb1"),
    ]),
    "Plot!gcs-thrust": ("thrust (0..1)", [
        ("/setpoint.thrust_norm", "commanded", "#e6550d"),
        ("/estimate/disturbance.thrust_scale", "thrust scale (observer)", "#636363"),
    ]),
    "Plot!gcs-rates": ("body rates, rad/s (commanded)", [
        ("/setpoint.body_rate_radps[0]", "roll rate", "#3182bd"),
        ("/setpoint.body_rate_radps[1]", "pitch rate", "#31a354"),
        ("/setpoint.body_rate_radps[2]", "yaw rate", "#756bb1"),
    ]),
}  # fmt: skip

SCENE_TOPICS = {
    "/plan/scene": {"visible": True},
    "/plan/path": {
        "visible": True,
        "type": "line",
        "lineWidth": 0.02,
        "gradient": ["#3182bdff", "#3182bdff"],
    },
    scene.TOPIC_PATH: {"visible": True},
    scene.TOPIC_MODEL: {"visible": True},
    scene.TOPIC_SETPOINT_POSE: {"visible": True, "type": "axis", "axisScale": 0.3},
    "/sim/truth/model": {"visible": True},
}


def _plot(title: str, series: list[Series]) -> dict[str, Any]:
    return {
        "title": title,
        "paths": [
            {
                "value": path,
                "label": label,
                "color": colour,
                "enabled": True,
                "timestampMethod": "receiveTime",
            }
            for path, label, colour in series
        ],
        "showLegend": True,
        "legendDisplay": "floating",
        "isSynced": True,
        "xAxisVal": "timestamp",
    }


def layout() -> dict[str, Any]:
    """The layout as a JSON-able dict."""
    config: dict[str, Any] = {
        "3D!gcs-scene": {
            "followTf": scene.BODY_FRAME,
            "followMode": "follow-position",
            "scene": {"transforms": {"labelSize": 0.05, "axisSize": 0.3}},
            "topics": SCENE_TOPICS,
            "layers": {
                "gcs-grid": {
                    "layerId": "foxglove.Grid",
                    "visible": True,
                    "frameId": "map",
                    "size": 20,
                    "divisions": 20,
                    "lineWidth": 1,
                    "color": "#248eff80",
                    "position": [0, 0, 0],
                    "rotation": [0, 0, 0],
                    "order": 1,
                },
            },
            "cameraState": {
                "distance": 12,
                "perspective": True,
                "phi": 55,
                "thetaOffset": 45,
                "targetOffset": [0, 0, 0],
                "fovy": 45,
                "near": 0.05,
                "far": 5000,
            },
        },
        "map!gcs-map": {
            "followTopic": scene.TOPIC_FIX,
            "layer": "map",
            "zoomLevel": 19,
            "disabledTopics": [],
        },
        "RosOut!gcs-events": {"topicToRender": "/events", "minLogLevel": 1, "searchTerms": []},
        "StateTransitions!gcs-mode": {
            "paths": [
                {"value": "/telemetry.mode", "timestampMethod": "receiveTime", "label": "mode"},
                {"value": "/telemetry.armed", "timestampMethod": "receiveTime", "label": "armed"},
            ],
            "isSynced": True,
        },
    }
    config.update({pid: _plot(title, series) for pid, (title, series) in PLOTS.items()})
    plots = list(PLOTS)
    tree = {
        "direction": "row",
        "splitPercentage": 55,
        "first": {"direction": "column", "splitPercentage": 70, "first": "3D!gcs-scene",
                  "second": {"direction": "row", "splitPercentage": 50, "first": "map!gcs-map",
                             "second": "RosOut!gcs-events"}},
        "second": {"direction": "column", "splitPercentage": 15, "first": "StateTransitions!gcs-mode",
                   "second": {"direction": "column", "splitPercentage": 34, "first": plots[0],
                              "second": {"direction": "column", "splitPercentage": 50, "first": plots[1],
                                         "second": plots[2]}}},
    }  # fmt: skip
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": tree,
    }


def layout_json() -> str:
    """The layout file's text (stable: what docs/foxglove-layout.json holds)."""
    return json.dumps(layout(), indent=2, ensure_ascii=False) + "\n"
