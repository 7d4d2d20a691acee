"""Which mission each of the paper's figures is rendered from (``gcs figures``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.errors import PlanningError
from gcs.figures import find_missions, render

PAPER = Path(__file__).resolve().parents[2] / "missions" / "paper"


def test_every_figure_has_its_mission_and_10_is_the_flight_of_9() -> None:
    found = find_missions(PAPER)
    assert list(found) == [f"fig{k}" for k in range(2, 11)]  # in figure order, 10 after 9
    assert found["fig10"] == found["fig9"] == PAPER / "fig9_tracking.yaml"
    assert all(path.stem.startswith(f"{key}_") for key, path in found.items() if key != "fig10")


def test_figure_10_has_a_mission_of_its_own_or_9s_or_none(tmp_path: Path) -> None:
    own, two = tmp_path / "fig10_own.yaml", tmp_path / "fig2_orders.yaml"
    own.write_text((PAPER / "fig9_tracking.yaml").read_text())
    two.write_text((PAPER / "fig2_orders.yaml").read_text())
    assert find_missions(tmp_path) == {"fig2": two, "fig10": own}
    (tmp_path / "fig10_own.yaml").unlink()
    assert list(find_missions(tmp_path)) == ["fig2"]


def test_an_unknown_figure_is_refused() -> None:
    with pytest.raises(PlanningError, match=r"no renderer for fig11; known: fig2, .*fig9, fig10"):
        render("fig11", PAPER / "fig2_orders.yaml")


def test_the_flight_of_9_and_10_moves_on_from_an_instance_taken_meanwhile(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """gcs's port taken (LinkError), then the vehicle's (it never speaks): the next free instance each
    time, always lockstep, unpaced, seeded; an abort of a flight that flew is not retried."""
    import math

    import gcs.fly_api
    from gcs.exitcode import ExitCode
    from gcs.figures import FLIGHT_INSTANCES, fly_for_figures
    from gcs.link.errors import LinkError, LinkTimeout
    from gcs.mission import load_mission
    from gcs.offboard.flight import FlightAborted, FlightSummary

    calls: list[gcs.fly_api.SimOptions] = []

    def fly(mission: object, *, sim: gcs.fly_api.SimOptions, recorder: Path) -> FlightSummary:
        calls.append(sim)
        if len(calls) == 1:
            raise LinkError("cannot bind udpin:127.0.0.1: address in use")
        if len(calls) == 2:
            raise FlightAborted("no heartbeat", ExitCode.PREFLIGHT, FlightSummary()) from LinkTimeout("none")
        return FlightSummary(result="completed", log=str(recorder))

    monkeypatch.setattr(gcs.fly_api, "fly", fly)
    mission = load_mission(PAPER / "fig9_tracking.yaml")
    summary = fly_for_figures(mission, tmp_path)
    assert summary.log == str(tmp_path / "flight.mcap")
    assert len(calls) == 3
    instances = [c.instance for c in calls]
    assert FLIGHT_INSTANCES[0] <= instances[0] < instances[1] < instances[2]
    assert all(c.lockstep and c.speed == math.inf and c.args == ("--seed", "0") for c in calls)

    def tracking(mission: object, *, sim: gcs.fly_api.SimOptions, recorder: Path) -> FlightSummary:
        calls.append(sim)
        raise FlightAborted("tracking error 1.2 m", ExitCode.TRACKING, FlightSummary(modes=["OFFBOARD"]))

    monkeypatch.setattr(gcs.fly_api, "fly", tracking)
    calls.clear()
    with pytest.raises(FlightAborted, match="tracking error"):
        fly_for_figures(mission, tmp_path)
    assert len(calls) == 1
