"""What a campaign's results table says: pass rates, error distributions, the worst runs.

A run passes when it completed (exit code 0). Pass rates per scenario and per mission × scenario; p50, p90
and max of ``rms_error_m`` and ``max_error_m`` per scenario over the runs that flew (a summary: completed
or aborted in flight); the ``worst`` runs — failed ones first, then by ``max_error_m`` — each with the
``gcs fly`` line that flies it again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

ERROR_COLUMNS = ("rms_error_m", "max_error_m")


def _finite(values: Sequence[Any]) -> list[float]:
    return [float(v) for v in values if isinstance(v, int | float) and math.isfinite(v)]


def _distribution(values: list[float]) -> dict[str, float | int | None]:
    if not values:
        return {"n": 0, "p50": None, "p90": None, "max": None}
    a = np.asarray(values)
    return {"n": len(values), "p50": float(np.percentile(a, 50)), "p90": float(np.percentile(a, 90)),
            "max": float(a.max())}  # fmt: skip


def _passed(row: dict[str, Any]) -> bool:
    return row.get("exit_code") == 0


def _rate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    passed = sum(_passed(r) for r in rows)
    return {"runs": len(rows), "passed": passed, "pass_rate": passed / len(rows) if rows else math.nan}


def _badness(row: dict[str, Any]) -> tuple[int, float]:
    err = row.get("max_error_m")
    e = float(err) if isinstance(err, int | float) and math.isfinite(err) else -math.inf  # none: last
    return (0 if _passed(row) else 1, e)


def build_report(rows: list[dict[str, Any]], *, worst: int = 5) -> dict[str, Any]:
    """The report of ``rows`` (module docstring) as plain data (``--json``)."""
    scenarios = list(dict.fromkeys(str(r["scenario"]) for r in rows))
    missions = list(dict.fromkeys(str(r["mission"]) for r in rows))
    by_scenario = []
    for s in scenarios:
        mine = [r for r in rows if r["scenario"] == s]
        errors = {c: _distribution(_finite([r.get(c) for r in mine])) for c in ERROR_COLUMNS}
        by_scenario.append({"scenario": s, **_rate(mine), **errors})
    by_pair = []
    for m in missions:
        for s in scenarios:
            mine = [r for r in rows if r["mission"] == m and r["scenario"] == s]
            if mine:
                by_pair.append({"mission": m, "scenario": s, **_rate(mine)})
    ranked = sorted(rows, key=_badness, reverse=True)[:worst]
    keys = ("run_id", "mission", "scenario", "seed", "exit_code", "result", "rms_error_m", "max_error_m",
            "error", "command")  # fmt: skip
    return {"runs": len(rows), "passed": sum(_passed(r) for r in rows), "by_scenario": by_scenario,
            "by_mission_scenario": by_pair,
            "worst": [{k: r.get(k) for k in keys} for r in ranked]}  # fmt: skip


def _cm(value: Any) -> str:
    return f"{value * 100:7.1f}" if isinstance(value, int | float) and math.isfinite(value) else "      -"


def _pct(rate: float) -> str:
    return f"{rate:6.1%}" if math.isfinite(rate) else "     -"


def render_text(report: dict[str, Any]) -> str:
    """The report as text for a terminal."""
    head = "scenario              runs  passed   rate    RMS cm p50/p90/max         max cm p50/p90/max"
    lines = [f"{report['runs']} runs, {report['passed']} passed", "", head]
    for s in report["by_scenario"]:
        rms, mx = s["rms_error_m"], s["max_error_m"]
        lines.append(f"{s['scenario']:<20}{s['runs']:6d}{s['passed']:8d} {_pct(s['pass_rate'])}  "
                     f"{_cm(rms['p50'])}{_cm(rms['p90'])}{_cm(rms['max'])}   "
                     f"{_cm(mx['p50'])}{_cm(mx['p90'])}{_cm(mx['max'])}")  # fmt: skip
    lines += ["", "mission × scenario                        runs  passed   rate"]
    for p in report["by_mission_scenario"]:
        name = f"{p['mission']} × {p['scenario']}"
        lines.append(f"{name:<40}{p['runs']:6d}{p['passed']:8d} {_pct(p['pass_rate'])}")
    if report["worst"]:
        lines += ["", "worst runs (failed first, then by max error), and how to fly each again:"]
        for w in report["worst"]:
            what = w["result"] or w["error"] or f"exit {w['exit_code']}"
            lines.append(f"  {w['run_id']}  {w['mission']} × {w['scenario']} seed {w['seed']}: exit "
                         f"{w['exit_code']}, {str(what)[:100]}, RMS {_cm(w['rms_error_m']).strip()} cm, "
                         f"max {_cm(w['max_error_m']).strip()} cm")  # fmt: skip
            lines.append(f"    {w['command']}")
    return "\n".join(lines) + "\n"
