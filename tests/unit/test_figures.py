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
