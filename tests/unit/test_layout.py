"""The Foxglove layout: the committed file is the generated one, and its split tree holds every panel once.
(That its topics and fields exist in a real flight's logs: tests/scene_checks.py, in the flight tests.)"""

from __future__ import annotations

import json
from typing import Any

from gcs.recorder.layout import layout, layout_json
from tests.conftest import REPO
from tests.scene_checks import layout_paths


def leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) >= {"first", "second", "direction"}
    assert node["direction"] in ("row", "column")
    assert 0 < node["splitPercentage"] < 100
    return leaves(node["first"]) + leaves(node["second"])


def test_the_committed_layout_is_the_generated_one() -> None:
    committed = (REPO / "docs" / "foxglove-layout.json").read_text(encoding="utf-8")
    assert committed == layout_json(), "run: gcs log layout -o docs/foxglove-layout.json"
    assert json.loads(committed) == layout()


def test_every_panel_is_in_the_tree_once_and_of_a_known_kind() -> None:
    lay = layout()
    panels = leaves(lay["layout"])
    assert sorted(panels) == sorted(lay["configById"])
    kinds = {p.split("!")[0] for p in panels}
    assert kinds == {"3D", "map", "RosOut", "StateTransitions", "Plot"}
    assert sum(p.startswith("Plot!") for p in panels) == 3


def test_it_names_the_scene_the_map_the_events_and_the_plots() -> None:
    paths = layout_paths(layout())
    want = ["/vehicle/model", "/vehicle/path", "/plan/scene", "/vehicle/fix", "/events",
            "/tracking_error.norm_m", "/setpoint.thrust_norm", "/setpoint.body_rate_radps[0]"]  # fmt: skip
    assert set(want) <= set(paths)
