"""The ``gcs plan`` path at scale: what was made faster plans exactly what it planned before.

The trajectory coefficients, bit for bit, on the example missions and the benchmark's generated ones
(benchmarks/scale.py): a mission read by the loader's fast path against the node walk, and
``plan_mission`` (which skips building segment specs that constrain nothing) against planning with them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.mission import Mission, load_mission, loader
from gcs.planning import Trajectory, mission_waypoints, plan_mission, plan_waypoints, segment_specs
from gcs.planning.fence import check_fence

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
from benchmarks.scale import mission_yaml  # noqa: E402


def example_missions() -> list[Path]:
    paths = sorted([*REPO.glob("missions/*.yaml"), *REPO.glob("missions/paper/**/*.yaml")])
    return [p for p in paths if "waypoints:" in p.read_text(encoding="utf-8")]


def coefficients(traj: Trajectory) -> list[bytes]:
    axes = (traj.x, traj.y, traj.z, traj.yaw)
    return [np.ascontiguousarray(a).tobytes() for p in axes for a in (p.breaks, p.coeffs)]


def with_specs(mission: Mission) -> Trajectory:
    """plan_mission as it was: every segment's spec built and handed to plan_waypoints."""
    traj = plan_waypoints(
        mission_waypoints(mission, mission.planner.method),
        method=mission.planner.method,
        yaw_method=mission.planner.yaw_method,
        frame=mission.frame,
        accel_limit_mps2=mission.planner.limits.acceleration_mps2,
        segments=segment_specs(mission),
        metadata={"mission": mission.name, "source": mission.source},
    )
    check_fence(traj, mission.fence)
    return traj


@pytest.mark.parametrize("path", example_missions(), ids=lambda p: p.name)
def test_example_missions_plan_as_before(path: Path) -> None:
    mission = load_mission(path)
    new, old = plan_mission(mission), with_specs(mission)
    assert coefficients(new) == coefficients(old)
    assert new.metadata == old.metadata


@pytest.mark.parametrize("n", [200, 2000])
def test_benchmark_missions_load_and_plan_as_before(n: int) -> None:
    text = mission_yaml(n)
    fast = loader.fast_parse(text, f"scale_{n}.yaml")
    assert fast is not None
    walked = loader.parse_mission_node(loader.compose_located(text, "s"), source=f"scale_{n}.yaml")
    new = plan_mission(fast)
    assert coefficients(new) == coefficients(with_specs(walked))
