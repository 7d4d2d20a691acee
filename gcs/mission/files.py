"""The one place mission files are read: by suffix, YAML or the formats of the tools people plan in."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs.mission.model import Mission

SUFFIXES = {".plan": "QGroundControl plan", ".waypoints": "QGC WPL 110 waypoint file"}


def load_mission(path: str | Path) -> Mission:
    """Read and validate the mission file at ``path``.

    By its suffix: ``.plan`` a QGroundControl plan (:mod:`gcs.mission.qgc_plan`), ``.waypoints`` a
    ``QGC WPL 110`` file (:mod:`gcs.mission.wpl`), anything else mission YAML (docs/missions.md).
    Raises :class:`~gcs.errors.MissionError` listing every problem found, each located.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".plan":
        from gcs.mission.qgc_plan import load_plan

        return load_plan(path)
    if suffix == ".waypoints":
        from gcs.mission.wpl import load_wpl

        return load_wpl(path)
    from gcs.mission.loader import load_yaml_mission

    return load_yaml_mission(path)
